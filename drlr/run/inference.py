"""Load a trained agent from a checkpoint and evaluate it (``drlr eval``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from drlr import DrlrError
from drlr.config.compose import plain
from drlr.envs import make_env
from drlr.files.safe_io import require_code_allowed
from drlr.losses import Algorithm
from drlr.run.assembly import build_agent, load_run_demos, seed_everything
from drlr.run.checkpoint import latest_checkpoint, load_state
from drlr.run.evaluation import evaluate_policies
from drlr.selection import refresh_selector


def load_agent(
    checkpoint: str | Path, allow_code: bool = False, reference: str | Path | None = None
) -> tuple[Algorithm, Any, Path, dict[str, Any]]:
    """(algorithm with trained weights, config, checkpoint dir, saved state) of a checkpoint.

    A saved config that names code (``module:callable`` entries, imports) is refused unless
    ``allow_code`` (see docs/security.md): a run is data, opening it runs nothing of it.
    ``reference``: a reference policy file to use instead of the run's (``reference.checkpoint=``);
    a run without one is refused, never given a new one written into it.
    """
    ckpt = latest_checkpoint(checkpoint)
    state = load_state(ckpt)
    require_code_allowed(state["config"], ckpt / "state.pt", allow_code)
    cfg = OmegaConf.create(state["config"])
    if reference:
        cfg.reference.checkpoint = str(reference)
    run_dir = ckpt.parent.parent
    env = make_env(plain(cfg.env))
    obs_dim, action_spec = env.observation_spec["observation"].shape[-1], env.action_spec_unbatched
    env.close()
    demos = load_run_demos(cfg, obs_dim, action_spec, trained_on=_reference_demos(cfg, run_dir))
    algorithm = build_agent(
        cfg, run_dir, obs_dim, action_spec, demos, train_missing=False
    ).algorithm
    algorithm.loss.load_state_dict(state["loss"])
    algorithm.exploration_policy.load_state_dict(state["policy"])
    refresh_selector(algorithm.exploration_policy)  # the cached demo-side value of the new weights
    return algorithm, cfg, ckpt, state


def _reference_demos(cfg: Any, run_dir: Path) -> str | None:
    """The fingerprint of the demos the run's reference policy was trained on, if it has one."""
    from drlr.reference.policy import trained_fingerprint

    if not cfg.algo.get("uses_reference", False):
        return None
    path = Path(cfg.reference.checkpoint or run_dir / "reference.pt")
    return trained_fingerprint(path) if path.is_file() else None


def evaluate_checkpoint(
    checkpoint: str,
    episodes: int,
    video: bool | str = False,
    policy: str | None = None,
    seed: int | None = None,
    allow_code: bool = False,
    reference: str | None = None,
) -> tuple[dict[str, Any], list[Path] | None]:
    """Evaluation metrics of a checkpoint (and the video path when ``video`` is set).

    Every policy of the method is evaluated from the same initial states (``rl``; ``hybrid`` and
    ``reference``, mu alone, for methods with a reference policy;
    :func:`drlr.run.evaluation.evaluate_policies`), or only ``policy``.
    Returns ``{"frames": N, "<policy>/<metric>": value, ...}``.
    """
    algorithm, cfg, ckpt, state = load_agent(checkpoint, allow_code, reference)
    policies = dict(algorithm.extras.get("eval_policies", {"rl": algorithm.eval_policy}))
    mu = getattr(algorithm.loss, "reference", None)
    if mu is not None:  # is pi alone at or above the policy it started from, on the same states?
        policies["reference"] = mu
    if policy is not None:
        if policy not in policies:
            raise DrlrError(
                f"policy={policy} is not available for algo={cfg.algo.name}: choose {', '.join(policies)}"
            )
        policies = {policy: policies[policy]}
    seed = int(cfg.seed) + 20_000 if seed is None else int(seed)
    seed_everything(seed)
    video_path = None
    if video:
        video_path = (
            Path(video)
            if isinstance(video, str)
            else ckpt.parent.parent / "videos" / f"eval-{state['frames']:010d}-cli.mp4"
        )
    env = make_env(plain(cfg.env), seed=seed, render=video_path is not None)
    try:
        results = evaluate_policies(
            policies,
            env,
            episodes,
            seed=seed,
            success_on_termination=bool(cfg.env.get("success_on_termination", False)),
            video_path=video_path,
        )
    finally:
        env.close()
    metrics: dict[str, Any] = {"frames": state["frames"]}
    for name, (m, _) in results.items():
        metrics.update({f"{name}/{k}": v for k, v in m.items()})
    videos = None
    if video_path is not None:
        videos = [video_path.with_name(f"{video_path.stem}-{name}.mp4") for name in results]
    return metrics, videos
