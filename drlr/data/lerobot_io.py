"""LeRobot datasets on local disk (state-based, codebase v2.x and v3.0), read with pyarrow.

A LeRobot dataset is a folder with ``meta/info.json`` (the format version, ``fps`` and the
``features``: each column's dtype and shape), the frames in ``data/**/*.parquet`` (one row a
frame: ``observation.state``, ``action``, ``next.reward``, ``next.done``, ``next.success``,
``timestamp``, ``frame_index``, ``episode_index``, ``index``, ``task_index``), the episodes in
``meta/episodes/**/*.parquet`` (v3.0) or ``meta/episodes.jsonl`` (v2.x), the tasks in
``meta/tasks.parquet`` (v3.0) or ``meta/tasks.jsonl`` and the statistics in ``meta/stats.json``:
the layout of huggingface/lerobot's ``LeRobotDataset`` (``src/lerobot/datasets/``). A feature of
shape ``[1]`` is a scalar column, a longer vector a fixed-size list column.

:func:`read_lerobot` turns the frames into drlr's demo transitions. LeRobot stores one
observation a frame, so frame ``t``'s next observation is frame ``t + 1`` of the same episode,
as for an ``.npz`` without ``next_observations``. An episode's last frame has no successor: when
it ends the episode for good (``next.done`` set, and no drlr ``next.truncated`` column saying it
was a time limit; without ``next.done``, ``next.success`` set) it is terminal and keeps its own
observation as the next one (never bootstrapped); otherwise (a time limit, a recording that
stopped) it is dropped. LeRobot's own RL buffer reads ``next.done`` as a termination too.

:func:`write_lerobot` writes drlr's recorded episodes as a v3.0 dataset that LeRobot opens, plus
``meta/drlr.json`` (what recorded them, the observation layout). Reading and writing need pyarrow
(``pip install 'drlr[lerobot]'``); nothing is downloaded and no code is unpickled.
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
from drlr.data.obs_layout import Layout
from drlr.data.transitions import transitions
from drlr.files.safe_io import read_json_object

STATE_KEYS = ("observation.state",)
CODEBASE_VERSION = "v3.0"
_FLAG_COLUMNS = ("next.done", "next.success", "next.truncated")
_INDEX_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")
_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
_EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"
_HINT = "set demos.lerobot_state_keys to the features that make up the env's observation"


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise DrlrError(
            "LeRobot datasets need pyarrow: pip install 'drlr[lerobot]' (or pip install pyarrow)"
        ) from None
    return pa, pq


def is_lerobot(path: str | os.PathLike) -> bool:
    """Whether ``path`` looks like a LeRobot dataset folder (``meta/`` or parquet under ``data/``)."""
    p = Path(path)
    return p.is_dir() and ((p / "meta").is_dir() or any((p / "data").glob("**/*.parquet")))


# ---------------------------------------------------------------------------------------- reading


def _info(root: Path, source: str) -> dict[str, Any]:
    path = root / "meta" / "info.json"
    if not path.is_file():
        raise DrlrError(
            f"{source}: no meta/info.json, so this is not a LeRobot dataset folder (expected "
            "meta/info.json and data/**/*.parquet): pass the dataset's root folder"
        )
    info = read_json_object(path, "the dataset's info", "restore it from a copy of the dataset")
    if not isinstance(info.get("features"), dict):
        raise DrlrError(f"{path}: expected a JSON object with a 'features' mapping")
    version = str(info.get("codebase_version", ""))
    if not version.startswith(("v2.", "v3.")):
        raise DrlrError(
            f"{path}: codebase_version {version or 'missing'!r}; drlr reads LeRobot v2.x and v3.0 datasets"
        )
    return info


def _numeric_features(features: dict[str, Any]) -> list[str]:
    skip = (*_INDEX_FEATURES, "action", "next.reward", *_FLAG_COLUMNS)
    return [
        k
        for k, ft in features.items()
        if isinstance(ft, dict) and ft.get("dtype") not in ("image", "video", "string")
        if k not in skip
    ]


def _check_features(source: str, features: dict[str, Any], keys: Sequence[str]) -> None:
    for key in (*keys, "action", "next.reward"):
        ft = features.get(key)
        if ft is None and key == "next.reward":
            raise DrlrError(
                f"{source}: no 'next.reward' feature: drlr learns from rewards; record them as "
                "next.reward (float32, shape [1]), one per frame"
            )
        if ft is None:
            extra = f"; {_HINT}" if key != "action" else ""
            raise DrlrError(
                f"{source}: no '{key}' feature in meta/info.json (state features: "
                f"{', '.join(_numeric_features(features)) or 'none'}){extra}"
            )
        if not isinstance(ft, dict) or ft.get("dtype") in ("image", "video", "string"):
            dtype = ft.get("dtype") if isinstance(ft, dict) else ft
            raise DrlrError(
                f"{source}: feature '{key}' is {dtype!r}, not numbers: drlr reads state-based "
                f"datasets; {_HINT}"
            )


def _column(source: str, table: Any, name: str, pa: Any) -> np.ndarray:
    """A parquet column as a numeric array ``[rows, width]`` (scalar or fixed-width vector)."""
    col = table.column(name).combine_chunks()
    if col.null_count:
        row = int(np.flatnonzero(col.is_null().to_numpy(zero_copy_only=False))[0])
        raise DrlrError(f"{source}: column '{name}' has an empty value at row {row}")
    if pa.types.is_fixed_size_list(col.type):
        lengths = np.full(len(col), col.type.list_size)
    elif pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
        lengths = col.value_lengths().to_numpy(zero_copy_only=False)
    else:
        return numeric_array(source, name, col.to_numpy(zero_copy_only=False).reshape(len(col), 1))
    if len(lengths) and (lengths != lengths[0]).any():
        row = int(np.flatnonzero(lengths != lengths[0])[0])
        raise DrlrError(
            f"{source}: column '{name}' has {lengths[row]} values at row {row}, {lengths[0]} at row 0"
        )
    values = col.flatten()
    if pa.types.is_nested(values.type):
        raise DrlrError(f"{source}: column '{name}' holds arrays of arrays; drlr reads vectors")
    width = int(lengths[0]) if len(lengths) else 0
    arr = values.to_numpy(zero_copy_only=False).reshape(len(col), width)
    return numeric_array(source, name, arr)


def _read_frames(root: Path, source: str, columns: list[str]) -> dict[str, np.ndarray]:
    """Every data file's ``columns`` (those a file lacks are refused), joined in file order."""
    pa, pq = _pyarrow()
    files = sorted((root / "data").glob("**/*.parquet"))
    if not files:
        raise DrlrError(f"{source}: no data/**/*.parquet files: the dataset holds no frames")
    parts: dict[str, list[np.ndarray]] = {c: [] for c in columns}
    for f in files:
        name = str(f.relative_to(root))
        try:
            present = set(pq.read_schema(f).names)
            missing = [c for c in columns if c not in present]
            table = None if missing else pq.read_table(f, columns=columns)
        except Exception as exc:  # pyarrow raises many kinds on a damaged file
            raise DrlrError(
                f"{source}: cannot read {name} ({type(exc).__name__}: {exc}); re-download or re-record it"
            ) from exc
        if missing:
            raise DrlrError(
                f"{source}: {name} has no column '{missing[0]}' (meta/info.json lists the feature)"
            )
        for c in columns:
            parts[c].append(_column(f"{source}: {name}", table, c, pa))
    frames = {c: np.concatenate(v, 0) for c, v in parts.items()}
    if frames["episode_index"].shape[0] == 0:
        raise DrlrError(f"{source}: the data files hold no frames")
    return frames


