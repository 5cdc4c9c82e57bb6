"""A quiet process for a run: W&B silent, headless rendering, TorchRL's logger at WARNING."""

from __future__ import annotations

import logging
import os


def quiet_libraries() -> None:
    """Quiet W&B, TorchRL's logger and library warnings; headless rendering (before a verb runs)."""
    os.environ.setdefault("WANDB_SILENT", "true")
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    # multiprocessing's resource tracker (a process of its own) warns about the collector's
    # semaphores when a run stops after a dead worker; it still cleans them up.
    os.environ.setdefault("PYTHONWARNINGS", "ignore:resource_tracker:UserWarning")
    import torchrl  # noqa: F401  (configures its logger on import; quiet it afterwards)

    logging.getLogger("torchrl").setLevel(logging.WARNING)
    import warnings

    warnings.filterwarnings("ignore", category=FutureWarning)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
