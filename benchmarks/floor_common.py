"""Shared parts of the raw-PyTorch floors (``floor_sac.py``, ``floor_td3.py``) of ``drlr bench``.

A floor is the same training maths as drlr's loop, written as plainly and as fast as PyTorch
allows: ``nn.Linear`` nets, a numpy ring buffer, one env, no TensorDict. This module holds what
both floors share: the command line, the env (gymnasium directly; project tasks through their
TorchRL env, the only form they exist in), the ring buffer, per-part timers, the timed window and
the JSON result line that ``drlr bench`` reads.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

PARTS = ("acting", "env", "replay", "loss_forward", "backward", "optimiser", "target_update")


class PartTimers:
    """CPU seconds of this thread spent in each named part; ``with timers("env"): ...``.

    Thread CPU time, not wall time: a part's cost does not grow when another process shares the core.
    """

    def __init__(self) -> None:
        self.total = dict.fromkeys(PARTS, 0.0)
        self._name, self._t0 = "", 0.0

    def __call__(self, name: str) -> PartTimers:
        self._name = name
        return self

    def __enter__(self) -> None:
        self._t0 = time.thread_time()

    def __exit__(self, *exc: Any) -> None:
        self.total[self._name] += time.thread_time() - self._t0


class RingBuffer:
    """Transitions in preallocated numpy arrays, overwritten oldest first; uniform sampling."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, seed: int) -> None:
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.act = np.zeros((capacity, act_dim), np.float32)
        self.rew = np.zeros((capacity, 1), np.float32)
        self.term = np.zeros((capacity, 1), np.float32)
        self.capacity, self.size, self.cursor = capacity, 0, 0
        self.rng = np.random.default_rng(seed)

    def add(self, obs, act, rew: float, next_obs, term: bool) -> None:
        i = self.cursor
        self.obs[i], self.act[i], self.rew[i], self.next_obs[i], self.term[i] = (
            obs,
            act,
            rew,
            next_obs,
            term,
        )
        self.cursor = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, n: int) -> tuple[torch.Tensor, ...]:
        idx = self.rng.integers(0, self.size, n)
        arrays = (self.obs, self.act, self.rew, self.next_obs, self.term)
        return tuple(torch.from_numpy(a[idx]) for a in arrays)


class GymTask:
    """A gymnasium env: ``reset() -> obs``, ``step(a) -> (obs, reward, terminated, truncated)``."""

    def __init__(self, name: str, max_steps: int | None, seed: int) -> None:
        import gymnasium as gym

        kwargs = {"max_episode_steps": max_steps} if max_steps else {}
        self.env = gym.make(name, **kwargs)
        self.env.action_space.seed(seed)
        self._seed = seed
        space = self.env.action_space
        self.obs_dim = int(np.prod(self.env.observation_space.shape))
        self.act_dim = int(np.prod(space.shape))
        self.low, self.high = space.low.astype(np.float32), space.high.astype(np.float32)

    def reset(self) -> np.ndarray:
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None
        return obs.astype(np.float32)

    def step(self, action: np.ndarray):
        obs, rew, term, trunc, _ = self.env.step(action)
        return obs.astype(np.float32), float(rew), bool(term), bool(trunc)


class TorchRLTask:
    """A project task (bucket loading, open drawer) through its TorchRL env, one env."""

    def __init__(self, env_cfg: dict[str, Any], seed: int) -> None:
        from drlr.envs import make_base_env

        self.env = make_base_env(env_cfg, num_envs=1, seed=seed)
        spec = self.env.action_spec_unbatched
        self.obs_dim = int(self.env.observation_spec["observation"].shape[-1])
        self.act_dim = int(spec.shape[-1])
        self.low = spec.space.low.numpy().astype(np.float32)
        self.high = spec.space.high.numpy().astype(np.float32)
        self._td = None

    def reset(self) -> np.ndarray:
        self._td = self.env.reset()
        return self._td["observation"].reshape(-1).numpy().astype(np.float32)

    def step(self, action: np.ndarray):
        td = self._td
        td.set("action", torch.from_numpy(action).reshape(self.env.action_spec.shape))
        nxt = self.env.step(td)["next"]
        self._td = nxt.exclude("reward", "done", "terminated", "truncated")
        flag = lambda key: bool(nxt[key].reshape(-1)[0])  # noqa: E731
        obs = nxt["observation"].reshape(-1).numpy().astype(np.float32)
        return obs, float(nxt["reward"].reshape(-1)[0]), flag("terminated"), flag("truncated")