def _episode_lengths(root: Path, source: str) -> dict[int, int]:
    """Each episode's length as ``meta/episodes`` (v3.0) or ``meta/episodes.jsonl`` (v2.x) says."""
    _, pq = _pyarrow()
    try:
        if (root / "meta" / "episodes.jsonl").is_file():
            lines = (root / "meta" / "episodes.jsonl").read_text().splitlines()
            rows = [json.loads(line) for line in lines if line.strip()]
            return {int(r["episode_index"]): int(r["length"]) for r in rows}
        lengths = {}
        for f in sorted((root / "meta" / "episodes").glob("**/*.parquet")):
            table = pq.read_table(f, columns=["episode_index", "length"]).to_pydict()
            lengths.update(zip(table["episode_index"], table["length"], strict=True))
        return {int(k): int(v) for k, v in lengths.items()}
    except Exception as exc:
        raise DrlrError(
            f"{source}: cannot read the episode table under meta/ ({type(exc).__name__}: {exc}); "
            "restore it from a copy of the dataset"
        ) from exc


def _where(episode: np.ndarray, frame: np.ndarray, i: int) -> str:
    return f"episode {int(episode[i, 0])}, frame {int(frame[i, 0])}"


def _check_finite(source: str, frames: dict[str, np.ndarray], names: Sequence[str]) -> None:
    for name in names:
        arr = frames[name]
        if arr.dtype.kind == "f" and not np.isfinite(arr).all():
            i = int(np.flatnonzero(~np.isfinite(arr).all(1))[0])
            where = _where(frames["episode_index"], frames["frame_index"], i)
            raise DrlrError(
                f"{source}: column '{name}' holds NaN or inf (first at {where}); fix or drop those frames"
            )


