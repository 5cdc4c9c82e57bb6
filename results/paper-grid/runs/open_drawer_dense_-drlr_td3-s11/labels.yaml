task: open_drawer (dense)
method: drlr_td3
seed: 11
complete: true
