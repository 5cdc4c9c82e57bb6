"""Short training runs whose numbers must not change when the loop only gets faster.

``record(algo, root, frames)`` trains ``algo`` on Pendulum (small nets, the shipped config
otherwise, one seed, demos and a BC reference where the algo uses them) through
:class:`drlr.run.training.TrainingRun` (the collector, the replay buffers, the trainer and its hooks)
and returns the logged training scalars and a fingerprint of the final weights.

``tests/data/learning_golden.json`` holds two kinds of record, compared by
``tests/test_learning_unchanged.py``:

- ``early``: runs of ``EARLY_FRAMES`` frames (the first gradient steps, before another CPU's
  rounding has grown). They hold on every x86-64 machine, with a tight tolerance.
- ``full``: runs of ``FULL_FRAMES`` frames (250 gradient steps at UTD 1), one entry per machine
  they were recorded on (:func:`machine_key`: CPU model, the kernels torch and MKL dispatch to,
  torch's version). Over hundreds of steps another CPU's kernels give another trajectory (a near
  tie in a selection rule flips; Adam turns a rounding-level gradient into a full step), so these
  are compared only on a machine with the same key, and there bitwise up to float printing.

Commands (run from the project root)::

    python tests/learning_golden.py --add-machine   # this machine's full runs, next to the others
    python tests/learning_golden.py --all           # everything anew, other machines dropped
    python tests/learning_golden.py --add-algos     # the ALGOS not recorded yet (early + this machine)

``--add-machine`` is for a machine (or an ``ATEN_CPU_CAPABILITY``) with no entry yet: run it at a
commit whose maths you trust (the last landed one), then make your change. ``--all`` is only for
a change that is meant to alter the maths; say so, and why, in its commit.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from conftest import FAST  # noqa: E402
from pendulum_demos import write_pendulum_demos  # noqa: E402

from drlr.config import compose  # noqa: E402
from drlr.run.training import TrainingRun  # noqa: E402

GOLDEN_PATH = Path(__file__).parent / "data" / "learning_golden.json"
PAPER_ALGOS = ("sac", "drlr", "ibrl_sac", "rlpd", "td3", "ibrl", "drlr_td3")
# The actor terms beyond the paper, each run as ``algo`` with ``overrides`` (warm-ups shortened so
# that the actor updates within the run): the BC term's filter, target and anneal, TD3+BC's
# normalisation, the demo rows in the critic, pi's pretraining and the critic warm-up.
VARIANTS = {
    "drlr_plus": ("drlr_plus", ("algo.pretrain_steps=20", "algo.critic_warmup_steps=20")),
    "drlr_qfilter": ("drlr_qfilter", ()),
    "drlr_bc_demos": (
        "drlr",
        ("algo.bc_weight=2", "algo.bc_target=demos", "algo.bc_anneal=selection"),
    ),
    "ibrl_bc": ("ibrl", ("algo.bc_weight=1", "algo.bc_filter=none", "algo.q_normalize=2.5")),
}
ALGOS = (*PAPER_ALGOS, *VARIANTS)
EARLY_FRAMES = 100  # 50 warm-up frames, then 50 frames of updates (250 at UTD 5)
FULL_FRAMES = 300
OVERRIDES = [
    "env=pendulum",
    *FAST,
    "logger=csv",
    "collector.frames_per_batch=10",
    "init_random_frames=50",
    "log_interval=20",
    "eval.interval=0",
    "checkpoint.interval=0",
    "ref.steps=20",
    "reference.eval_episodes=0",
    "threads=1",
    "device=cpu",
    "seed=3",
]
SMALL = {"demo_batch_size": 16, "compare_batch_size": 16}  # where the algo has them
KEYS = ("loss_qvalue", "loss_actor", "target_value_mean", "bootstrap_ref_selected")
# environment variables that change which kernels torch, MKL and oneDNN run
KERNEL_VARIABLES = (
    "ATEN_CPU_CAPABILITY",
    "MKL_ENABLE_INSTRUCTIONS",
    "MKL_CBWR",
    "ONEDNN_MAX_CPU_ISA",
    "DNNL_MAX_CPU_ISA",
)


def machine() -> dict[str, str]:
    """What decides the floating-point results of a run on this machine, as readable fields."""
    cpu = {}
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if key in ("vendor_id", "model name", "cpu family", "model") and key not in cpu:
                cpu[key] = value.strip()
    return {
        **cpu,
        "machine": platform.machine(),
        "torch": torch.__version__,
        "capability": torch.backends.cpu.get_cpu_capability(),
        **{name: os.environ[name] for name in KERNEL_VARIABLES if name in os.environ},
    }


def machine_key(fields: dict[str, str] | None = None) -> str:
    """A short, stable name for :func:`machine`'s fields."""
    text = json.dumps(fields or machine(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _scalars(run_dir: Path) -> dict[str, list[list[float]]]:
    out = {}
    for path in sorted((run_dir / "metrics" / "scalars").rglob("*.csv")):
        name = path.stem
        if any(name.endswith(k) for k in KEYS):
            with path.open() as f:
                out[name] = [[float(x) for x in row] for row in csv.reader(f)]
    return out


def _fingerprint(run: TrainingRun) -> dict[str, list[float]]:
    flat = torch.cat([p.detach().reshape(-1) for p in run.algorithm.loss.parameters()])
    return {
        "sum": [flat.sum().item()],
        "abs_sum": [flat.abs().sum().item()],
        "head": flat[:8].tolist(),
    }


def record(algo: str, root: Path, frames: int = FULL_FRAMES, extra: tuple[str, ...] = ()) -> dict:
    """Train ``algo`` (a name of :data:`ALGOS`) for ``frames`` Pendulum frames under ``root``: its
    scalars and weights.

    ``extra``: more overrides (they name the run dir too, so runs that differ do not collide)."""
    name = algo
    algo, variant = VARIANTS.get(name, (name, ()))
    extra = (*variant, *extra)
    demos = root / "demos.npz"
    if not demos.exists():
        write_pendulum_demos(demos)
    run_dir = root / "-".join((name, str(frames), *extra)).replace("=", "_")
    base = [
        *OVERRIDES,
        f"total_frames={frames}",
        f"algo={algo}",
        f"demos.path={demos}",
        f"run_dir={run_dir}",
        *extra,
    ]
    keys = compose(base).algo
    cfg = compose([*base, *(f"algo.{k}={v}" for k, v in SMALL.items() if keys.get(k))])
    run = TrainingRun(cfg)
    run.train()
    return {"scalars": _scalars(run_dir), "weights": _fingerprint(run)}


def record_all(frames: int, names: tuple[str, ...] = ALGOS) -> dict[str, dict]:
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        return {name: record(name, Path(tmp), frames) for name in names}


def load() -> dict:
    return json.loads(GOLDEN_PATH.read_text()) if GOLDEN_PATH.exists() else {"full": {}}


def save(golden: dict) -> None:
    GOLDEN_PATH.write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--add-machine", action="store_true", help="record this machine's full runs")
    which.add_argument("--all", action="store_true", help="record everything anew")
    which.add_argument(
        "--add-algos",
        action="store_true",
        help="record the ALGOS with no entry yet: their early runs and this machine's full runs",
    )
    args = parser.parse_args(argv)
    if args.add_algos:
        golden = load()
        missing = tuple(name for name in ALGOS if name not in golden["early"])
        golden["early"].update(record_all(EARLY_FRAMES, missing))
        entry = golden["full"].setdefault(machine_key(), {"machine": machine(), "runs": {}})
        entry["runs"].update(record_all(FULL_FRAMES, missing))
        save(golden)
        print(f"{GOLDEN_PATH}: early and full runs of {', '.join(missing) or 'nothing'}")
        return
    golden = load() if args.add_machine else {"full": {}}
    if args.all:
        golden["early"] = record_all(EARLY_FRAMES)
    golden["full"][machine_key()] = {"machine": machine(), "runs": record_all(FULL_FRAMES)}
    save(golden)
    print(f"{GOLDEN_PATH}: full runs for machine {machine_key()} ({machine()})")


if __name__ == "__main__":
    main()
