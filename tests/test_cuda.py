"""The GPU path (``device=cuda``, :mod:`drlr.run.placement`): a run trains with its learner on the
GPU, checkpoints, resumes on the CPU, evaluates and exports from there. Needs a CUDA device;
skipped elsewhere (the README says what has been run on a GPU)."""

from __future__ import annotations

import pytest
import torch
from conftest import FAST
from pendulum_demos import write_pendulum_demos

from drlr.cli import main
from drlr.config import compose
from drlr.run.training import TrainingRun
from drlr.sweep.record import checkpoint_frames

pytestmark = pytest.mark.skipif(
    not torch.cuda.is_available(),
    reason="no CUDA device here: the GPU path (device=cuda) runs only where PyTorch sees a GPU",
)


def _args(tmp_path, env: str, algo: str) -> list[str]:
    demos = write_pendulum_demos(tmp_path / "demos.npz") if env == "pendulum" else None
    return [
        f"env={env}",
        f"algo={algo}",
        *FAST,
        *([f"demos.path={demos}"] if demos else []),
        "logger=csv",
        "total_frames=300",
        "init_random_frames=100",
        "eval.interval=300",
        "eval.episodes=1",
        "checkpoint.interval=300",
        "log_interval=100",
        "ref.steps=50",
        "reference.eval_episodes=1",
        f"run_dir={tmp_path / 'run'}",
    ]


def _on(module: torch.nn.Module, kind: str) -> bool:
    tensors = [*module.parameters(), *module.buffers()]
    return bool(tensors) and all(t.device.type == kind for t in tensors)


@pytest.mark.parametrize("algo", ["sac", "drlr", "ibrl"])
def test_a_cuda_run_resumes_evaluates_and_exports_on_the_cpu(tmp_path, algo):
    run = TrainingRun(compose([*_args(tmp_path, "pendulum", algo), "device=cuda"]))
    assert _on(run.algorithm.loss, "cuda") and _on(run.algorithm.exploration_policy, "cuda")
    result = run.train()
    assert result["frames"] == 300 and torch.isfinite(
        torch.tensor(result["eval"]["eval/rl/return"])
    )
    run_dir = tmp_path / "run"
    assert main(["train", f"resume={run_dir}", "device=cpu", "total_frames=400"]) == 0
    assert checkpoint_frames(run_dir) == 400
    assert main(["eval", f"checkpoint={run_dir}", "episodes=1"]) == 0
    out = tmp_path / "policy.pt"
    assert main(["export", f"checkpoint={run_dir}", "format=torchscript", f"out={out}"]) == 0
    assert out.is_file()


def test_a_cpu_run_resumes_on_the_gpu(tmp_path):
    assert main(["train", *_args(tmp_path, "pendulum", "drlr"), "device=cpu"]) == 0
    run_dir = tmp_path / "run"
    assert main(["train", f"resume={run_dir}", "device=cuda", "total_frames=400"]) == 0
    assert checkpoint_frames(run_dir) == 400


def test_the_bucket_task_steps_on_the_gpu_with_env_device_auto(tmp_path):
    cfg = compose([*_args(tmp_path, "bucket_loading", "drlr"), "device=cuda", "env.device=auto"])
    run = TrainingRun(cfg)
    assert run.env_device.type == "cuda" and run.eval_env.device.type == "cuda"
    result = run.train()
    assert result["frames"] == 300 and "eval/hybrid/success" in result["eval"]
