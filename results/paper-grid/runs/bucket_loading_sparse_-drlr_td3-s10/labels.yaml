task: bucket_loading (sparse)
method: drlr_td3
seed: 10
complete: true
