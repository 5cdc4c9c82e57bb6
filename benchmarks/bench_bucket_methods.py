"""Method comparison on bucket loading (sparse reward, shipped sand demos): the paper's Table eval_reward row.

Trains each method with the same seeds and frame budget through the trainer and prints, per run, the
evaluation return of the RL policy alone and of the hybrid policy (selector), the fill rate, and the
fraction of training episodes that succeeded. The paper reports (mean eval return, last step):
IBRL_TD3 71.7, Ours_TD3 76.5, IBRL_SAC 69.9, Ours_SAC (DRLR) 81.8. Run::

    python benchmarks/bench_bucket_methods.py --frames 10000 --seeds 10 --algos drlr ibrl_sac
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from drlr.config import compose
from drlr.run.training import train


def run(algo: str, seed: int, frames: int, root: Path) -> dict:
    run_dir = root / f"{algo}-s{seed}"
    overrides = [
        "env=bucket_loading",
        f"algo={algo}",
        f"seed={seed}",
        f"total_frames={frames}",
        f"eval.interval={frames}",
        "eval.episodes=10",
        f"checkpoint.interval={frames}",
        "logger=csv",
        "progress=false",
        f"run_dir={run_dir}",
    ]
    t0 = time.perf_counter()
    result = train(compose(overrides))
    return {"result": result, "seconds": time.perf_counter() - t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[10])
    parser.add_argument("--algos", nargs="+", default=["drlr", "ibrl_sac"])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            for algo in args.algos:
                out = run(algo, seed, args.frames, Path(tmp))
                ev, r = out["result"]["eval"], out["result"]
                print(
                    f"{algo:9s} seed {seed}: {args.frames} frames in {out['seconds']:.0f}s | RL policy: return "
                    f"{ev['eval/rl/return']:.1f}, fill {ev['eval/rl/fill_rate']:.3f}, success {ev['eval/rl/success']:.2f} | "
                    f"hybrid: return {ev['eval/hybrid/return']:.1f}, fill {ev['eval/hybrid/fill_rate']:.3f}, "
                    f"success {ev['eval/hybrid/success']:.2f} | training episodes succeeded "
                    f"{r['train_successes']}/{r['train_episodes']}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
