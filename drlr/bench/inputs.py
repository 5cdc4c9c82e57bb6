"""The demos and the reference policy a bench run of a demo algorithm needs, prepared once."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from drlr.bench.overrides import compose_for, env_overrides

DEMO_ROWS = 1000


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


def prepare_inputs(
    env: str, algos: Sequence[str], workdir: Path, seed: int, ref_steps: int | None
) -> dict[str, str]:
    """Demos (shipped, else recorded) and a BC reference, for the algos that need them.

    Keys: ``demo_path`` (the dataset every program reads), ``demos`` (only when recorded: the
    ``demos.path`` override of drlr's runs), ``reference`` (the trained reference's checkpoint).
    """
    from drlr.run.assembly import needs_demos, shipped_demos

    cfgs = [compose_for(env, a) for a in algos]
    if not any(needs_demos(c) for c in cfgs):
        return {}
    folder = workdir / "inputs" / env
    folder.mkdir(parents=True, exist_ok=True)
    shipped = shipped_demos(cfgs[0].env.name, cfgs[0].env.get("reward"))
    inputs: dict[str, str] = {}
    if shipped is None:
        demos = record_random_demos(env, folder / "demos.npz", DEMO_ROWS, seed)
        inputs["demos"] = str(demos)
    else:
        demos = shipped
    inputs["demo_path"] = str(demos)
    if any(c.algo.get("uses_reference", False) for c in cfgs):
        out = folder / "reference.pt"
        inputs["reference"] = str(train_bench_reference(env, demos, out, seed, ref_steps))
    return inputs


def train_bench_reference(
    env: str, demos: Path, out: Path, seed: int, ref_steps: int | None
) -> Path:
    """A BC reference (``ref=bc``, ``ref_steps`` steps or the config's) trained on ``demos``."""
    from drlr.reference.command import train_reference_command

    overrides = env_overrides(env)
    group = overrides[0].split("=", 1)[1]
    extra = overrides[1:] + ([f"ref.steps={ref_steps}"] if ref_steps else [])
    opts = {"env": group, "demos": str(demos), "ref": "bc", "out": str(out), "seed": seed}
    path, _ = train_reference_command(opts, extra)
    return path
