"""Short training runs whose numbers must not change when the loop only gets faster.

``record(algo, root)`` trains ``algo`` for 300 Pendulum frames (small nets, the shipped config
otherwise, one seed, demos and a BC reference where the algo uses them) through
:class:`drlr.trainer.TrainingRun` (the collector, the replay buffers, the trainer and its hooks)
and returns the logged training scalars and a fingerprint of the final weights.
``tests/data/learning_golden.json`` holds these numbers as recorded before the throughput work of
``docs/performance.md``; ``tests/test_learning_unchanged.py`` compares today's runs with them.
Regenerate (only after a change that is meant to alter the maths, saying so in its commit)::

    python tests/learning_golden.py tests/data/learning_golden.json
"""

from __future__ import annotations

import csv
import json
import sys
import tempfile
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from conftest import FAST  # noqa: E402
from pendulum_demos import write_pendulum_demos  # noqa: E402

from drlr.config import compose  # noqa: E402
from drlr.trainer import TrainingRun  # noqa: E402

ALGOS = ("sac", "drlr", "ibrl_sac", "rlpd", "td3", "ibrl", "drlr_td3")
OVERRIDES = [
    "env=pendulum",
    *FAST,
    "logger=csv",
    "collector.frames_per_batch=10",
    "init_random_frames=50",
    "total_frames=300",
    "log_interval=50",
    "eval.interval=0",
    "checkpoint.interval=0",
    "ref.steps=20",
    "reference.eval_episodes=0",
    "threads=1",
    "seed=3",
]
SMALL = {
    "demo_batch_size": 16,
    "compare_batch_size": 16,
    "prefill_replay": 16,
}  # where the algo has them
KEYS = ("loss_qvalue", "loss_actor", "target_value_mean", "bootstrap_ref_selected")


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


def record(algo: str, root: Path) -> dict:
    demos = root / "demos.npz"
    if not demos.exists():
        write_pendulum_demos(demos)
    run_dir = root / algo
    base = [*OVERRIDES, f"algo={algo}", f"demos.path={demos}", f"run_dir={run_dir}"]
    keys = compose(base).algo
    cfg = compose([*base, *(f"algo.{k}={v}" for k, v in SMALL.items() if keys.get(k))])
    run = TrainingRun(cfg)
    run.train()
    return {"scalars": _scalars(run_dir), "weights": _fingerprint(run)}


def main(out: str) -> None:
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        golden = {algo: record(algo, Path(tmp)) for algo in ALGOS}
    Path(out).write_text(json.dumps(golden, indent=1) + "\n")


if __name__ == "__main__":
    main(sys.argv[1])
