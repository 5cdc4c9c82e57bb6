task: open_drawer (sparse)
method: drlr_td3
seed: 11
complete: true
