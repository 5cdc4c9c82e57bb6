"""The raw-PyTorch floors of ``drlr bench``: the training maths drlr runs, with nothing around it.

A floor is the same training maths as drlr's loop, written as plainly and as fast as PyTorch
allows: ``nn.Linear`` nets (or stacked weights for an ensemble), a numpy ring buffer, one env, no
TensorDict and no TorchRL in the update. Each is a program ``python -m drlr.bench.floors.<name>``
that ``drlr bench`` starts (:data:`drlr.bench.families.FLOORS`) and that prints one result line:

- :mod:`~drlr.bench.floors.sac`: ``floor_sac``, SAC (``sac``, ``rlpd``);
- :mod:`~drlr.bench.floors.drlr`: ``floor_drlr``, SAC plus DRLR's comparison, bootstrap and
  acting (``drlr``, ``drlr_qfilter``, ``ibrl_sac``);
- :mod:`~drlr.bench.floors.td3`: ``floor_td3`` (``td3``) and, with ``--reference``,
  ``floor_ibrl`` (``ibrl``, ``drlr_td3``);
- :mod:`~drlr.bench.floors.common`: what they share (command line, env, ring buffer, timers,
  the timed loop, stacked MLPs).

This package imports none of them, so ``python -m`` runs each without a second import.
"""
