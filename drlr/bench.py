"""``drlr bench``: drlr's training loop against a raw-PyTorch floor, side by side.

::

    drlr bench [env=HalfCheetah-v5,open_drawer] [algos=sac,drlr] [frames=600] [rounds=3]
               [warmup=<frames>] [cores=0,1] [seed=0] [ref_steps=N] [out=<file.json>]

Each round runs every program once, each in its own subprocess pinned to one core
(``os.sched_setaffinity``) with one torch thread; with two cores two programs run side by side and
the order rotates every round, so a floor and a drlr run meet each core and each neighbour in turn.
The programs, per env:

- the floor of each algorithm family that is asked for: ``benchmarks/floor_sac.py`` (for ``sac``,
  ``drlr``, ``ibrl_sac``, ``rlpd``; the ``algo=sac`` config) and ``benchmarks/floor_td3.py
  --reference`` (``floor_ibrl``, for ``ibrl`` and ``drlr_td3``: the ``algo=ibrl`` config, with
  IBRL's work for a frozen reference policy in acting and in the target);
- drlr's own loop (:class:`drlr.run.training.TrainingRun`) for each algo: ``logger=csv``, no evaluation,
  checkpoint or progress bar; ``init_random_frames`` is one collector batch, then ``warmup`` frames
  with updates, then the timed ``frames`` (collection + updates, every hook included).

Demo algorithms get demos and a reference policy prepared once before the rounds: the task's
shipped demos, else (gymnasium tasks) 1000 transitions of a uniform random policy written to an
``.npz``; a BC reference trained on them (``ref=bc``, ``ref_steps`` steps) and passed as
``reference.checkpoint``.

Printed: env steps/s, process CPU ms per env step and the ratio to the family's floor (medians over
rounds), and the per-part CPU ms per env step of every program. drlr's parts are measured from
outside, by wrapping the run's objects (:class:`LoopProbe`): acting (the collector's policy call),
env (``step_and_maybe_reset``, transforms included), collector (the rest of ``rollout``), replay
(extend, sample, priority update), loss forward, backward, optimiser (clip, step, zero_grad),
target update; ``other`` is the rest of the loop (trainer, hooks, logging).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drlr import DrlrError

SAC_FAMILY = ("sac", "drlr", "ibrl_sac", "rlpd")
TD3_FAMILY = ("ibrl", "drlr_td3")
# floor -> (script, algo config it reads, extra arguments)
FLOORS = {
    "floor_sac": ("floor_sac.py", "sac", []),
    "floor_ibrl": ("floor_td3.py", "ibrl", ["--reference"]),
}
PARTS = (
    "acting",
    "env",
    "collector",
    "replay",
    "loss_forward",
    "backward",
    "optimiser",
    "target_update",
    "other",
)
DEFAULTS: dict[str, Any] = {
    "env": "HalfCheetah-v5,open_drawer",
    "algos": "sac,drlr",
    "frames": 600,
    "rounds": 3,
    "warmup": None,
    "cores": None,
    "seed": 0,
    "ref_steps": None,
    "out": None,
}
RESULT_PREFIX = "BENCH_RESULT "
DEMO_ROWS = 1000


def floor_of(algo: str) -> str:
    if algo in SAC_FAMILY:
        return "floor_sac"
    if algo in TD3_FAMILY:
        return "floor_ibrl"
    raise DrlrError(
        f"drlr bench has no floor for algo {algo!r}: choose from {', '.join(SAC_FAMILY + TD3_FAMILY)}"
    )


def floors_dir() -> Path:
    """``benchmarks/`` of the source tree (the floors are scripts, not part of the package)."""
    path = Path(__file__).resolve().parent.parent / "benchmarks"
    if not (path / "floor_sac.py").exists():
        raise DrlrError(
            f"no raw-PyTorch floors at {path}: run drlr bench from a source checkout (pip install -e .)"
        )
    return path


def _as_list(value: Any) -> list[str]:
    if isinstance(value, list | tuple):
        return [str(v) for v in value]
    return [v for v in str(value).split(",") if v]


def env_overrides(env: str) -> list[str]:
    """Hydra overrides selecting ``env``: a config of ``configs/env/`` or a gymnasium id."""
    from importlib.resources import files

    if (Path(str(files("drlr.configs"))) / "env" / f"{env}.yaml").exists():
        return [f"env={env}"]
    return ["env=pendulum", f"env.name={env}", "env.max_episode_steps=null"]


# ------------------------------------------------------------------------------------ the plan


@dataclass
class Job:
    """One program of a round: a floor or a drlr algo on one env."""

    env: str
    program: str  # floor_sac | floor_ibrl | an algo name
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
    jobs: list[Job] = field(default_factory=list)


def make_plan(opts: dict[str, Any], workdir: Path) -> Plan:
    algos = _as_list(opts["algos"])
    for algo in algos:
        floor_of(algo)
    frames = int(opts["frames"])
    if frames < 1 or int(opts["rounds"]) < 1:
        raise DrlrError("frames and rounds must be >= 1")
    batch = min(200, frames)  # collector.frames_per_batch: drlr's default, or less for tiny runs
    frames = -(-frames // batch) * batch
    warmup = batch if opts["warmup"] is None else -(-int(opts["warmup"]) // batch) * batch
    available = sorted(os.sched_getaffinity(0))
    cores = [int(c) for c in _as_list(opts["cores"])] if opts["cores"] is not None else available
    if not cores or any(c not in available for c in cores):
        raise DrlrError(f"cores={opts['cores']}: choose cores among {available}")
    return Plan(
        envs=_as_list(opts["env"]),
        algos=algos,
        frames=frames,
        warmup=warmup,
        batch=batch,
        rounds=int(opts["rounds"]),
        cores=cores,
        seed=int(opts["seed"]),
        ref_steps=None if opts["ref_steps"] is None else int(opts["ref_steps"]),
        workdir=workdir,
    )


def compose_for(env: str, algo: str, extra: Sequence[str] = ()):
    from drlr.config import compose

    return compose([*env_overrides(env), f"algo={algo}", *extra])


def replay_capacity(cfg) -> int:
    from drlr.run.assembly import DEFAULT_REPLAY_CAPACITY

    cap = cfg.replay.capacity or (cfg.env.get("task_defaults") or {}).get("replay_capacity")
    return int(cap or DEFAULT_REPLAY_CAPACITY)


def floor_job(plan: Plan, env: str, floor: str) -> Job:
    from drlr.config.compose import plain
    from drlr.losses.factory import resolve_entropy

    script, algo, extra = FLOORS[floor]
    cfg = compose_for(env, algo)
    algo_cfg = plain(cfg.algo)
    if "alpha_init" in algo_cfg:
        alpha, fixed = resolve_entropy(algo_cfg, plain(cfg.env.get("task_defaults") or {}))
        algo_cfg.update(alpha_init=alpha, fixed_alpha=fixed)
    command = [
        sys.executable,
        str(floors_dir() / script),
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
        *extra,
    ]
    return Job(env, floor, command)


def drlr_job(plan: Plan, env: str, algo: str, inputs: dict[str, str]) -> Job:
    from drlr.run.assembly import needs_demos

    cfg = compose_for(env, algo)
    total = plan.batch + plan.warmup + plan.frames
    overrides = [
        *env_overrides(env),
        f"algo={algo}",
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
        f"seed={plan.seed}",
    ]
    if needs_demos(cfg) and "demos" in inputs:
        overrides.append(f"demos.path={inputs['demos']}")
    if cfg.algo.get("uses_reference", False):
        overrides.append(f"reference.checkpoint={inputs['reference']}")
    spec = {
        "overrides": overrides,
        "run_root": str(plan.workdir / "runs" / f"{env}-{algo}"),
        "start": plan.batch + plan.warmup,
        "stop": total,
    }
    return Job(env, algo, [sys.executable, "-m", "drlr.bench", "--worker", json.dumps(spec)])


def build_jobs(plan: Plan) -> None:
    for env in plan.envs:
        inputs = prepare_inputs(plan, env)
        floors = sorted({floor_of(a) for a in plan.algos})
        plan.jobs += [floor_job(plan, env, f) for f in floors]
        plan.jobs += [drlr_job(plan, env, a, inputs) for a in plan.algos]


# ------------------------------------------------------------------------- demos and reference


def record_random_demos(env: str, path: Path, rows: int, seed: int) -> Path:
    """``rows`` transitions of a uniform random policy on a gymnasium task, as a flat ``.npz``."""
    import gymnasium as gym
    import numpy as np

    cfg = compose_for(env, "sac")
    e = gym.make(cfg.env.name)
    e.action_space.seed(seed)
    obs, _ = e.reset(seed=seed)
    out: dict[str, list] = {
        k: []
        for k in (
            "observations",
            "actions",
            "rewards",
            "next_observations",
            "terminations",
            "truncations",
        )
    }
    for _ in range(rows):
        action = e.action_space.sample()
        nxt, rew, term, trunc, _ = e.step(action)
        for k, v in zip(out, (obs, action, rew, nxt, term, trunc), strict=True):
            out[k].append(v)
        obs = e.reset()[0] if term or trunc else nxt
    e.close()
    np.savez(path, **{k: np.asarray(v, dtype=np.float32) for k, v in out.items()})
    return path


def prepare_inputs(plan: Plan, env: str) -> dict[str, str]:
    """Demos (shipped, else recorded) and a BC reference, for the algos that need them."""
    from drlr.run.assembly import needs_demos, shipped_demos

    cfgs = [compose_for(env, a) for a in plan.algos]
    if not any(needs_demos(c) for c in cfgs):
        return {}
    folder = plan.workdir / "inputs" / env
    folder.mkdir(parents=True, exist_ok=True)
    shipped = shipped_demos(cfgs[0].env.name)
    inputs: dict[str, str] = {}
    if shipped is None:
        demos = record_random_demos(env, folder / "demos.npz", DEMO_ROWS, plan.seed)
        inputs["demos"] = str(demos)
    else:
        demos = shipped
    if any(c.algo.get("uses_reference", False) for c in cfgs):
        inputs["reference"] = str(train_bench_reference(plan, env, demos, folder / "reference.pt"))
    return inputs


def train_bench_reference(plan: Plan, env: str, demos: Path, out: Path) -> Path:
    from drlr.reference.command import train_reference_command

    overrides = env_overrides(env)
    group = overrides[0].split("=", 1)[1]
    extra = overrides[1:] + ([f"ref.steps={plan.ref_steps}"] if plan.ref_steps else [])
    opts = {"env": group, "demos": str(demos), "ref": "bc", "out": str(out), "seed": plan.seed}
    path, _ = train_reference_command(opts, extra)
    return path


# ------------------------------------------------------------------------------------ running


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    for key in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        env[key] = "1"
    env.setdefault("MUJOCO_GL", "egl")
    env.setdefault("WANDB_SILENT", "true")
    env.setdefault("SDL_VIDEODRIVER", "dummy")
    return env


def _pin(core: int) -> Callable[[], None]:
    return lambda: os.sched_setaffinity(0, {core})


def parse_result(job: Job, proc: subprocess.CompletedProcess | Any, stdout: str, stderr: str):
    for line in reversed(stdout.splitlines()):
        if line.startswith(RESULT_PREFIX):
            return json.loads(line[len(RESULT_PREFIX) :])
    tail = " | ".join(stderr.strip().splitlines()[-3:])
    raise DrlrError(
        f"bench program {job.program} on {job.env} failed (exit {proc.returncode}): {tail}"
    )


def run_round(jobs: list[Job], cores: list[int], log: Callable[[str], None]) -> list[dict]:
    """Run ``jobs`` with at most one per core, each pinned to its core; results in job order."""
    pending = list(enumerate(jobs))
    running: dict[int, tuple[int, Job, subprocess.Popen, Any, Any]] = {}
    results: list[dict | None] = [None] * len(jobs)
    free = list(cores)
    try:
        _schedule(pending, running, results, free, log)
    finally:
        for _, _, proc, _, _ in running.values():  # a failed program: stop the others
            proc.kill()
    return [r for r in results if r is not None]


def _schedule(pending, running, results, free, log) -> None:
    """Start pending jobs on free cores, collect finished ones, until none is left."""
    while pending or running:
        while pending and free:
            i, job = pending.pop(0)
            core = free.pop(0)
            out, err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
            proc = subprocess.Popen(
                job.command, stdout=out, stderr=err, env=_child_env(), preexec_fn=_pin(core)
            )
            running[core] = (i, job, proc, out, err)
        time.sleep(0.05)
        for core, (i, job, proc, out, err) in list(running.items()):
            if proc.poll() is None:
                continue
            out.seek(0), err.seek(0)
            result = parse_result(job, proc, out.read(), err.read())
            result.update(env=job.env, program=job.program, core=core)
            results[i] = result
            log(
                f"  {job.env:<16} {job.program:<10} core {core}: {result['steps_per_s']:.1f} steps/s, "
                f"{result['cpu_ms_per_step']:.1f} CPU ms/step"
            )
            del running[core]
            free.append(core)


def run_rounds(plan: Plan, log: Callable[[str], None]) -> list[dict]:
    """Every job once per round; round r starts the job list at offset r and the core list at r."""
    results = []
    n = len(plan.jobs)
    for r in range(plan.rounds):
        order = plan.jobs[r % n :] + plan.jobs[: r % n]
        cores = plan.cores[r % len(plan.cores) :] + plan.cores[: r % len(plan.cores)]
        log(f"drlr bench: round {r + 1}/{plan.rounds}")
        for res in run_round(order, cores, log):
            res["round"] = r
            results.append(res)
    return results


# ----------------------------------------------------------------------------------- summary


def summarise(results: list[dict]) -> list[dict]:
    """Medians over rounds per (env, program), with the ratio to the family's floor."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in results:
        groups.setdefault((r["env"], r["program"]), []).append(r)
    rows = []
    for (env, program), rs in groups.items():
        parts = {p: statistics.median(r["parts_ms"].get(p, 0.0) for r in rs) for p in PARTS}
        rows.append(
            {
                "env": env,
                "program": program,
                "rounds": len(rs),
                "steps_per_s": statistics.median(r["steps_per_s"] for r in rs),
                "cpu_ms_per_step": statistics.median(r["cpu_ms_per_step"] for r in rs),
                "parts_ms": parts,
                "has": {p for r in rs for p in r["parts_ms"]},
            }
        )
    floors = {(r["env"], r["program"]): r for r in rows if r["program"] in FLOORS}
    for row in rows:
        program = row["program"]
        floor = floors.get((row["env"], program if program in FLOORS else floor_of(program)))
        row["vs_floor"] = row["steps_per_s"] / floor["steps_per_s"] if floor else None
        row["cpu_vs_floor"] = floor["cpu_ms_per_step"] / row["cpu_ms_per_step"] if floor else None
    return rows