def _episode_ends(source: str, frames: dict[str, np.ndarray], lengths: dict[int, int]):
    """(last frame of its episode, ends the episode for good) per frame, the episodes checked:
    consecutive ``frame_index``, the lengths ``meta/`` gives, end flags at the last frame only."""
    ep, fi = frames["episode_index"][:, 0], frames["frame_index"][:, 0]
    n = ep.shape[0]
    last = np.ones(n, dtype=bool)
    last[:-1] = ep[1:] != ep[:-1]
    gaps = np.flatnonzero(~last[:-1] & (fi[1:] != fi[:-1] + 1))
    if gaps.size:
        i = int(gaps[0])
        raise DrlrError(
            f"{source}: episode {int(ep[i])} jumps from frame_index {int(fi[i])} to "
            f"{int(fi[i + 1])}: frames are missing or repeated; re-download or re-record it"
        )
    starts = np.flatnonzero(np.concatenate([[True], last[:-1]]))
    for s, e in zip(starts, np.flatnonzero(last), strict=True):
        want = lengths.get(int(ep[s]))
        if want is not None and want != e - s + 1:
            raise DrlrError(
                f"{source}: episode {int(ep[s])} has {e - s + 1} frames in data/ but meta/ says "
                f"{want}: the dataset is incomplete; re-download or re-record it"
            )
    flags = {}
    for name in _FLAG_COLUMNS:
        if name in frames:
            check_flags(source, name, frames[name])
            flags[name] = frames[name].reshape(n).astype(bool)
    for name in ("next.done", "next.truncated"):
        early = np.flatnonzero(flags.get(name, np.zeros(n, bool)) & ~last)
        if early.size:
            i = int(early[0])
            raise DrlrError(
                f"{source}: '{name}' ends episode {int(ep[i])} at frame {int(fi[i])}, before its "
                "last frame: an episode may end only at its last frame; split it into episodes"
            )
    if "next.done" in flags:
        final = flags["next.done"] & ~flags.get("next.truncated", np.zeros(n, bool))
    else:
        final = flags.get("next.success", np.zeros(n, bool))
    return last, last & final


def _declared_keys(root: Path) -> list[str] | None:
    """``obs_keys`` of ``meta/drlr.json`` (written by ``drlr demos record format=lerobot``)."""
    try:
        keys = json.loads((root / "meta" / "drlr.json").read_text()).get("obs_keys")
    except (OSError, ValueError, AttributeError):
        return None
    return keys if isinstance(keys, list) else None


