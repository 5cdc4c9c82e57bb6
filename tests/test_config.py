"""Config composition: defaults, overrides, clear errors, resume."""

import pytest
from omegaconf import OmegaConf

from drlr import DrlrError
from drlr.config import compose


def test_defaults_compose_to_drlr_on_bucket_loading():
    cfg = compose([])
    assert cfg.env.name == "bucket_loading"
    assert cfg.algo.name == "drlr" and cfg.algo.uses_reference
    assert cfg.collector.kind == "single"
    assert list(cfg.logger.backends) == ["csv", "wandb"]


def test_overrides_apply():
    cfg = compose(["env=mountain_car", "collector=multisync", "collector.num_workers=3", "seed=7"])
    assert (cfg.env.name, cfg.collector.kind, cfg.collector.num_workers, cfg.seed) == (
        "MountainCarContinuous-v0",
        "multisync",
        3,
        7,
    )


@pytest.mark.parametrize(
    "override, words",
    [
        ("foo=1", ["unknown config key 'foo'"]),
        ("algo.lr_typo=1", ["algo.lr_typo"]),
        ("algo=nope", ["unknown algo 'nope'", "sac"]),
    ],
)
def test_bad_override_is_one_clear_line(override, words):
    with pytest.raises(DrlrError) as err:
        compose([override])
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


def test_resume_uses_saved_config_and_rejects_unknown_keys(tmp_path):
    cfg = compose(["seed=5", "total_frames=100"])
    OmegaConf.save(cfg, tmp_path / "config.yaml")
    resumed = compose([f"resume={tmp_path}", "total_frames=300"])
    assert (resumed.seed, resumed.total_frames, resumed.resume) == (5, 300, str(tmp_path))
    with pytest.raises(DrlrError, match="nokey"):
        compose([f"resume={tmp_path}", "algo.nokey=1"])
    with pytest.raises(DrlrError, match="cannot change"):
        compose([f"resume={tmp_path}", "algo=td3"])