def format_tables(rows: list[dict]) -> str:
    """The speed table (``vs floor``: steps/s ratio; ``(CPU)``: the floor's CPU ms over this one's)
    and the per-part table."""

    def ratio(x: float | None) -> str:
        return "-" if x is None else f"{x:.2f}"

    lines = [
        "| env | program | env steps/s | CPU ms per env step | vs floor | vs floor (CPU) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['env']} | {r['program']} | {r['steps_per_s']:.1f} | {r['cpu_ms_per_step']:.2f} "
            f"| {ratio(r['vs_floor'])} | {ratio(r['cpu_vs_floor'])} |"
        )
    lines += ["", "CPU ms per env step, by part:", ""]
    head = [f"{r['env']} {r['program']}" for r in rows]
    lines.append("| part | " + " | ".join(head) + " |")
    lines.append("|---" * (len(rows) + 1) + "|")
    for part in PARTS:
        cells = [f"{r['parts_ms'][part]:.2f}" if part in r["has"] else "-" for r in rows]
        lines.append(f"| {part} | " + " | ".join(cells) + " |")
    total = [f"{r['cpu_ms_per_step']:.2f}" for r in rows]
    lines.append("| total | " + " | ".join(total) + " |")
    return "\n".join(lines)


def bench(opts: dict[str, Any], log: Callable[[str], None] = print) -> tuple[list[dict], str]:
    """Run ``drlr bench`` with ``opts`` (see :data:`DEFAULTS`); returns (summary rows, tables)."""
    import torch

    affinity, threads = os.sched_getaffinity(0), torch.get_num_threads()
    with tempfile.TemporaryDirectory(prefix="drlr-bench-") as tmp:
        plan = make_plan(opts, Path(tmp))
        log(
            f"drlr bench: {', '.join(plan.envs)}; floors + {', '.join(plan.algos)}; {plan.frames} timed "
            f"frames after {plan.batch} random and {plan.warmup} warm-up frames; {plan.rounds} rounds "
            f"on cores {plan.cores}; load average {os.getloadavg()[0]:.2f}"
        )
        try:
            os.sched_setaffinity(0, set(plan.cores))  # the preparation stays on the bench's cores
            torch.set_num_threads(1)
            build_jobs(plan)
        finally:
            os.sched_setaffinity(0, affinity)
            torch.set_num_threads(threads)
        results = run_rounds(plan, log)
    rows = summarise(results)
    if opts.get("out"):
        Path(opts["out"]).write_text(
            json.dumps(
                {"results": results, "summary": [{**r, "has": sorted(r["has"])} for r in rows]},
                indent=1,
            )
        )
    log(f"drlr bench: load average after {os.getloadavg()[0]:.2f}")
    return rows, format_tables(rows)


