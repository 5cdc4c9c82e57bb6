"""Replay and demonstration storage: :mod:`~drlr.data.transitions` (the layout),
:mod:`~drlr.data.demo_io` (demo datasets), :mod:`~drlr.data.replay` (the online replay),
:mod:`~drlr.data.sampler` (demo storage and the mixed sampler),
:mod:`~drlr.data.uniform_rows` and :mod:`~drlr.data.reference_actions`.

- **Demo datasets** are Minari datasets on local disk (``<dir>/data/main_data.hdf5`` +
  ``metadata.json``; no download), written by :func:`write_minari` and read by :func:`read_minari`.
  Flat ``.npz`` files import through :func:`read_npz`. Every dataset is checked against the env's
  specs by :func:`validate_demos` (shapes, dtypes, finiteness, the row count of every field,
  episode boundaries, actions inside the env's action box), with an error naming the file, the
  field, the first bad row and what is expected. Actions outside the box are refused unless the
  caller asks to clip them (``demos.clip_actions=true``). Dict observations (a Minari Dict space, ``observations/<entry>``
  fields of an ``.npz``) are flattened by the env's layout (:mod:`drlr.data.obs_layout`); a flat
  dataset that names its layout (``obs_keys``) is checked against the env's.
- **Online replay** (:func:`make_online_replay`) is TorchRL's prioritized buffer (the priority is
  the loss's ``td_error``), or its uniform buffer when ``alpha=0``, in RAM or memory-mapped.
- **Demo storage** (:class:`DemoStorage`) is a separate fixed buffer.
- :class:`MixedSampler` draws an online batch and a demo batch of configured sizes in one call,
  tags every row with ``is_demo`` and updates the priorities of online rows only.

A transition is a TED-layout TensorDict: ``observation``, ``action``, ``is_demo`` and
``("next", observation | reward | done | terminated | truncated)``.
"""

from drlr.data.demo_io import (
    action_box,
    check_action_bounds,
    check_layout,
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
