"""Reference policies mu (BC, TD3+BC): the model, its training and checkpoints
(:mod:`drlr.reference.policy`) and the ``drlr ref train`` verb (:mod:`drlr.reference.command`)."""