def read_lerobot(
    path: str | os.PathLike,
    layout: Layout | None = None,
    state_keys: Sequence[str] | None = None,
    obs_dim: int | None = None,
) -> TensorDict:
    """Read a local LeRobot dataset into flat transitions (with ``episode`` and ``step`` columns).

    ``state_keys``: the features concatenated, in order, into the observation (default
    ``observation.state``). ``obs_dim``: the env's observation size, checked with a message that
    names the features. ``layout``: the env's Dict-observation layout, checked against the
    ``obs_keys`` of a dataset drlr recorded.
    """
    source, root = str(path), Path(path).expanduser()
    keys = list(state_keys or STATE_KEYS)
    features = _info(root, source)["features"]
    _check_features(source, features, keys)
    flag_columns = [c for c in _FLAG_COLUMNS if c in features]
    columns = [*dict.fromkeys([*keys, "action", "next.reward", *flag_columns])]
    frames = _read_frames(root, source, [*columns, "episode_index", "frame_index"])
    order = np.lexsort((frames["frame_index"][:, 0], frames["episode_index"][:, 0]))
    frames = {k: v[order] for k, v in frames.items()}
    _check_finite(source, frames, [*keys, "action", "next.reward"])
    if frames["next.reward"].shape[1] != 1:
        raise DrlrError(
            f"{source}: 'next.reward' has {frames['next.reward'].shape[1]} values per frame, expected 1"
        )
    obs = torch.as_tensor(np.concatenate([frames[k] for k in keys], 1)).float()
    if obs_dim is not None and obs.shape[1] != obs_dim:
        raise DrlrError(
            f"{source}: the observation from [{', '.join(keys)}] has {obs.shape[1]} values per "
            f"frame, the env's has {obs_dim}: {_HINT}"
        )
    check_layout(source, _declared_keys(root), layout)
    last, terminal = _episode_ends(source, frames, _episode_lengths(root, source))
    nxt = torch.cat([obs[1:], obs[-1:]], 0)
    nxt[torch.as_tensor(last)] = obs[torch.as_tensor(last)]
    keep = torch.as_tensor(~last | terminal)
    n = obs.shape[0]
    td = transitions(
        obs[keep],
        torch.as_tensor(frames["action"])[keep],
        torch.as_tensor(frames["next.reward"]).reshape(n)[keep],
        nxt[keep],
        torch.as_tensor(terminal)[keep],
        torch.zeros(n, dtype=torch.bool)[keep],
    )
    td["episode"] = torch.as_tensor(frames["episode_index"][:, 0])[keep]
    td["step"] = torch.as_tensor(frames["frame_index"][:, 0])[keep]
    if td.shape[0] == 0:
        raise DrlrError(
            f"{source}: no transitions: every episode is one frame without a terminal flag"
        )
    return td


# ---------------------------------------------------------------------------------------- writing


def _feature(arr: np.ndarray) -> dict[str, Any]:
    dtype = {"b": "bool", "i": "int64", "f": "float32"}[arr.dtype.kind]
    return {"dtype": dtype, "shape": [arr.shape[1]], "names": None}


def _arrow_column(arr: np.ndarray, pa: Any) -> Any:
    """LeRobot's column types: a scalar for shape [1], a fixed-size list for longer vectors."""
    if arr.shape[1] == 1:
        return pa.array(arr[:, 0])
    return pa.FixedSizeListArray.from_arrays(pa.array(arr.reshape(-1)), arr.shape[1])


def _stats(arr: np.ndarray) -> dict[str, list]:
    as_float = arr.astype(np.float64)
    return {
        "min": arr.min(0).tolist(),
        "max": arr.max(0).tolist(),
        "mean": as_float.mean(0).tolist(),
        "std": as_float.std(0).tolist(),
        "count": [int(arr.shape[0])],
    }


