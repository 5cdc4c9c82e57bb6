"""Long learning benchmark: DRLR vs plain SAC on MountainCarContinuous-v0 (the CI test's long version).

Records ``--demos`` scripted-expert episodes, then trains ``drlr`` and ``sac`` with the same seeds and
frame budget through the trainer's public API and prints, per seed, the evaluation success rate and
return of the RL policy alone (``eval/rl/*``: what DRLR deploys) and the wall time. Run::

    python benchmarks/bench_learning_mountain_car.py --frames 20000 --seeds 10 11 12
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from omegaconf import OmegaConf

from drlr.config import compose
from drlr.demos import record_demos
from drlr.run.training import train


def run(algo: str, seed: int, frames: int, root: Path, extra: list[str]) -> dict:
    overrides = [
        "env=mountain_car",
        f"algo={algo}",
        f"seed={seed}",
        f"total_frames={frames}",
        "init_random_frames=1000",
        f"eval.interval={max(frames // 4, 1000)}",
        "eval.episodes=5",
        f"checkpoint.interval={frames}",
        "logger=csv",
        "progress=false",
        f"run_dir={root / f'{algo}-s{seed}'}",
        *extra,
    ]
    t0 = time.time()
    result = train(compose(overrides))
    return {**result["eval"], "seconds": time.time() - t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[10, 11, 12])
    parser.add_argument("--demos", type=int, default=5)
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="drlr-bench-mc-"))
    env_cfg = OmegaConf.to_container(compose(["env=mountain_car"]).env, resolve=True)
    demos, _ = record_demos(env_cfg, args.demos, root / "demos", seed=0)
    drlr_extra = [f"demos.path={demos}", "demos.prefill_replay=128"]
    for seed in args.seeds:
        for algo, extra in (("drlr", drlr_extra), ("sac", [])):
            m = run(algo, seed, args.frames, root, extra)
            print(
                f"{algo:5s} seed {seed}: success {m['eval/rl/success']:.2f} return {m['eval/rl/return']:7.1f} "
                f"({args.frames} frames, {m['seconds']:.0f} s)",
                flush=True,
            )


if __name__ == "__main__":
    main()
