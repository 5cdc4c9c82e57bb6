"""``reference.cache_dir``: runs that train the same reference policy train it once, and a run
that copies it from the cache computes exactly what it would have computed training it."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch
from torchrl.data import Bounded

sys.path.insert(0, str(Path(__file__).parent))
from learning_golden import OVERRIDES, _fingerprint, _scalars  # noqa: E402
from pendulum_demos import write_pendulum_demos  # noqa: E402

from drlr import DrlrError  # noqa: E402
from drlr.config import compose  # noqa: E402
from drlr.reference import policy  # noqa: E402
from drlr.reference.cache import cache_key, reference_cache  # noqa: E402
from drlr.run.training import TrainingRun  # noqa: E402


def _train(root: Path, name: str, *extra: str) -> dict:
    demos = root / "demos.npz"
    if not demos.exists():
        write_pendulum_demos(demos)
    run_dir = root / name
    cfg = compose(
        [
            *OVERRIDES,
            "total_frames=100",
            "algo=drlr",
            "algo.demo_batch_size=16",
            "algo.compare_batch_size=16",
            f"demos.path={demos}",
            f"run_dir={run_dir}",
            *extra,
        ]
    )
    run = TrainingRun(cfg)
    run.train()
    return {"scalars": _scalars(run_dir), "weights": _fingerprint(run), "dir": run_dir}


def _reference_weights(run_dir: Path) -> dict:
    payload = torch.load(run_dir / "reference.pt", map_location="cpu", weights_only=True)
    return payload["state_dict"]


@pytest.mark.parametrize("kind", ["bc", "td3bc"])
def test_a_cached_reference_is_copied_not_retrained_and_the_run_is_unchanged(
    tmp_path, monkeypatch, kind
):
    cache = tmp_path / "refcache"
    alone = _train(tmp_path, "alone", f"ref={kind}")
    first = _train(tmp_path, "first", f"ref={kind}", f"reference.cache_dir={cache}")
    assert len(list(cache.glob("*.rng.pt"))) == 1 and len(list(cache.glob("*.pt"))) == 2

    def no_training(*args, **kwargs):
        raise AssertionError("the cached reference was trained again")

    monkeypatch.setattr(policy, "train_reference", no_training)
    second = _train(tmp_path, "second", f"ref={kind}", f"reference.cache_dir={cache}")
    assert (second["dir"] / "reference.pt").read_bytes() == (
        first["dir"] / "reference.pt"
    ).read_bytes()
    weights = [_reference_weights(run["dir"]) for run in (alone, first, second)]
    assert all(w.keys() == weights[0].keys() for w in weights)
    assert all(torch.equal(w[k], weights[0][k]) for w in weights for k in w)
    for run in (first, second):  # the same losses, selections and weights as the run alone
        assert run["scalars"] == alone["scalars"] and run["weights"] == alone["weights"]
    assert alone["scalars"]["bootstrap_ref_selected"]  # the reference took part in the run


def test_the_key_changes_with_the_seed_the_reference_config_and_the_demos():
    spec = Bounded(-torch.ones(1), torch.ones(1), (1,))
    ref_cfg = {"kind": "bc", "steps": 100, "ensemble": 1}
    base = cache_key(ref_cfg, "demos-a", 10, 3, spec)
    assert base == cache_key(dict(ref_cfg), "demos-a", 10, 3, spec)
    others = [
        cache_key(ref_cfg, "demos-a", 11, 3, spec),
        cache_key({**ref_cfg, "steps": 200}, "demos-a", 10, 3, spec),
        cache_key(ref_cfg, "demos-b", 10, 3, spec),
        cache_key(ref_cfg, "demos-a", 10, 4, spec),
        cache_key(ref_cfg, "demos-a", 10, 3, Bounded(-2 * torch.ones(1), torch.ones(1), (1,))),
    ]
    assert len({base, *others}) == 6


def test_a_cache_dir_that_cannot_be_a_folder_or_a_broken_entry_is_one_clear_error(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(DrlrError, match="reference.cache_dir=.*cannot create it"):
        reference_cache(str(afile / "sub"))
    cache = reference_cache(str(tmp_path / "cache"))
    cache.checkpoint("k").write_bytes(b"ckpt")
    cache.rng_state("k").write_bytes(b"not a tensor")
    with pytest.raises(DrlrError, match="is not a drlr reference-cache entry"):
        cache.fetch("k", tmp_path / "run" / "reference.pt")
    assert cache.fetch("missing", tmp_path / "run" / "reference.pt") is None
    assert reference_cache(None) is None and reference_cache("") is None
