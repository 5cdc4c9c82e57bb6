"""``device=``: where the learner lives (:mod:`drlr.run.placement`), checked on any machine.

The CUDA path itself is exercised by ``tests/test_cuda.py``, which needs a GPU.
"""

from __future__ import annotations

import learning_golden
import pytest
import torch
from learning_golden import EARLY_FRAMES, record

from drlr import DrlrError
from drlr.cli import main
from drlr.config import compose
from drlr.data import MixedSampler, make_online_replay
from drlr.envs import make_env
from drlr.run.placement import (
    CPU,
    cast_env,
    collector_devices,
    env_device,
    resolve_device,
)

CUDA = torch.device("cuda")
no_gpu = pytest.mark.skipif(torch.cuda.is_available(), reason="checks a machine without CUDA")


@no_gpu
def test_device_cpu_trains_bitwise_what_the_default_trains_here(tmp_path, monkeypatch, one_thread):
    base = [o for o in learning_golden.OVERRIDES if not o.startswith("device=")]
    monkeypatch.setattr(learning_golden, "OVERRIDES", base)
    default = record("drlr", tmp_path, EARLY_FRAMES)  # device: auto, the CPU here
    explicit = record("drlr", tmp_path, EARLY_FRAMES, ("device=cpu",))
    assert default["weights"] == explicit["weights"]
    assert default["scalars"] == explicit["scalars"] and default["scalars"]["loss_qvalue"]


@no_gpu
def test_auto_is_the_cpu_without_cuda_and_cuda_is_refused_in_one_line():
    assert resolve_device("auto") == CPU and resolve_device(None) == CPU
    assert resolve_device("cpu") == CPU
    for name in ("cuda", "cuda:0"):
        with pytest.raises(DrlrError, match=r"no CUDA device here: use device=cpu"):
            resolve_device(name)


def test_device_names_are_checked_when_the_config_is_composed():
    assert compose(["device=cuda:1"]).device == "cuda:1"  # whether it exists: when built
    for bad in ("tpu", "cuda:x", "gpu"):
        with pytest.raises(DrlrError, match="expected auto, cpu, cuda or cuda:N"):
            compose([f"device={bad}"])
    with pytest.raises(DrlrError, match="env.device"):
        compose(["env.device=cuda"])  # a task steps on the CPU or, auto, on the learner's device


@no_gpu
def test_train_on_a_missing_gpu_exits_2_with_one_line_and_no_run_dir(tmp_path, capsys):
    run_dir = tmp_path / "run"
    assert main(["train", "env=pendulum", "algo=sac", "device=cuda", f"run_dir={run_dir}"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "device=cuda" in err[0] and "device=cpu" in err[0], err
    assert not run_dir.exists()


def test_only_a_torch_native_task_follows_the_learner_with_env_device_auto():
    assert env_device({"name": "bucket_loading", "device": "auto"}, CUDA) == CUDA
    assert env_device({"name": "bucket_loading", "device": "cpu"}, CUDA) == CPU
    assert env_device({"name": "bucket_loading"}, CUDA) == CPU
    assert env_device({"name": "open_drawer", "device": "auto"}, CUDA) == CPU  # MuJoCo
    assert env_device({"name": "bucket_loading", "device": "auto"}, CPU) == CPU


def test_on_the_cpu_the_collector_and_the_sampler_keep_torchrl_defaults(tmp_path):
    assert collector_devices(CPU, CPU) == {}
    assert collector_devices(CUDA, CPU) == {
        "policy_device": CUDA,
        "env_device": CPU,
        "storing_device": CPU,  # the replay lives in host memory
    }
    assert collector_devices(CUDA, CUDA)["env_device"] == CUDA
    replay = make_online_replay(100, 0.6, 0.4, tmp_path / "scratch")
    assert MixedSampler(replay, None, 8, device="cpu").device is None  # no copy per batch
    assert MixedSampler(replay, None, 8, device=CUDA).device == CUDA


def test_the_eval_env_is_cast_only_when_it_steps_elsewhere():
    env = make_env({"name": "bucket_loading"}, seed=0)
    assert cast_env(env, CPU) is env
    transforms = len(env.transform)
    cast = cast_env(env, torch.device("meta"))  # a device other than the env's, without a GPU
    assert cast is env and len(env.transform) == transforms + 1
    assert type(env.transform[-1]).__name__ == "DeviceCastTransform"