def make_task(env_cfg: dict[str, Any], seed: int):
    from drlr.envs import PROJECT_ENVS

    if env_cfg["name"] in PROJECT_ENVS:
        return TorchRLTask(env_cfg, seed)
    return GymTask(env_cfg["name"], env_cfg.get("max_episode_steps"), seed)


def parse_args(description: str) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--env-json", required=True, help="the env config (drlr's env group), JSON")
    p.add_argument("--algo-json", required=True, help="the algo config (configs/algo/*.yaml), JSON")
    p.add_argument("--init-random", type=int, default=200, help="random-action frames, no updates")
    p.add_argument("--warmup", type=int, default=200, help="frames with updates before timing")
    p.add_argument("--frames", type=int, default=1000, help="timed frames (collection + updates)")
    p.add_argument("--capacity", type=int, default=100_000, help="ring buffer size")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--reference", action="store_true", help="also do IBRL's reference-policy work (floor_td3)"
    )
    return p.parse_args()


def setup(args: argparse.Namespace):
    """Seeds, one torch thread, the task; returns (task, env_cfg, algo_cfg)."""
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    env_cfg, algo_cfg = json.loads(args.env_json), json.loads(args.algo_json)
    return make_task(env_cfg, args.seed), env_cfg, algo_cfg


def run_loop(
    args: argparse.Namespace,
    task,
    buffer: RingBuffer,
    act: Callable[[np.ndarray], np.ndarray],
    update: Callable[[], None],
    timers: PartTimers,
    program: str,
) -> dict[str, Any]:
    """Collect one env step, then ``utd`` updates (inside ``update``), timing the last frames."""
    rng = np.random.default_rng(args.seed)
    obs = task.reset()
    start = args.init_random + args.warmup
    stop = start + args.frames
    t0 = c0 = 0.0
    parts0: dict[str, float] = {}
    for frame in range(stop):
        if frame == start:
            t0, c0, parts0 = time.perf_counter(), time.process_time(), dict(timers.total)
        with timers("acting"):
            if frame < args.init_random:
                action = rng.uniform(task.low, task.high).astype(np.float32)
            else:
                action = act(obs)
        with timers("env"):
            next_obs, rew, term, trunc = task.step(action)
        with timers("replay"):
            buffer.add(obs, action, rew, next_obs, term)
        obs = next_obs
        if term or trunc:
            with timers("env"):
                obs = task.reset()
        if frame >= args.init_random:
            update()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    parts = {k: 1e3 * (timers.total[k] - parts0[k]) / args.frames for k in PARTS}
    parts["other"] = max(0.0, 1e3 * cpu / args.frames - sum(parts.values()))
    return {
        "program": program,
        "frames": args.frames,
        "wall_s": wall,
        "cpu_s": cpu,
        "steps_per_s": args.frames / wall,
        "cpu_ms_per_step": 1e3 * cpu / args.frames,
        "parts_ms": parts,
        "pid": os.getpid(),
    }


def report(result: dict[str, Any]) -> None:
    """The result as the last stdout line (``drlr bench`` parses it)."""
    sys.stdout.write("BENCH_RESULT " + json.dumps(result) + "\n")
    sys.stdout.flush()


def soft_update(target: list[torch.Tensor], source: list[torch.Tensor], tau: float) -> None:
    """target <- (1 - tau) target + tau source, fused over all tensors."""
    with torch.no_grad():
        torch._foreach_lerp_(target, source, tau)


def clip_and_step(optimizer: torch.optim.Optimizer, params: list, clip: float | None) -> None:
    if clip:
        torch.nn.utils.clip_grad_norm_(params, clip)
    optimizer.step()
