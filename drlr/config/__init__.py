"""The run config: :func:`compose` (the packaged Hydra tree + overrides, :mod:`drlr.config.compose`),
its typed schema (:mod:`drlr.config.schema`) and a saved run's config (:mod:`drlr.config.run_config`)."""

from drlr.config.compose import compose, plain

__all__ = ["compose", "plain"]
