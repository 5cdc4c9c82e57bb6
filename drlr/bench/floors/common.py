"""Shared parts of the raw-PyTorch floors of ``drlr bench`` (:mod:`drlr.bench.floors`).

The command line, the env (gymnasium directly; project tasks through their TorchRL env, the only
form they exist in), the ring buffer, per-part timers, the base class of a floor program, the
timed loop, stacked MLP ensembles and the fused soft update.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from drlr.bench.result import FLOOR_PARTS, window_result


class PartTimers:
    """CPU seconds of this thread spent in each named part; ``with timers("env"): ...``.

    Thread CPU time, not wall time: a part's cost does not grow when another process shares the core.
    """

    def __init__(self) -> None:
        self.total = dict.fromkeys(FLOOR_PARTS, 0.0)
        self._name, self._t0 = "", 0.0

    def __call__(self, name: str) -> PartTimers:
        self._name = name
        return self

    def __enter__(self) -> None:
        self._t0 = time.thread_time()

    def __exit__(self, *exc: Any) -> None:
        self.total[self._name] += time.thread_time() - self._t0


def transition_columns(obs_dim: int, act_dim: int) -> dict[str, int]:
    """The ring buffer's columns of a transition and their widths."""
    return {"obs": obs_dim, "action": act_dim, "reward": 1, "next_obs": obs_dim, "terminated": 1}


