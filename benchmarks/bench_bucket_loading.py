"""Env steps per second of the bucket-loading env at N = 1, 64 and 1024 parallel envs.

Two numbers per N: ``step`` times ``env.step`` + ``step_mdp`` with random actions (the raw env),
``rollout`` times ``env.rollout`` (TorchRL's loop, auto-resets included). Steps/s counts env steps
(N per call). Run::

    /work/venv/bin/python benchmarks/bench_bucket_loading.py [--steps 300] [--device cpu]
"""

from __future__ import annotations

import argparse
import time

import torch
from torchrl.envs.utils import step_mdp

from drlr.envs.bucket_loading import make_bucket_loading_env


def bench_step(num_envs: int, steps: int, device: str) -> float:
    """Steps/s of a plain step loop (random actions drawn beforehand)."""
    env = make_bucket_loading_env(num_envs=num_envs, seed=0, device=device)
    td = env.reset()
    actions = torch.rand(steps, num_envs, 3, device=device) * 2 - 1
    for i in range(10):  # warm-up
        td["action"] = actions[i]
        td = step_mdp(env.step(td))
    _sync(device)
    start = time.perf_counter()
    for i in range(steps):
        td["action"] = actions[i]
        td = step_mdp(env.step(td))
    _sync(device)
    return num_envs * steps / (time.perf_counter() - start)


def bench_rollout(num_envs: int, steps: int, device: str) -> float:
    """Steps/s of ``env.rollout`` with random actions and auto-resets."""
    env = make_bucket_loading_env(num_envs=num_envs, seed=0, device=device)
    env.rollout(10, break_when_any_done=False)
    _sync(device)
    start = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    _sync(device)
    return num_envs * steps / (time.perf_counter() - start)


def _sync(device: str) -> None:
    if str(device).startswith("cuda"):
        torch.cuda.synchronize()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024])
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(
        f"device={args.device} torch threads={torch.get_num_threads()} steps per size={args.steps}"
    )
    for n in args.sizes:
        step = bench_step(n, args.steps, args.device)
        roll = bench_rollout(n, args.steps, args.device)
        print(f"N={n:5d}  step: {step:12,.0f} env steps/s   rollout: {roll:12,.0f} env steps/s")


if __name__ == "__main__":
    main()
