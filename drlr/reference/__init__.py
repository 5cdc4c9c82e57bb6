"""Reference policies mu (BC, TD3+BC): the model, its training and checkpoints
(:mod:`drlr.reference.policy`), the references runs share (:mod:`drlr.reference.cache`) and the
``drlr ref train`` verb (:mod:`drlr.reference.command`)."""
