"""Replay and demonstration storage.

- **Demo datasets** are Minari datasets on local disk (``<dir>/data/main_data.hdf5`` +
  ``metadata.json``; no download), written by :func:`write_minari` and read by :func:`read_minari`.
  Flat ``.npz`` files import through :func:`read_npz`. Every dataset is checked against the env's
  specs by :func:`validate_demos` (shapes, dtypes, finiteness, the row count of every field,
  episode boundaries, actions inside the env's action box), with an error naming the file, the
  field, the first bad row and what is expected. Actions outside the box are refused unless the
  caller asks to clip them (``demos.clip_actions=true``). Dict observations (a Minari Dict space, ``observations/<entry>``
  fields of an ``.npz``) are flattened by the env's layout (:mod:`drlr.envs.gym_obs`); a flat
  dataset that names its layout (``obs_keys``) is checked against the env's.
- **Online replay** (:func:`make_online_replay`) is TorchRL's prioritized buffer (the priority is
  the loss's ``td_error``), or its uniform buffer when ``alpha=0``, in RAM or memory-mapped.
- **Demo storage** (:class:`DemoStorage`) is a separate fixed buffer.
- :class:`MixedSampler` draws an online batch and a demo batch of configured sizes in one call,
  tags every row with ``is_demo`` and updates the priorities of online rows only.

A transition is a TED-layout TensorDict: ``observation``, ``action``, ``is_demo`` and
``("next", observation | reward | done | terminated | truncated)``.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import (
    LazyMemmapStorage,
    LazyTensorStorage,
    PrioritizedSampler,
    TensorDictPrioritizedReplayBuffer,
    TensorDictReplayBuffer,
)

from drlr import DrlrError
from drlr.envs.gym_obs import Layout, describe, flatten_arrays, layout_names
from drlr.safe_io import check_minari_metadata, load_pt
from drlr.uniform_rows import mixed_uniform_rows, reads_uniform_rows, uniform_rows

TRANSITION_KEYS: tuple[Any, ...] = (
    "observation",
    "action",
    "is_demo",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
)
# What an episode on disk holds (a transition without the is_demo tag).
EPISODE_KEYS: tuple[Any, ...] = tuple(k for k in TRANSITION_KEYS if k != "is_demo")
_FINGERPRINT_KEYS = tuple(k for k in EPISODE_KEYS if k != ("next", "done"))


def fingerprint(demos: TensorDictBase) -> str:
    """A sha256 of a demo dataset's transitions (what a reference policy was trained on)."""
    h = hashlib.sha256()
    for key in _FINGERPRINT_KEYS:
        h.update(np.ascontiguousarray(demos.get(key).detach().cpu().numpy()).tobytes())
    return h.hexdigest()[:16]


def transitions(
    observations: torch.Tensor,
    actions: torch.Tensor,
    rewards: torch.Tensor,
    next_observations: torch.Tensor,
    terminations: torch.Tensor,
    truncations: torch.Tensor,
    is_demo: bool = True,
) -> TensorDict:
    """Assemble flat arrays ``[N, ...]`` into TED-layout transitions."""
    n = observations.shape[0]
    term = terminations.reshape(n, 1).bool()
    trunc = truncations.reshape(n, 1).bool()
    return TensorDict(
        {
            "observation": observations.float(),
            "action": actions.float(),
            "is_demo": torch.full((n, 1), is_demo),
            "next": {
                "observation": next_observations.float(),
                "reward": rewards.reshape(n, 1).float(),
                "done": term | trunc,
                "terminated": term,
                "truncated": trunc,
            },
        },
        batch_size=[n],
    )


# ----------------------------------------------------------------------------------- validation


def _where(demos: TensorDictBase | None, i: int) -> str:
    """Row ``i`` of the transitions, named as in the file (``row`` / ``episode`` + ``step`` columns)."""
    keys = () if demos is None else demos.keys()
    if "row" in keys:
        return f"row {int(demos['row'][i])}"
    if "episode" in keys and "step" in keys:
        return f"row {i} (episode {int(demos['episode'][i])}, step {int(demos['step'][i])})"
    return f"row {i}"


def _numeric(source: str, field: str, value: Any) -> np.ndarray:
    """``value`` as a numeric (bool, integer or float) array, else a one-line error."""
    try:
        arr = np.asarray(value)
    except Exception:  # ragged lists and the like
        arr = np.asarray([], dtype=object)
    if arr.dtype.kind not in "biuf":
        raise DrlrError(
            f"{source}: field '{field}' holds {arr.dtype} values, expected numbers (floats, ints or bools)"
        )
    return arr