def _episode_columns(i: int, start: int, ep: TensorDictBase, fps: int) -> dict[str, np.ndarray]:
    t = ep.shape[0]
    nxt = ep["next"]
    cols = {
        "observation.state": ep["observation"].reshape(t, -1).numpy().astype(np.float32),
        "action": ep["action"].reshape(t, -1).numpy().astype(np.float32),
        "next.reward": nxt["reward"].reshape(t, 1).numpy().astype(np.float32),
        "next.done": (nxt["terminated"] | nxt["truncated"]).reshape(t, 1).numpy(),
        "next.truncated": nxt["truncated"].reshape(t, 1).numpy(),
    }
    if "success" in nxt.keys():
        cols["next.success"] = nxt["success"].reshape(t, 1).bool().numpy()
    frame = np.arange(t, dtype=np.int64).reshape(t, 1)
    cols["timestamp"] = (frame / fps).astype(np.float32)
    cols["frame_index"] = frame
    cols["episode_index"] = np.full((t, 1), i, dtype=np.int64)
    cols["index"] = frame + start
    cols["task_index"] = np.zeros((t, 1), dtype=np.int64)
    return cols


def write_lerobot(
    path: str | os.PathLike,
    episodes: Sequence[TensorDictBase],
    task: str,
    fps: int = 10,
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Write complete episodes (TED trajectories ``[T]``) as a LeRobot v3.0 dataset at ``path``.

    Columns: ``observation.state``, ``action``, ``next.reward``, ``next.done`` (terminated or
    truncated), ``next.success`` (when the episodes carry ``("next", "success")``), drlr's
    ``next.truncated`` (so a time-limit end reads back as one) and LeRobot's index columns; one
    task, ``task``. ``metadata`` goes to ``meta/drlr.json``.
    """
    pa, pq = _pyarrow()
    import pandas as pd

    root = Path(path)
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise DrlrError(f"{root}: a dataset already exists there; choose another output path")
    starts = np.cumsum([0] + [ep.shape[0] for ep in episodes])
    per_episode = [_episode_columns(i, int(starts[i]), ep, fps) for i, ep in enumerate(episodes)]
    frames = {k: np.concatenate([c[k] for c in per_episode], 0) for k in per_episode[0]}
    features = {k: _feature(v) for k, v in frames.items()}
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    (root / "data" / "chunk-000").mkdir(parents=True)
    table = pa.table({k: _arrow_column(v, pa) for k, v in frames.items()})
    pq.write_table(table, root / _DATA_PATH.format(chunk_index=0, file_index=0))
    rows = []
    for i, cols in enumerate(per_episode):
        row = {"episode_index": i, "tasks": [task], "length": int(cols["index"].shape[0])}
        row.update({"data/chunk_index": 0, "data/file_index": 0})
        row.update({"dataset_from_index": int(starts[i]), "dataset_to_index": int(starts[i + 1])})
        for k, v in cols.items():
            row.update({f"stats/{k}/{s}": x for s, x in _stats(v).items()})
        row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        rows.append(row)
    pq.write_table(pa.Table.from_pylist(rows), root / _EPISODES_FILE)
    pq.write_table(
        pa.Table.from_pandas(pd.DataFrame({"task_index": [0]}, index=[task])),
        root / "meta" / "tasks.parquet",
    )
    n = int(starts[-1])
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": None,
        "total_episodes": len(episodes),
        "total_frames": n,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": int(fps),
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": _DATA_PATH,
        "video_path": None,
        "features": features,
    }
    meta = root / "meta"
    (meta / "info.json").write_text(json.dumps(info, indent=4) + "\n")
    stats = {k: _stats(v) for k, v in frames.items()}
    (meta / "stats.json").write_text(json.dumps(stats, indent=4) + "\n")
    (meta / "drlr.json").write_text(json.dumps(metadata or {}, indent=2, default=str) + "\n")
    return root
