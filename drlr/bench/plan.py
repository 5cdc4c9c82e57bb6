"""The plan of one ``drlr bench`` call: its options, frame budgets, cores and programs."""

from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drlr import DrlrError
from drlr.bench.families import FLOORS, floor_of
from drlr.bench.inputs import prepare_inputs
from drlr.bench.overrides import (
    algo_overrides,
    as_list,
    compose_for,
    env_overrides,
    replay_capacity,
)
from drlr.run.placement import resolve_device

DEFAULTS: dict[str, Any] = {
    "env": "HalfCheetah-v5,open_drawer",
    "algos": "sac,drlr",
    "frames": 600,
    "rounds": 3,
    "warmup": None,
    "cores": None,
    "seed": 0,
    "ref_steps": None,
    "device": "cpu",  # drlr's learner (the floors run on the CPU; docs/devices.md)
    "out": None,
}


@dataclass
class Job:
    """One program of a round: a floor or a drlr algo on one env."""

    env: str
    program: str  # a floor of drlr.bench.families.FLOORS | an algo name
    command: list[str]


@dataclass
class Plan:
    """Programs, frame budgets and the prepared inputs of one ``drlr bench`` call."""

    envs: list[str]
    algos: list[str]
    frames: int
    warmup: int
    batch: int
    rounds: int
    cores: list[int]
    seed: int
    ref_steps: int | None
    workdir: Path
    device: str = "cpu"
    jobs: list[Job] = field(default_factory=list)


def make_plan(opts: dict[str, Any], workdir: Path) -> Plan:
    algos = as_list(opts["algos"])
    for algo in algos:
        floor_of(algo)
    frames = int(opts["frames"])
    if frames < 1 or int(opts["rounds"]) < 1:
        raise DrlrError("frames and rounds must be >= 1")
    batch = min(200, frames)  # collector.frames_per_batch: drlr's default, or less for tiny runs
    frames = -(-frames // batch) * batch
    warmup = batch if opts["warmup"] is None else -(-int(opts["warmup"]) // batch) * batch
    available = sorted(os.sched_getaffinity(0))
    cores = [int(c) for c in as_list(opts["cores"])] if opts["cores"] is not None else available
    if not cores or any(c not in available for c in cores):
        raise DrlrError(f"cores={opts['cores']}: choose cores among {available}")
    return Plan(
        envs=as_list(opts["env"]),
        algos=algos,
        frames=frames,
        warmup=warmup,
        batch=batch,
        rounds=int(opts["rounds"]),
        cores=cores,
        seed=int(opts["seed"]),
        ref_steps=None if opts["ref_steps"] is None else int(opts["ref_steps"]),
        workdir=workdir,
        device=str(resolve_device(opts.get("device", "cpu"))),
    )


def floor_args(floor: str, cfg, plan: Plan, inputs: dict[str, str]) -> list[str]:
    """The arguments ``floor`` needs beyond the common ones: ``floor_drlr`` reads the demos and
    the reference policy's shape (``drlr train``'s ``ref`` config for the env), and refreshes its
    acting demo value once per collection round, as drlr's selector does."""
    from drlr.config.compose import plain
    from drlr.reference.policy import task_ref_config

    extra = list(FLOORS[floor].args)
    if floor == "floor_drlr":
        ref_cfg = task_ref_config(plain(cfg.ref), plain(cfg.env))
        extra += ["--demos", inputs["demo_path"], "--ref-json", json.dumps(ref_cfg)]
        extra += ["--round-frames", str(plan.batch)]
    return extra


def floor_job(plan: Plan, env: str, floor: str, inputs: dict[str, str]) -> Job:
    from drlr.config.compose import plain
    from drlr.losses.factory import resolve_entropy

    cfg = compose_for(env, FLOORS[floor].algo)
    algo_cfg = plain(cfg.algo)
    if "alpha_init" in algo_cfg:
        alpha, fixed = resolve_entropy(algo_cfg, plain(cfg.env.get("task_defaults") or {}))
        algo_cfg.update(alpha_init=alpha, fixed_alpha=fixed)
    command = [
        sys.executable,
        "-m",
        FLOORS[floor].module,
        "--env-json",
        json.dumps(plain(cfg.env)),
        "--algo-json",
        json.dumps(algo_cfg),
        "--init-random",
        str(plan.batch),
        "--warmup",
        str(plan.warmup),
        "--frames",
        str(plan.frames),
        "--capacity",
        str(replay_capacity(cfg)),
        "--seed",
        str(plan.seed),
        *floor_args(floor, cfg, plan, inputs),
    ]
    return Job(env, floor, command)


def drlr_job(plan: Plan, env: str, algo: str, inputs: dict[str, str]) -> Job:
    from drlr.run.assembly import needs_demos

    cfg = compose_for(env, algo)
    total = plan.batch + plan.warmup + plan.frames
    overrides = [
        *env_overrides(env),
        *algo_overrides(algo),
        "logger=csv",
        "collector=single",
        f"collector.frames_per_batch={plan.batch}",
        f"total_frames={total}",
        f"init_random_frames={plan.batch}",
        f"log_interval={total}",
        "progress=false",
        "eval.interval=0",
        "checkpoint.interval=0",
        "threads=1",
        f"device={plan.device}",
        f"seed={plan.seed}",
    ]
    if needs_demos(cfg) and "demos" in inputs:
        overrides.append(f"demos.path={inputs['demos']}")
    if cfg.algo.get("uses_reference", False):
        overrides.append(f"reference.checkpoint={inputs['reference']}")
    spec = {
        "overrides": overrides,
        "run_root": str(plan.workdir / "runs" / re.sub(r"[^\w.-]+", "_", f"{env}-{algo}")),
        "start": plan.batch + plan.warmup,
        "stop": total,
    }
    return Job(env, algo, [sys.executable, "-m", "drlr.bench", "--worker", json.dumps(spec)])


def build_jobs(plan: Plan) -> None:
    """Prepare every env's inputs, then its floors' and algos' jobs (floors first)."""
    for env in plan.envs:
        inputs = prepare_inputs(env, plan.algos, plan.workdir, plan.seed, plan.ref_steps)
        floors = sorted({floor_of(a) for a in plan.algos})
        plan.jobs += [floor_job(plan, env, f, inputs) for f in floors]
        plan.jobs += [drlr_job(plan, env, a, inputs) for a in plan.algos]
