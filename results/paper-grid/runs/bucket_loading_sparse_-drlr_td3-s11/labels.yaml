task: bucket_loading (sparse)
method: drlr_td3
seed: 11
complete: true
