task: open_drawer (dense)
method: rlpd
seed: 12
complete: true
