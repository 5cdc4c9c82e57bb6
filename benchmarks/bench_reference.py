"""Reference policy robustness: train mu for several seeds and evaluate it alone on the task.

A reference must not depend on luck: DRLR and IBRL act with it from the first step. For each
variant (a name and ``ref.*`` overrides) and seed this trains the reference the way ``drlr train``
does (``drlr.reference.policy.train_reference`` on the task's shipped demos) and evaluates it alone,
deterministically, with ``drlr.run.evaluation.evaluate``: bucket loading over 20 episodes in the sand
setting, open drawer over 10 episodes. Run::

    python benchmarks/bench_reference.py --env bucket_loading --seeds 0 10 11 12
    python benchmarks/bench_reference.py --variant ens1 ref.ensemble=1 --variant td3bc ref=td3bc
    python benchmarks/bench_reference.py --env open_drawer_sparse --demos demos/mixed50 \
        --variant bc --variant td3bc ref=td3bc --variant td3bc-ens5 ref=td3bc ref.ensemble=5

(``--demos``: a dataset recorded on the task, e.g. study 2's demo sets, read and checked as ``drlr train``
reads ``demos.path``; TD3+BC learns from its rewards.)
"""

from __future__ import annotations

import argparse
import time

import torch

from drlr.config import compose, plain
from drlr.envs import make_env
from drlr.reference.policy import task_ref_config, train_reference
from drlr.run.assembly import load_run_demos
from drlr.run.reference_eval import reference_metrics

EPISODES = {"bucket_loading": 20, "open_drawer": 10, "open_drawer_sparse": 10}
ENV_OVERRIDES = {"bucket_loading": ["env.setting=sand"]}


def measure(env_name: str, overrides: list[str], seed: int, episodes: int, demos_path) -> dict:
    """Train one reference (seed) and evaluate it alone on a seeded eval env (seed + 10,000, as a run)."""
    demos_override = [f"demos.path={demos_path}"] if demos_path else []
    cfg = compose(
        [f"env={env_name}", *ENV_OVERRIDES.get(env_name, []), *demos_override, *overrides]
    )
    env = make_env(plain(cfg.env), seed=seed + 10_000)
    obs_dim, spec = env.observation_spec["observation"].shape[-1], env.action_spec_unbatched
    demos = load_run_demos(cfg, obs_dim, spec, check_rewards=True)  # as `drlr train` reads them
    t0 = time.perf_counter()
    mu = train_reference(
        task_ref_config(plain(cfg.ref), plain(cfg.env)), demos, obs_dim, spec, seed=seed
    )
    train_s = time.perf_counter() - t0
    fit = demo_fit(mu, demos)
    try:
        metrics = reference_metrics(
            mu, env, episodes, bool(cfg.env.get("success_on_termination", False))
        )
    finally:
        env.close()
    return {**metrics, **fit, "train_s": train_s, "fit": getattr(mu, "fit_report", [])}


def demo_fit(mu, demos) -> dict:
    """How far mu's action is from the demo action on the demo states: the mean squared error and
    the largest per-entry mean offset (a bias that the drawer's accumulating joint targets integrate)."""
    with torch.no_grad():
        err = mu(demos.select("observation").clone())["action"] - demos["action"]
    bias = err.mean(0).abs()
    return {
        "ref/demo_mse": float(err.pow(2).mean()),
        "ref/demo_bias": float(bias.max()),
        "ref/demo_bias_entry": int(bias.argmax()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="bucket_loading", choices=sorted(EPISODES))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 10, 11, 12])
    parser.add_argument("--episodes", type=int, default=None, help="default: 20 bucket, 10 drawer")
    parser.add_argument("--demos", default=None, help="demo dataset; default: the shipped demos")
    parser.add_argument(
        "--variant",
        nargs="+",
        action="append",
        metavar=("NAME", "OVERRIDE"),
        help="a named set of config overrides (ref=td3bc ref.ensemble=1 ...); repeatable",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    episodes = args.episodes or EPISODES[args.env]
    variants = args.variant or [["default"]]
    print(f"{args.env}: reference alone, {episodes} eval episodes per seed", flush=True)
    for name, *overrides in variants:
        rates = []
        for seed in args.seeds:
            m = measure(args.env, overrides, seed, episodes, args.demos)
            rates.append(m.get("ref/success", float("nan")))
            extra = "  ".join(
                f"{k[4:]} {v:.3f}" if isinstance(v, float) else f"{k[4:]} {v}"
                for k, v in m.items()
                if k.startswith("ref/") and k != "ref/success"
            )
            steps = [f.get("step") for f in m["fit"] if f]
            chosen = f"  chosen steps {steps}" if steps else ""
            print(
                f"{name:14s} seed {seed:3d}: success {rates[-1]:.2f}  {extra}  "
                f"(trained in {m['train_s']:.1f}s){chosen}",
                flush=True,
            )
        print(
            f"{name:14s} min success {min(rates):.2f}, mean {sum(rates) / len(rates):.2f} "
            f"over seeds {args.seeds}  [{' '.join(overrides)}]",
            flush=True,
        )


if __name__ == "__main__":
    main()
