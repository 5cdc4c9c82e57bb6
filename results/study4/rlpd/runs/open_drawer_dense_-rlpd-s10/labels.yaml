task: open_drawer (dense)
method: rlpd
seed: 10
complete: true
