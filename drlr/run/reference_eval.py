"""The reference policy mu evaluated alone, before RL starts: a bad reference shows at step 0.

DRLR and IBRL inherit their reference's behaviour (the hybrid policy acts with mu where Q prefers
it), so a reference that learned the wrong thing from the demos (e.g. bucket loading's "empty
lift") spoils a run before its first update. :func:`reference_metrics` runs mu deterministically
on the run's evaluation env; the trainer logs the result as ``ref/*`` at step 0 and prints
:func:`describe`'s line.
"""

from __future__ import annotations

from collections.abc import Mapping

from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from drlr.run.evaluation import evaluate

PREFIX = "ref/"


def reference_eval_episodes(cfg) -> int:
    """``reference.eval_episodes``, or ``eval.episodes`` when it is null (the default): mu alone is
    scored over as many episodes as pi, so ``ref/*`` and ``eval/rl/*`` compare like for like."""
    episodes = cfg.reference.get("eval_episodes")
    return int(cfg.eval.episodes if episodes is None else episodes)


def reference_metrics(
    reference: TensorDictModuleBase,
    env: EnvBase,
    episodes: int,
    success_on_termination: bool = False,
) -> dict[str, float]:
    """``ref/return``, ``ref/success`` (when the task has one), ``ref/<task metric>`` over ``episodes``."""
    metrics, _ = evaluate(reference, env, episodes, success_on_termination=success_on_termination)
    return {PREFIX + k: v for k, v in metrics.items() if k != "episode_length"}


def describe(metrics: Mapping[str, float], episodes: int) -> str:
    """One line for the console: the reference's return, success rate and task metrics."""
    parts = [f"{k[len(PREFIX) :]} {v:.3g}" for k, v in metrics.items()]
    return f"reference policy alone over {episodes} eval episodes: " + ", ".join(parts)


def log_reference_at_start(
    reference: TensorDictModuleBase | None,
    env: EnvBase,
    episodes: int,
    logger,
    success_on_termination: bool = False,
) -> dict[str, float]:
    """Evaluate mu alone, log ``ref/*`` at step 0 and print one line; nothing without mu or episodes."""
    if reference is None or episodes <= 0:
        return {}
    from tqdm.auto import tqdm

    metrics = reference_metrics(reference, env, episodes, success_on_termination)
    for key, value in metrics.items():
        logger.log_scalar(key, value, step=0)
    tqdm.write(f"drlr: {describe(metrics, episodes)}")
    return metrics
