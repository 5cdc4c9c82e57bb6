"""Replay and demonstration storage: :mod:`~drlr.data.transitions` (the layout),
:mod:`~drlr.data.demo_io` (demo datasets), :mod:`~drlr.data.replay` (the online replay),
:mod:`~drlr.data.sampler` (demo storage and the mixed sampler),
:mod:`~drlr.data.uniform_rows` and :mod:`~drlr.data.reference_actions`.

- **Demo datasets** (Minari folders, ``.npz`` files; their checks and Dict-observation layouts):
  see :mod:`~drlr.data.demo_io`.
- **Online replay** (:func:`make_online_replay`) is TorchRL's prioritized buffer (the priority is
  the loss's ``td_error``), or its uniform buffer when ``alpha=0``, in RAM or memory-mapped.
- **Demo storage** (:class:`DemoStorage`) is a separate fixed buffer.
- :class:`MixedSampler` draws an online batch and a demo batch of configured sizes in one call,
  tags every row with ``is_demo`` and updates the priorities of online rows only.

A transition is a TED-layout TensorDict: ``observation``, ``action``, ``is_demo`` and
``("next", observation | reward | done | terminated | truncated)``.
"""

from drlr.data.demo_checks import check_layout
from drlr.data.demo_io import (
    action_box,
    check_action_bounds,
    load_demos,
    read_minari,
    read_npz,
    validate_demos,
    write_minari,
)
from drlr.data.replay import (
    REPLAY_STORAGES,
    is_prioritized,
    load_replay,
    make_online_replay,
    save_replay,
    verify_replay,
)
from drlr.data.sampler import DemoStorage, MixedSampler, as_transitions
from drlr.data.transitions import EPISODE_KEYS, TRANSITION_KEYS, fingerprint, transitions

__all__ = [
    "DemoStorage",
    "EPISODE_KEYS",
    "MixedSampler",
    "REPLAY_STORAGES",
    "TRANSITION_KEYS",
    "action_box",
    "as_transitions",
    "check_action_bounds",
    "check_layout",
    "fingerprint",
    "is_prioritized",
    "load_demos",
    "load_replay",
    "make_online_replay",
    "read_minari",
    "read_npz",
    "save_replay",
    "transitions",
    "validate_demos",
    "verify_replay",
    "write_minari",
]