def _flags(source: str, field: str, value: np.ndarray, offset: str = "row") -> None:
    """Episode-end flags must be booleans or 0/1."""
    flat = value.reshape(-1)
    bad = np.flatnonzero(~np.isin(flat, (0, 1)))
    if bad.size:
        raise DrlrError(
            f"{source}: field '{field}' must hold 0/1 (or true/false), {offset} {int(bad[0])} holds {flat[bad[0]].item()!r}"
        )


def _check_field(
    source: str,
    field: str,
    value: torch.Tensor,
    trailing: Sequence[int],
    n: int | None,
    demos: TensorDictBase | None = None,
) -> None:
    expected = f"(N, {', '.join(map(str, trailing))})" if trailing else "(N,)"
    if value.ndim != 1 + len(trailing) or tuple(value.shape[1:]) != tuple(trailing):
        raise DrlrError(
            f"{source}: field '{field}' has shape {tuple(value.shape)}, expected {expected} to match the env's specs"
        )
    if n is not None and value.shape[0] != n:
        raise DrlrError(
            f"{source}: field '{field}' has {value.shape[0]} rows, expected {n} like 'observation'"
        )
    if value.is_floating_point() and not torch.isfinite(value).all():
        bad = int((~torch.isfinite(value)).reshape(value.shape[0], -1).any(-1).nonzero()[0, 0])
        raise DrlrError(
            f"{source}: field '{field}' holds NaN or inf (first at {_where(demos, bad)}); fix or drop those rows"
        )


def action_box(spec: Any) -> tuple[torch.Tensor, torch.Tensor] | None:
    """(low, high) of a bounded TorchRL action spec; None for a plain shape or no bounds."""
    space = getattr(spec, "space", None)
    low, high = getattr(space, "low", None), getattr(space, "high", None)
    if low is None or high is None:
        return None
    return torch.as_tensor(low).float().reshape(-1), torch.as_tensor(high).float().reshape(-1)


def check_action_bounds(
    demos: TensorDictBase,
    box: tuple[torch.Tensor, torch.Tensor],
    source: str,
    clip: bool = False,
    clip_hint: str = "demos.clip_actions=true",
) -> TensorDictBase:
    """Refuse demo actions outside the env's action box (naming the first bad row), or clip them.

    A tolerance of 1e-5 (times the bound's size, at least 1) absorbs float32 rounding of actions
    recorded at the bound. ``clip``: clamp every action into the box instead.
    """
    low, high = box
    action = demos["action"].reshape(demos.shape[0], -1)
    if clip:
        demos.set(
            "action", torch.maximum(torch.minimum(action, high), low).reshape(demos["action"].shape)
        )
        return demos
    tol_lo = 1e-5 * low.abs().clamp(min=1.0)
    tol_hi = 1e-5 * high.abs().clamp(min=1.0)
    outside = (action < low - tol_lo) | (action > high + tol_hi)
    if outside.any():
        i, d = (int(x) for x in outside.nonzero()[0])
        raise DrlrError(
            f"{source}: action {d} of {_where(demos, i)} is {float(action[i, d]):.6g}, outside the env's "
            f"action box [{float(low[d]):.6g}, {float(high[d]):.6g}]: use demos recorded on this task, "
            f"or pass {clip_hint} to clip them into the box"
        )
    return demos


def validate_demos(
    demos: TensorDictBase, obs_shape: Sequence[int], action_shape: Sequence[int], source: str
) -> TensorDictBase:
    """Check a demo TensorDict against the env's observation and action shapes."""
    n = demos.batch_size[0] if demos.batch_dims == 1 else None
    if n is None or n == 0:
        raise DrlrError(f"{source}: no transitions found; record demos with `drlr demos record`")
    fields = {
        "observation": tuple(obs_shape),
        "action": tuple(action_shape),
        ("next", "observation"): tuple(obs_shape),
        ("next", "reward"): (1,),
        ("next", "terminated"): (1,),
        ("next", "truncated"): (1,),
    }
    for key, trailing in fields.items():
        name = key if isinstance(key, str) else "next_" + key[1]
        if key not in demos.keys(include_nested=True):
            raise DrlrError(f"{source}: field '{name}' is missing")
        _check_field(source, name, demos.get(key), trailing, n, demos)
    return demos


