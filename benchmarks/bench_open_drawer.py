"""Open-drawer env speed: single-env steps/s with random actions and 84x84 rendering frames/s.

Numbers printed:

- ``step_and_maybe_reset``: TorchRL's collector loop (``env.step_and_maybe_reset``), random
  actions drawn beforehand, auto-resets included;
- ``rollout``: ``env.rollout`` with the env's random policy (stacks the trajectory);
- ``mj_step``: the 10 MuJoCo substeps alone (the physics floor);
- ``render``: offscreen 84x84 frames/s with the visual and the collision meshes (MUJOCO_GL=egl);
- the 1-minute load average before and after (2 cores shared by several users). Run::

    MUJOCO_GL=egl /work/venv/bin/python benchmarks/bench_open_drawer.py [--steps 3000]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import torch  # noqa: E402

from drlr.envs.open_drawer import SUBSTEPS, OpenDrawerEnv  # noqa: E402


def bench_step(steps: int) -> float:
    env = OpenDrawerEnv(num_envs=1, seed=0)
    actions = torch.rand(steps + 10, 9) * 2 - 1
    td = env.reset()
    for i in range(10):  # warm-up
        td["action"] = actions[i]
        _, td = env.step_and_maybe_reset(td)
    start = time.perf_counter()
    for i in range(steps):
        td["action"] = actions[10 + i]
        _, td = env.step_and_maybe_reset(td)
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def bench_rollout(steps: int) -> float:
    env = OpenDrawerEnv(num_envs=1, seed=0)
    env.rollout(20)
    start = time.perf_counter()
    done = 0
    while done < steps:
        done += env.rollout(500, break_when_any_done=False).shape[-1]
    rate = done / (time.perf_counter() - start)
    env.close()
    return rate


def bench_physics(steps: int) -> float:
    env = OpenDrawerEnv(num_envs=1, seed=0)
    env.reset()
    model, data = env.model, env.datas[0]
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data, nstep=SUBSTEPS)
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def bench_render(frames: int, geoms: str) -> float:
    env = OpenDrawerEnv(num_envs=1, seed=0, render_width=84, render_height=84, render_geoms=geoms)
    env.reset()
    env.render()  # context creation
    start = time.perf_counter()
    for _ in range(frames):
        env.render()
    rate = frames / (time.perf_counter() - start)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--frames", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"load average (1 min) before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"step_and_maybe_reset: {bench_step(args.steps):8.0f} env steps/s (random actions)")
    print(f"rollout:              {bench_rollout(args.steps):8.0f} env steps/s (random actions)")
    print(
        f"mj_step x{SUBSTEPS}:          {bench_physics(args.steps):8.0f} env steps/s (physics only)"
    )
    for geoms in ("visual", "collision"):
        print(f"render 84x84 {geoms:9s}: {bench_render(args.frames, geoms):6.0f} frames/s")
    print(f"load average (1 min) after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
