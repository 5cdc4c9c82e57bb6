"""Demo datasets on disk: reading, writing and checking them.

Demo datasets are Minari datasets on local disk (``<dir>/data/main_data.hdf5`` +
  ``metadata.json``; no download), written by :func:`write_minari` and read by :func:`read_minari`.
  Flat ``.npz`` files import through :func:`read_npz`, LeRobot dataset folders (``meta/info.json``
  + parquet frames) through :func:`drlr.data.lerobot_io.read_lerobot`. Every dataset is checked against the env's
  specs by :func:`validate_demos` (shapes, dtypes, finiteness, the row count of every field,
  episode boundaries, actions inside the env's action box), with an error naming the file, the
  field, the first bad row and what is expected. Actions outside the box are refused unless the
  caller asks to clip them (``demos.clip_actions=true``). Dict observations (a Minari Dict space, ``observations/<entry>``
  fields of an ``.npz``) are flattened by the env's layout (:mod:`drlr.data.obs_layout`); a flat
  dataset that names its layout (``obs_keys``) is checked against the env's.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from drlr import DrlrError
from drlr.data.demo_checks import check_flags, check_layout, numeric_array
from drlr.data.lerobot_io import is_lerobot, read_lerobot
from drlr.data.obs_layout import Layout, describe, flatten_arrays
from drlr.data.transitions import transitions
from drlr.files.safe_io import check_minari_metadata

# ----------------------------------------------------------------------------------- validation


def _where(demos: TensorDictBase | None, i: int) -> str:
    """Row ``i`` of the transitions, named as in the file (``row`` / ``episode`` + ``step`` columns)."""
    keys = () if demos is None else demos.keys()
    if "row" in keys:
        return f"row {int(demos['row'][i])}"
    if "episode" in keys and "step" in keys:
        return f"row {i} (episode {int(demos['episode'][i])}, step {int(demos['step'][i])})"
    return f"row {i}"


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
            obs = torch.as_tensor(
                numeric_array(f"{path}: episode {i}", "observations", ep.observations)
            )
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
    arrays = {k: numeric_array(f"{source}: episode {i}", k, v) for k, v in raw.items()}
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
        check_flags(f"{source}: episode {i}", k, arrays[k], offset="step")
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
    checked = {k: numeric_array(source, k, arrays[k]) for k in fields}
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
        check_flags(source, k, checked[k])
    return {k: torch.as_tensor(v) for k, v in checked.items()}


def load_demos(
    path: str | os.PathLike,
    obs_shape: Sequence[int],
    action_shape: Any,
    obs_layout: Layout | None = None,
    clip_actions: bool = False,
    clip_hint: str = "demos.clip_actions=true",
    lerobot_state_keys: Sequence[str] | None = None,
) -> TensorDict:
    """Read and validate a demo dataset: a Minari or LeRobot dataset folder or an ``.npz`` file.

    ``action_shape``: the env's action spec (a bounded spec also bounds the demo actions:
    :func:`check_action_bounds`, with ``clip_actions`` to clip instead of refusing) or a shape.
    ``obs_layout``: how the env flattens its Dict observation (:func:`drlr.envs.observation_layout`;
    None for a flat one): Dict demos are flattened by it, named flat layouts checked against it.
    ``lerobot_state_keys``: a LeRobot dataset's features that make up the observation
    (:func:`drlr.data.lerobot_io.read_lerobot`; default ``observation.state``).
    """
    box = action_box(action_shape)
    action_shape = tuple(getattr(action_shape, "shape", action_shape))
    p = Path(path).expanduser()
    if not p.exists():
        raise DrlrError(
            f"{path}: no such demo dataset; record one with `drlr demos record` or fix demos.path"
        )

    if p.suffix == ".npz":
        demos = read_npz(p, obs_layout)
    elif is_lerobot(p):
        obs_dim = int(np.prod(obs_shape))
        demos = read_lerobot(path, obs_layout, lerobot_state_keys, obs_dim)
    else:
        demos = read_minari(p, obs_layout)
    demos = validate_demos(demos, obs_shape, action_shape, str(path))
    if box is not None and box[0].shape == (int(np.prod(action_shape)),):
        demos = check_action_bounds(demos, box, str(path), clip_actions, clip_hint)
    return demos