# ------------------------------------------------------------------------ observation layouts


def _flatten_dict_obs(source: str, obs: Any, layout: Layout | None, field: str) -> torch.Tensor:
    """A Dict observation field ``{entry: [T, ...]}`` flattened by the env's layout."""
    if layout is None:
        raise DrlrError(
            f"{source}: field '{field}' is a Dict (entries {', '.join(sorted(obs))}) but the "
            "env's observation is a flat vector; use a Dict-observation env (env=gym) or flat demos"
        )
    try:
        return torch.as_tensor(flatten_arrays(obs, layout, batch_dims=1))
    except KeyError as exc:
        raise DrlrError(
            f"{source}: field '{field}' has no entry {exc.args[0]!r}, which the env flattens "
            f"({describe(layout)}); record the demos with that entry or set env.obs_keys"
        ) from None
    except ValueError as exc:
        raise DrlrError(f"{source}: field '{field}': {exc}") from None


def check_layout(source: str, declared: Sequence[str] | None, layout: Layout | None) -> None:
    """A flat dataset that names its observation entries must name the env's, in its order."""
    if declared is None:
        return
    declared, expected = [str(k) for k in declared], layout_names(layout)
    if declared != expected:
        raise DrlrError(
            f"{source}: its observations are laid out as [{', '.join(declared)}] but the env "
            f"flattens [{', '.join(expected) or 'a flat vector, no entries'}]: set "
            f"env.obs_keys=[{','.join(declared)}] to train on the demos' layout, or re-record them"
        )


def _declared_keys(data_dir: Path) -> list[str] | None:
    """``obs_keys`` of a dataset's metadata (written by ``drlr demos record``), if any."""
    try:
        value = json.loads((data_dir / "metadata.json").read_text()).get("obs_keys")
        return json.loads(value) if isinstance(value, str) else value
    except (OSError, ValueError):
        return None


# ----------------------------------------------------------------------------------------- Minari


def _data_dir(path: str | os.PathLike) -> Path:
    """The folder holding ``main_data.hdf5`` (a dataset folder or its ``data`` subfolder)."""
    p = Path(path).expanduser().resolve()
    return p if (p / "metadata.json").exists() or p.name == "data" else p / "data"


def _box(
    shape: Sequence[int], low: float | np.ndarray = -np.inf, high: float | np.ndarray = np.inf
):
    import gymnasium as gym

    return gym.spaces.Box(low=low, high=high, shape=tuple(shape), dtype=np.float32)


