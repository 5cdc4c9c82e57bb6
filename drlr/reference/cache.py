"""A folder of trained reference policies that runs share (``reference.cache_dir``).

Two runs that train the same reference policy mu (the same ``ref`` config, demos, seed and
specs: a DRLR and an IBRL cell of one demo set and seed in a sweep) train it once: the first
stores its ``reference.pt`` here under a key of those inputs, the next copies it into its own run
dir instead of training. TD3+BC's 50,000 steps take about 13 minutes of one core, so a sweep of
two methods over demo sets and seeds saves that much per pair of cells.

A cached reference changes nothing a run computes. :func:`drlr.reference.policy.train_reference`
seeds torch's global generator itself, so the generator's state after training depends only on
the key's inputs; the cache stores that state beside the checkpoint and a run that loads the
checkpoint sets it, so the RL part starts from the same weights and draws the same numbers as in
a run that trained mu itself (``tests/test_reference_cache.py`` compares two runs' evaluations).

The key does not cover drlr's own code: after changing how references are trained, use a new
folder. Entries are written atomically (a temp file, then rename), so cells running side by side
may share the folder; two that miss the same key at once both train and store the same file.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from drlr import DrlrError
from drlr.files.output_files import atomic_output


def cache_key(
    ref_cfg: Mapping[str, Any], fingerprint: str, seed: int, obs_dim: int, action_spec
) -> str:
    """A digest of what a trained reference depends on: its config, the demos' fingerprint, the
    seed, the specs and torch's version (another version may train other weights)."""
    inputs = {
        "ref_cfg": dict(ref_cfg),
        "fingerprint": fingerprint,
        "seed": int(seed),
        "obs_dim": int(obs_dim),
        "action_low": action_spec.space.low.cpu().tolist(),
        "action_high": action_spec.space.high.cpu().tolist(),
        "torch": torch.__version__,
    }
    text = json.dumps(inputs, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class ReferenceCache:
    """The cache folder: ``<key>.pt`` (a reference checkpoint) and ``<key>.rng.pt`` (torch's
    generator state after training it)."""

    folder: Path

    def checkpoint(self, key: str) -> Path:
        return self.folder / f"{key}.pt"

    def rng_state(self, key: str) -> Path:
        return self.folder / f"{key}.rng.pt"

    def fetch(self, key: str, into: Path) -> torch.Tensor | None:
        """Copy entry ``key``'s checkpoint to ``into``; return torch's generator state as training
        left it (to set once the checkpoint is loaded, since building the module draws from the
        generator), or None on a miss (no complete entry)."""
        ckpt, rng = self.checkpoint(key), self.rng_state(key)
        if not (ckpt.is_file() and rng.is_file()):
            return None
        try:
            state = torch.load(rng, map_location="cpu", weights_only=True)
        except Exception as err:  # a truncated or foreign file
            raise DrlrError(
                f"{rng} is not a drlr reference-cache entry ({type(err).__name__}): delete it "
                "and its .pt, or choose another reference.cache_dir"
            ) from err
        with atomic_output(into) as tmp:
            shutil.copyfile(ckpt, tmp)
        return state

    def store(self, key: str, trained: Path) -> None:
        """Store the run's freshly trained ``trained`` checkpoint with torch's generator state now
        (right after training); the state goes first, so a complete ``.pt`` has its state."""
        with atomic_output(self.rng_state(key)) as tmp:
            torch.save(torch.get_rng_state(), tmp)
        with atomic_output(self.checkpoint(key)) as tmp:
            shutil.copyfile(trained, tmp)


def reference_cache(cache_dir: str | None) -> ReferenceCache | None:
    """The cache of ``reference.cache_dir`` (created if missing), or None when it is unset."""
    if not cache_dir:
        return None
    folder = Path(cache_dir).expanduser()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DrlrError(
            f"reference.cache_dir={cache_dir}: cannot create it ({err.strerror}); choose a "
            "writable folder"
        ) from err
    return ReferenceCache(folder)
