task: open_drawer (dense)
method: drlr_td3
seed: 10
complete: true
