"""drlr: reinforcement learning from a few prior demonstrations, on TorchRL.

The package implements DRLR (Shen & Sloth, "Solving Robotics Tasks with Prior Demonstration via
Exploration-Efficient Deep Reinforcement Learning"), its IBRL baselines and the robotics tasks the
paper uses. Subpackages: :mod:`drlr.envs`, :mod:`drlr.losses`, :mod:`drlr.collectors`.
"""

__version__ = "0.1.0"


class DrlrWarning(UserWarning):
    """Warnings raised by drlr itself (the test suite turns them into errors)."""


class DrlrError(Exception):
    """A user-facing error: the message is one line saying what is wrong and how to fix it."""


def _apply_patches() -> None:
    from drlr import tensordict_patch

    tensordict_patch.apply()


_apply_patches()