def write_minari(
    path: str | os.PathLike,
    episodes: Sequence[TensorDictBase],
    dataset_id: str,
    action_low: torch.Tensor,
    action_high: torch.Tensor,
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Write complete episodes (TED trajectories ``[T]``) as a Minari dataset at ``path``."""
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer
    from minari.dataset.minari_storage import MinariStorage

    data_dir = _data_dir(path)
    if data_dir.exists() and any(data_dir.iterdir()):
        raise DrlrError(
            f"{data_dir.parent}: a dataset already exists there; choose another output path"
        )
    data_dir.mkdir(parents=True, exist_ok=True)
    obs_dim = episodes[0]["observation"].shape[-1]
    storage = MinariStorage.new(
        data_dir,
        observation_space=_box((obs_dim,)),
        action_space=_box(action_low.shape, action_low.numpy(), action_high.numpy()),
    )
    info = {"dataset_id": dataset_id, "minari_version": minari.__version__, **(metadata or {})}
    storage.update_metadata(
        {k: v if isinstance(v, str | int | float) else json.dumps(v) for k, v in info.items()}
    )
    buffers = [_episode_buffer(i, ep, EpisodeBuffer) for i, ep in enumerate(episodes)]
    storage.update_episodes(buffers)
    return data_dir.parent


def _episode_buffer(i: int, ep: TensorDictBase, buffer_cls: type) -> Any:
    obs = torch.cat([ep["observation"], ep["next", "observation"][-1:]], 0)
    return buffer_cls(
        id=i,
        observations=obs.numpy().astype(np.float32),
        actions=ep["action"].numpy().astype(np.float32),
        rewards=ep["next", "reward"].reshape(-1).numpy().astype(np.float64).tolist(),
        terminations=ep["next", "terminated"].reshape(-1).numpy().tolist(),
        truncations=ep["next", "truncated"].reshape(-1).numpy().tolist(),
        infos={},
    )


def read_minari(path: str | os.PathLike, layout: Layout | None = None) -> TensorDict:
    """Read a local Minari dataset into flat transitions (with an ``episode`` index column).

    Dict observations are flattened by ``layout`` (the env's, :func:`drlr.envs.observation_layout`).
    """
    from minari import MinariDataset

    data_dir = _data_dir(path)
    if not (data_dir / "main_data.hdf5").exists():
        raise DrlrError(f"{path}: no Minari dataset here (expected {data_dir}/main_data.hdf5)")
    check_minari_metadata(data_dir)
    try:
        episodes = list(MinariDataset(data_dir).iterate_episodes())
    except Exception as exc:  # h5py/minari raise many kinds on a damaged file
        raise DrlrError(
            f"{path}: cannot read the Minari dataset ({type(exc).__name__}: {exc}); re-record it"
        ) from exc
    parts = []
    if episodes and not isinstance(episodes[0].observations, dict):
        check_layout(str(path), _declared_keys(data_dir), layout)
    for i, ep in enumerate(episodes):
        if isinstance(ep.observations, dict):
            obs = _flatten_dict_obs(str(path), ep.observations, layout, "observations")
        else:
            obs = torch.as_tensor(_numeric(f"{path}: episode {i}", "observations", ep.observations))
        if obs.ndim != 2:
            raise DrlrError(
                f"{path}: episode {i} field 'observations' has shape {tuple(obs.shape)}, expected (T+1, obs_dim)"
            )
        fields = _minari_fields(str(path), i, ep, obs)
        td = transitions(
            obs[:-1],
            fields["actions"],
            fields["rewards"],
            obs[1:],
            fields["terminations"],
            fields["truncations"],
        )
        td["episode"] = torch.full((td.shape[0],), i, dtype=torch.long)
        td["step"] = torch.arange(td.shape[0])
        parts.append(td)
    if not parts:
        raise DrlrError(f"{path}: the dataset holds no episodes")
    return torch.cat(parts, 0)


def _minari_fields(source: str, i: int, ep: Any, obs: torch.Tensor) -> dict[str, torch.Tensor]:
    """An episode's per-step fields, checked: numbers, T rows each (T + 1 observations), 0/1
    episode-end flags set at the last step only."""
    raw = {k: getattr(ep, k) for k in ("actions", "rewards", "terminations", "truncations")}
    arrays = {k: _numeric(f"{source}: episode {i}", k, v) for k, v in raw.items()}
    steps = arrays["actions"].shape[0] if arrays["actions"].ndim else 0
    if obs.shape[0] != steps + 1:
        raise DrlrError(
            f"{source}: episode {i} has {obs.shape[0]} observations for {steps} actions, expected "
            f"{steps + 1} (one more than the steps)"
        )
    for k in ("rewards", "terminations", "truncations"):
        if arrays[k].reshape(-1).shape[0] != steps or arrays[k].ndim > 2:
            raise DrlrError(
                f"{source}: episode {i} field '{k}' has shape {arrays[k].shape}, expected ({steps},) like 'actions'"
            )
    for k in ("terminations", "truncations"):
        _flags(f"{source}: episode {i}", k, arrays[k], offset="step")
        early = np.flatnonzero(arrays[k].reshape(-1)[:-1])
        if early.size:
            raise DrlrError(
                f"{source}: episode {i} field '{k}' ends the episode at step {int(early[0])} of "
                f"{steps}: an episode may end only at its last step; split it into episodes"
            )
    return {
        k: torch.as_tensor(v.reshape(steps, *v.shape[1:]) if k == "actions" else v.reshape(steps))
        for k, v in arrays.items()
    }


# -------------------------------------------------------------------------------------------- npz

_NPZ_FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


def _npz_observations(path: str, arrays: dict[str, Any], field: str, layout: Layout | None):
    """``field`` as a flat array: itself, or its ``field/<entry>`` arrays flattened by layout."""
    if field in arrays:
        return arrays[field]
    entries = {k[len(field) + 1 :]: v for k, v in arrays.items() if k.startswith(f"{field}/")}
    if not entries:
        return None
    return _flatten_dict_obs(path, entries, layout, field).numpy()


def read_npz(path: str | os.PathLike, layout: Layout | None = None) -> TensorDict:
    """Import flat transitions from ``.npz``.

    Fields: ``observations [N, obs]``, ``actions [N, act]``, ``rewards [N]``, ``terminations [N]``,
    ``truncations [N]`` and optionally ``next_observations [N, obs]``. Without next observations,
    ``next_observation[i] = observations[i + 1]`` inside an episode; a truncated episode end has no
    successor and is dropped, a terminal one keeps its own observation (it is never bootstrapped).
    Dict observations are ``observations/<entry> [N, ...]`` fields (and ``next_observations/<entry>``),
    flattened by ``layout``; flat ``observations`` may name their layout in ``obs_keys`` (checked).
    """
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except Exception as exc:
        raise DrlrError(f"{path}: cannot read the .npz file ({type(exc).__name__}: {exc})") from exc
    for field in ("observations", "next_observations"):
        obs = _npz_observations(str(path), arrays, field, layout)
        if obs is not None:
            dict_obs = field not in arrays
            arrays = {k: v for k, v in arrays.items() if not k.startswith(f"{field}/")}
            arrays[field] = obs
            if not dict_obs and field == "observations" and "obs_keys" in arrays:
                check_layout(str(path), arrays["obs_keys"].tolist(), layout)
    arrays.pop("obs_keys", None)
    missing = [k for k in _NPZ_FIELDS if k not in arrays]
    if missing:
        raise DrlrError(
            f"{path}: field '{missing[0]}' is missing (needed: {', '.join(_NPZ_FIELDS)})"
        )
    t = _npz_fields(str(path), arrays)
    obs, n = t["observations"], t["observations"].shape[0]
    term, trunc = t["terminations"].bool().reshape(n), t["truncations"].bool().reshape(n)
    if "next_observations" in t:
        nxt, keep = t["next_observations"], torch.ones(n, dtype=torch.bool)
    else:
        nxt = torch.cat([obs[1:], obs[-1:]], 0)
        end = term | trunc
        nxt[end] = obs[end]
        keep = ~(trunc & ~term)
        keep[-1] = keep[-1] & bool(term[-1])
    td = transitions(
        obs[keep],
        t["actions"][keep],
        t["rewards"].reshape(n)[keep],
        nxt[keep],
        term[keep],
        trunc[keep],
    )
    td["row"] = keep.nonzero().reshape(-1)  # the file's row of each transition (for messages)
    return td


def _npz_fields(source: str, arrays: dict[str, Any]) -> dict[str, torch.Tensor]:
    """The ``.npz`` fields as tensors, checked: numbers, the same row count everywhere, one
    value per row for rewards and the 0/1 episode-end flags."""
    fields = [k for k in (*_NPZ_FIELDS, "next_observations") if k in arrays]
    checked = {k: _numeric(source, k, arrays[k]) for k in fields}
    n = checked["observations"].shape[0] if checked["observations"].ndim else 0
    if n == 0:
        raise DrlrError(
            f"{source}: 'observations' has no rows: the file holds no transitions; record demos "
            "with `drlr demos record` or pass another dataset"
        )
    for k, v in checked.items():
        rows = v.shape[0] if v.ndim else 0
        if rows != n:
            raise DrlrError(
                f"{source}: field '{k}' has {rows} rows, expected {n} like 'observations'"
            )
    for k in ("rewards", "terminations", "truncations"):
        if checked[k].ndim > 2 or checked[k].reshape(n, -1).shape[1] != 1:
            raise DrlrError(f"{source}: field '{k}' has shape {checked[k].shape}, expected ({n},)")
    for k in ("terminations", "truncations"):
        _flags(source, k, checked[k])
    return {k: torch.as_tensor(v) for k, v in checked.items()}


def load_demos(
    path: str | os.PathLike,
    obs_shape: Sequence[int],
    action_shape: Any,
    obs_layout: Layout | None = None,
    clip_actions: bool = False,
    clip_hint: str = "demos.clip_actions=true",
) -> TensorDict:
    """Read and validate a demo dataset: a Minari dataset folder or an ``.npz`` file.

    ``action_shape``: the env's action spec (a bounded spec also bounds the demo actions:
    :func:`check_action_bounds`, with ``clip_actions`` to clip instead of refusing) or a shape.
    ``obs_layout``: how the env flattens its Dict observation (:func:`drlr.envs.observation_layout`;
    None for a flat one): Dict demos are flattened by it, named flat layouts checked against it.
    """
    box = action_box(action_shape)
    action_shape = tuple(getattr(action_shape, "shape", action_shape))
    p = Path(path).expanduser()
    if not p.exists():
        raise DrlrError(
            f"{path}: no such demo dataset; record one with `drlr demos record` or fix demos.path"
        )
    demos = read_npz(p, obs_layout) if p.suffix == ".npz" else read_minari(p, obs_layout)
    demos = validate_demos(demos, obs_shape, action_shape, str(path))
    if box is not None and box[0].shape == (int(np.prod(action_shape)),):
        demos = check_action_bounds(demos, box, str(path), clip_actions, clip_hint)
    return demos


# ---------------------------------------------------------------------------------------- buffers


REPLAY_STORAGES = ("memory", "memmap")


def make_online_replay(
    capacity: int,
    alpha: float,
    beta: float,
    scratch_dir: str | os.PathLike | None,
    storage: str = "memmap",
) -> TensorDictReplayBuffer:
    """The online replay: TorchRL's prioritized buffer, or a uniform one when ``alpha=0``.

    ``alpha=0`` makes prioritized sampling uniform, so the sum trees would only cost time (about
    0.8 ms per gradient step at batch 128 on a CPU for sampling and the priority write); a plain
    ``TensorDictReplayBuffer`` with uniform sampling is used instead. ``storage``: ``memory``
    (a tensor storage in RAM, the fastest to sample) or ``memmap`` (memory-mapped files in
    ``scratch_dir``, for buffers larger than RAM).
    """
    if storage not in REPLAY_STORAGES:
        raise DrlrError(
            f"unknown replay.storage {storage!r}: choose one of {list(REPLAY_STORAGES)}"
        )
    if storage == "memmap":
        store = LazyMemmapStorage(int(capacity), scratch_dir=scratch_dir, existsok=True)
    else:
        store = LazyTensorStorage(int(capacity))
    if not alpha:
        return TensorDictReplayBuffer(storage=store)
    return TensorDictPrioritizedReplayBuffer(
        alpha=alpha, beta=beta, priority_key="td_error", storage=store
    )


def is_prioritized(replay: TensorDictReplayBuffer) -> bool:
    """Whether the buffer samples by priority (and keeps sum trees)."""
    return isinstance(replay.sampler, PrioritizedSampler)


_REPLAY_META_KEYS = ("len", "writer", "max_priority", "sum", "min")


def save_replay(replay: TensorDictPrioritizedReplayBuffer, path: str | os.PathLike) -> None:
    """Checkpoint the filled part of a prioritized replay: rows, priorities, writer cursor.

    TorchRL's ``dumps`` copies the whole capacity (73 MB for an almost empty 300k drawer buffer)
    and reads the priority trees element by element; this writes only the ``len(replay)`` rows.
    The metadata holds tensors, numbers and dicts only, so it opens with ``weights_only=True``.
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    n = len(replay)
    idx = np.arange(n)
    sampler = replay.sampler
    trees = is_prioritized(replay) and n
    meta = {
        "len": n,
        "writer": replay._writer.state_dict(),
        "max_priority": sampler._max_priority if is_prioritized(replay) else 1.0,
        "sum": torch.as_tensor(sampler._sum_tree[idx]) if trees else torch.zeros(0),
        "min": torch.as_tensor(sampler._min_tree[idx]) if trees else torch.zeros(0),
    }
    torch.save(meta, path / "replay_meta.pt")
    if n:
        replay.storage.get(torch.arange(n)).memmap(prefix=path / "rows")


def _read_replay_meta(path: Path) -> dict[str, Any]:
    meta = load_pt(path / "replay_meta.pt", "replay metadata")
    missing = [k for k in _REPLAY_META_KEYS if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise DrlrError(f"{path / 'replay_meta.pt'}: not drlr replay metadata (no {missing[0]!r})")
    return meta


def _read_replay_rows(path: Path, device: str | None = None) -> TensorDict:
    """The saved rows; pickled non-tensor fields are refused (they could run code)."""
    try:
        return TensorDict.load_memmap(path / "rows", allow_pickle=False, device=device)
    except Exception as exc:
        raise DrlrError(
            f"{path / 'rows'}: cannot open the replay rows ({type(exc).__name__}: "
            f"{(str(exc).splitlines() or [''])[0][:200]})"
        ) from exc


def verify_replay(path: str | os.PathLike) -> None:
    """Check that :func:`load_replay` would open ``path`` safely, without reading the rows."""
    path = Path(path)
    if _read_replay_meta(path)["len"]:
        _read_replay_rows(path, device="meta")


def load_replay(replay: TensorDictPrioritizedReplayBuffer, path: str | os.PathLike) -> None:
    """Restore :func:`save_replay`'s checkpoint into an empty buffer of the same capacity.

    Opens only tensors and plain values (``weights_only`` metadata, memory-mapped rows without
    pickle): a crafted file is refused with a one-line :class:`~drlr.DrlrError`.
    """
    path = Path(path)
    meta = _read_replay_meta(path)
    n = meta["len"]
    if n:
        replay.extend(_read_replay_rows(path).clone())
    if is_prioritized(replay):
        if n and meta["sum"].numel() == n:  # else saved uniform: the priorities stay uniform
            idx = np.arange(n)
            replay.sampler._sum_tree[idx] = meta["sum"].numpy()
            replay.sampler._min_tree[idx] = meta["min"].numpy()
        replay.sampler._max_priority = meta["max_priority"]
    replay._writer.load_state_dict(meta["writer"])


class DemoStorage(TensorDictReplayBuffer):
    """A fixed buffer holding the demo transitions (uniform sampling, never overwritten)."""

    def __init__(
        self, demos: TensorDictBase, extra: Mapping[Any, torch.Tensor] | None = None
    ) -> None:
        """``extra``: entries stored with the transitions, one row per transition (e.g. the
        reference's actions of :mod:`drlr.reference_actions`)."""
        super().__init__(storage=LazyTensorStorage(max(1, demos.shape[0])))
        self.demos = demos.select(*TRANSITION_KEYS, strict=False)
        self.demos.set("is_demo", torch.ones(demos.shape[0], 1, dtype=torch.bool))
        for key, value in (extra or {}).items():
            self.demos.set(key, value)
        self.extend(self.demos)

    @property
    def states(self) -> torch.Tensor:
        """Observations of all demo transitions ``[N, obs_dim]`` (DRLR's comparison states)."""
        return self.demos["observation"]


def as_transitions(batch: TensorDictBase) -> TensorDictBase:
    """Flatten a collector batch and keep the transition keys (marked online)."""
    flat = batch.reshape(-1)
    out = flat.select(*TRANSITION_KEYS, strict=False)
    out.set("is_demo", torch.zeros(flat.shape[0], 1, dtype=torch.bool))
    return out


class MixedSampler:
    """Draws ``batch_size`` online rows and ``demo_batch_size`` demo rows in one call.

    Demo rows get ``index = -1`` (skipped by the priority update) and ``priority_weight = 1``.
    """

    def __init__(
        self,
        online: TensorDictPrioritizedReplayBuffer,
        demos: DemoStorage | None,
        batch_size: int,
        demo_batch_size: int = 0,
    ):
        if demo_batch_size and demos is None:
            raise DrlrError(
                "demo_batch_size > 0 needs demonstrations: set demos.path or demo_batch_size=0"
            )
        self.online, self.demos = online, demos
        self.batch_size, self.demo_batch_size = int(batch_size), int(demo_batch_size)
        self._prioritized = is_prioritized(online)
        self._uniform = reads_uniform_rows(online) and (
            not self.demo_batch_size or reads_uniform_rows(demos)
        )

    def sample(self) -> TensorDictBase:
        if self._uniform:  # the same rows, read from the storages' tensors (drlr.uniform_rows)
            if not self.demo_batch_size:
                return uniform_rows(self.online, self.batch_size)
            return mixed_uniform_rows(
                self.online, self.batch_size, self.demos, self.demo_batch_size
            )
        batch = self.online.sample(self.batch_size)
        if not self.demo_batch_size:
            return batch
        demo = self.demos.sample(self.demo_batch_size)
        demo.set("index", torch.full((self.demo_batch_size,), -1, dtype=batch["index"].dtype))
        if "priority_weight" in batch.keys():
            demo.set(
                "priority_weight",
                torch.ones(self.demo_batch_size, dtype=batch["priority_weight"].dtype),
            )
        return torch.cat([batch, demo.select(*batch.keys(True, True))], 0)

    def update_priority(self, batch: TensorDictBase) -> None:
        """Write the loss's ``td_error`` back as priorities of the online rows (prioritized only)."""
        if self._prioritized and "td_error" in batch.keys():
            self.online.update_tensordict_priority(batch)