# --------------------------------------------------------------------------- drlr's own loop


class LoopProbe:
    """Per-part CPU time of a :class:`~drlr.run.training.TrainingRun`, measured by wrapping its objects.

    Parts nest (a part started inside another pauses it), so every part is self time and the parts
    never count the same CPU twice. Thread CPU time: a part's cost does not grow when another
    process shares the core.
    """

    def __init__(self) -> None:
        self.total = dict.fromkeys(PARTS, 0.0)
        self._stack: list[list] = []

    def enter(self, name: str) -> None:
        now = time.thread_time()
        if self._stack:
            top = self._stack[-1]
            self.total[top[0]] += now - top[1]
        self._stack.append([name, now])

    def exit(self) -> None:
        now = time.thread_time()
        name, start = self._stack.pop()
        self.total[name] += now - start
        if self._stack:
            self._stack[-1][1] = now

    def wrap(self, obj: Any, attr: str, name: str) -> None:
        """Time ``obj.attr(...)`` calls as ``name`` (an instance attribute shadowing the method)."""
        fn = getattr(obj, attr, None)
        if fn is None:
            return

        def timed(*args, **kwargs):
            self.enter(name)
            try:
                return fn(*args, **kwargs)
            finally:
                self.exit()

        setattr(obj, attr, timed)

    def hook_module(self, module: Any, name: str) -> None:
        """Time an ``nn.Module``'s calls with forward (pre-)hooks."""
        module.register_forward_pre_hook(lambda *_: self.enter(name))
        module.register_forward_hook(lambda *_: self.exit(), always_call=True)

    def attach(self, run: Any) -> None:
        import torch

        collector, algorithm = run.collector, run.algorithm
        self.wrap(collector, "rollout", "collector")
        self.hook_module(collector._wrapped_policy, "acting")
        self.wrap(collector.env, "step_and_maybe_reset", "env")
        self.wrap(run.replay, "extend", "replay")
        self.wrap(run.sampler, "sample", "replay")
        self.wrap(run.sampler, "update_priority", "replay")
        self.hook_module(algorithm.loss, "loss_forward")
        self.wrap(torch.Tensor, "backward", "backward")
        self.wrap(torch.autograd, "backward", "backward")
        self.wrap(torch.nn.utils, "clip_grad_norm_", "optimiser")
        for group in algorithm.optimizers.values():
            self.wrap(group.optimizer, "step", "optimiser")
            self.wrap(group.optimizer, "zero_grad", "optimiser")
        self.wrap(algorithm.target_updater, "step", "target_update")


