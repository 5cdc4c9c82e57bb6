"""``drlr ref train``: train a reference policy (BC or TD3+BC) from a demo dataset and save it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from drlr import DrlrError
from drlr.config import compose
from drlr.config.compose import plain
from drlr.data import fingerprint, load_demos
from drlr.data.demo_task import check_demo_rewards
from drlr.envs import make_env, observation_layout
from drlr.files.output_files import check_output_file
from drlr.reference.policy import save_reference, task_ref_config, train_reference


def train_reference_command(opts: dict[str, Any], overrides: list[str]) -> tuple[Path, str]:
    """Train per ``opts`` (env, demos, ref, out, seed) and Hydra ``overrides`` (env.*, ref.*)."""
    if not opts["env"] or not opts["demos"]:
        raise DrlrError("env=<task> and demos=<dataset> are required")
    cfg = compose([f"env={opts['env']}", f"ref={opts['ref']}", *overrides])
    env_cfg = plain(cfg.env)
    ref_cfg = task_ref_config(plain(cfg.ref), env_cfg)
    out = Path(opts["out"] or f"reference-{env_cfg['name']}-{ref_cfg['kind']}.pt")
    check_output_file(out, "reference.pt")  # before training, not at the final rename
    env = make_env(env_cfg)
    obs_dim, action_spec = env.observation_spec["observation"].shape[-1], env.action_spec_unbatched
    env.close()
    layout = observation_layout(env_cfg)  # Dict demos are flattened as the env's observation
    clip = bool(opts.get("clip_actions"))
    if ref_cfg["kind"] == "td3bc":  # learns from the demos' rewards; BC reads none
        check_demo_rewards(opts["demos"], env_cfg)
    demos = load_demos(opts["demos"], (obs_dim,), action_spec, layout, clip, "clip_actions=true")
    module = train_reference(ref_cfg, demos, obs_dim, action_spec, seed=int(opts["seed"]))
    save_reference(out, module, ref_cfg, fingerprint(demos), obs_dim, action_spec)
    with torch.no_grad():
        mse = (
            (module(demos.select("observation").clone())["action"] - demos["action"])
            .pow(2)
            .sum(-1)
            .mean()
        )
    return (
        out,
        f"{ref_cfg['kind']} on {demos.shape[0]} transitions, demo action MSE {float(mse):.4g}",
    )
