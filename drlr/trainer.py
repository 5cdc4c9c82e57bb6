"""The documented entry points of a training run, kept at their first address: :func:`train` and
:class:`TrainingRun` live in :mod:`drlr.run.training`."""

from drlr.run.training import TrainingRun, train

__all__ = ["TrainingRun", "train"]