class WindowMarker:
    """A ``post_steps`` trainer op recording time, CPU and the probe's parts at two frame counts."""

    def __init__(self, run: Any, probe: LoopProbe, start: int, stop: int) -> None:
        self.run, self.probe, self.start, self.stop = run, probe, start, stop
        self.marks: dict[int, tuple[float, float, dict[str, float]]] = {}

    def __call__(self) -> None:
        frames = self.run.trainer.collected_frames
        if frames in (self.start, self.stop):
            self.marks[frames] = (time.perf_counter(), time.process_time(), dict(self.probe.total))

    def result(self) -> dict[str, Any]:
        if set(self.marks) != {self.start, self.stop}:
            raise DrlrError(f"the timed window was not reached (marks at {sorted(self.marks)})")
        (t0, c0, p0), (t1, c1, p1) = self.marks[self.start], self.marks[self.stop]
        frames = self.stop - self.start
        parts = {k: 1e3 * (p1[k] - p0[k]) / frames for k in PARTS if k != "other"}
        parts["other"] = max(0.0, 1e3 * (c1 - c0) / frames - sum(parts.values()))
        return {
            "frames": frames,
            "wall_s": t1 - t0,
            "cpu_s": c1 - c0,
            "steps_per_s": frames / (t1 - t0),
            "cpu_ms_per_step": 1e3 * (c1 - c0) / frames,
            "parts_ms": parts,
            "pid": os.getpid(),
        }


def run_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """Train drlr for ``spec['stop']`` frames, timing the frames after ``spec['start']``."""
    from drlr.config import compose
    from drlr.run.quiet import quiet_libraries
    from drlr.run.training import TrainingRun

    quiet_libraries()
    cfg = compose([*spec["overrides"], f"run_dir={spec['run_root']}-{os.getpid()}"])
    run = TrainingRun(cfg)
    probe = LoopProbe()
    probe.attach(run)
    marker = WindowMarker(run, probe, int(spec["start"]), int(spec["stop"]))
    run.trainer.register_op("post_steps", marker)
    run.train()
    return marker.result()


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) == 2 and argv[0] == "--worker":
        result = run_worker(json.loads(argv[1]))
        sys.stdout.write(RESULT_PREFIX + json.dumps(result) + "\n")
        return 0
    raise SystemExit("use `drlr bench ...`; `python -m drlr.bench --worker <spec>` is internal")


if __name__ == "__main__":
    sys.exit(main())
