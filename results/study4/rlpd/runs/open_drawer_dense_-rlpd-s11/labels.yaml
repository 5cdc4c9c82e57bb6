task: open_drawer (dense)
method: rlpd
seed: 11
complete: true