class RingBuffer:
    """Rows of named columns in preallocated numpy arrays, overwritten oldest first; uniform
    sampling. ``sample`` returns a dict of tensors (the columns asked for, default all)."""

    def __init__(self, capacity: int, columns: Mapping[str, int], seed: int) -> None:
        self.columns = {k: np.zeros((capacity, w), np.float32) for k, w in columns.items()}
        self.capacity, self.size, self.cursor = capacity, 0, 0
        self.rng = np.random.default_rng(seed)

    def add(self, **row: Any) -> None:
        i = self.cursor
        for key, array in self.columns.items():
            array[i] = row[key]
        self.cursor = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def extend(self, rows: Mapping[str, np.ndarray]) -> None:
        """Append ``rows`` (equal-length arrays by column; fewer than ``capacity``)."""
        n = len(next(iter(rows.values())))
        idx = (self.cursor + np.arange(n)) % self.capacity
        for key, array in self.columns.items():
            array[idx] = np.asarray(rows[key], np.float32).reshape(n, -1)
        self.cursor = int((self.cursor + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, n: int, keys: Sequence[str] | None = None) -> dict[str, torch.Tensor]:
        idx = self.rng.integers(0, self.size, n)
        keys = self.columns if keys is None else keys
        return {k: torch.from_numpy(self.columns[k][idx]) for k in keys}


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


def parse_args(
    description: str,
    argv: Sequence[str] | None = None,
    extra: Callable[[argparse.ArgumentParser], None] | None = None,
) -> argparse.Namespace:
    """The floors' common options, plus those ``extra`` adds."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--env-json", required=True, help="the env config (drlr's env group), JSON")
    p.add_argument("--algo-json", required=True, help="the algo config (configs/algo/*.yaml), JSON")
    p.add_argument("--init-random", type=int, default=200, help="random-action frames, no updates")
    p.add_argument("--warmup", type=int, default=200, help="frames with updates before timing")
    p.add_argument("--frames", type=int, default=1000, help="timed frames (collection + updates)")
    p.add_argument("--capacity", type=int, default=100_000, help="ring buffer size")
    p.add_argument("--seed", type=int, default=0)
    if extra is not None:
        extra(p)
    return p.parse_args(argv)


def setup(args: argparse.Namespace):
    """Seeds, one torch thread, the task; returns (task, env_cfg, algo_cfg)."""
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    env_cfg, algo_cfg = json.loads(args.env_json), json.loads(args.algo_json)
    return make_task(env_cfg, args.seed), env_cfg, algo_cfg


class FloorProgram:
    """A floor: acting, storing a transition and ``utd`` gradient steps per env frame.

    Subclasses build their nets in ``__init__`` and define :meth:`act` and :meth:`one_update`;
    ``task`` is anything with ``obs_dim``, ``act_dim``, ``low`` and ``high``.
    """

    program = "floor"

    def __init__(self, task, algo: Mapping[str, Any], capacity: int, seed: int) -> None:
        self.obs_dim, self.act_dim = task.obs_dim, task.act_dim
        self.low, self.high = task.low, task.high
        self.algo = algo
        self.timers = PartTimers()
        self.buffer = RingBuffer(capacity, self.columns(), seed)
        self.batch_size = int(algo["batch_size"])
        self.utd = max(1, round(float(algo["utd"])))
        self.gamma, self.tau = float(algo["gamma"]), float(algo["tau"])
        self.clip = algo.get("grad_clip")
        self.count = 0

    def columns(self) -> dict[str, int]:
        return transition_columns(self.obs_dim, self.act_dim)

    def act(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def one_update(self) -> None:
        raise NotImplementedError

    def store(self, obs, action, reward: float, next_obs, terminated: bool) -> None:
        with self.timers("replay"):
            self.buffer.add(
                obs=obs, action=action, reward=reward, next_obs=next_obs, terminated=terminated
            )

    def update(self) -> None:
        for _ in range(self.utd):
            self.one_update()
            self.count += 1

    def result_extras(self) -> dict[str, Any]:
        """Extra fields of the result line (diagnostics of the floor's own run)."""
        return {}


def run_loop(args: argparse.Namespace, task, floor: FloorProgram) -> dict[str, Any]:
    """Collect one env step, then ``utd`` updates, timing the last ``args.frames`` frames."""
    rng = np.random.default_rng(args.seed)
    timers = floor.timers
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
                action = floor.act(obs)
        with timers("env"):
            next_obs, rew, term, trunc = task.step(action)
        floor.store(obs, action, rew, next_obs, term)
        obs = next_obs
        if term or trunc:
            with timers("env"):
                obs = task.reset()
        if frame >= args.init_random:
            floor.update()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    parts = {k: timers.total[k] - parts0[k] for k in FLOOR_PARTS}
    result = window_result(args.frames, wall, cpu, parts)
    return {"program": floor.program, **result, **floor.result_extras()}


def soft_update(target: list[torch.Tensor], source: list[torch.Tensor], tau: float) -> None:
    """target <- (1 - tau) target + tau source, fused over all tensors."""
    with torch.no_grad():
        torch._foreach_lerp_(target, source, tau)


def clip_and_step(optimizer: torch.optim.Optimizer, params: list, clip: float | None) -> None:
    if clip:
        torch.nn.utils.clip_grad_norm_(params, clip)
    optimizer.step()


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers of ``sizes`` with ReLU between them."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class StackedMLP(nn.Module):
    """``n`` MLPs of one shape as stacked weights, one batched matmul per layer:
    ``forward(x [B, in]) -> [n, B, out]``. Hidden layers: Linear -> (LayerNorm) -> ReLU."""

    def __init__(
        self, n: int, in_dim: int, hidden: list[int], out_dim: int, layer_norm: bool
    ) -> None:
        super().__init__()
        sizes = [in_dim, *hidden, out_dim]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        self.ln_w = nn.ParameterList()
        self.ln_b = nn.ParameterList()
        for i in range(len(sizes) - 1):
            bound = 1 / math.sqrt(sizes[i])  # nn.Linear's default init
            self.weights.append(
                nn.Parameter(torch.empty(n, sizes[i], sizes[i + 1]).uniform_(-bound, bound))
            )
            self.biases.append(
                nn.Parameter(torch.empty(n, 1, sizes[i + 1]).uniform_(-bound, bound))
            )
            if layer_norm and i < len(sizes) - 2:
                self.ln_w.append(nn.Parameter(torch.ones(n, 1, sizes[i + 1])))
                self.ln_b.append(nn.Parameter(torch.zeros(n, 1, sizes[i + 1])))
        self.n, self.layer_norm = n, layer_norm

    def forward(self, x: torch.Tensor, detach: bool = False) -> torch.Tensor:
        d = (lambda p: p.detach()) if detach else (lambda p: p)  # noqa: E731
        h = x.unsqueeze(0).expand(self.n, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(d(b), h, d(w))
            if i < last:
                if self.layer_norm:
                    h = F.layer_norm(h, h.shape[-1:]) * d(self.ln_w[i]) + d(self.ln_b[i])
                h = F.relu(h)
        return h
