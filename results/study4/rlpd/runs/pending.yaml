- task: bucket_loading (sparse)
  method: rlpd
  seed: 11
  frames_left: 10000
  source: sweeps/study4-rlpd-pending/bucket_loading-11
  cost:
  - 20
  - 10
- task: bucket_loading (sparse)
  method: rlpd
  seed: 12
  frames_left: 10000
  source: sweeps/study4-rlpd-pending/bucket_loading-12
  cost:
  - 20
  - 10
