"""Hooks of drlr's TorchRL ``Trainer``, in the order a collected batch meets them.

- :class:`ReplayHook` (``batch_process``, ``process_optim_batch``): extends the online replay with
  the collected transitions; samples the mixed online + demo batch for each gradient step.
- :class:`CollectionLogHook` (``pre_steps_log``): episode returns and lengths finished in the
  batch, acting selection diagnostics, replay size, frames per second.
- :class:`RoundEndHook` (``post_steps``): non-finite loss check, then weight sync to the workers.
- :class:`EvalCheckpointHook` (``post_steps_log``): periodic evaluation (+ video, Q-return bias),
  training diagnostics and periodic atomic checkpoints.
- :mod:`drlr.run.progress` (``post_steps_log``): a tqdm bar on a terminal, plain progress lines
  elsewhere.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.collectors import BaseCollector
from torchrl.data import TensorDictPrioritizedReplayBuffer
from torchrl.trainers import Trainer, TrainerHookBase

from drlr.data import MixedSampler, as_transitions
from drlr.run.checkpoint import rng_untouched
from drlr.run.hook_base import StatelessHook
from drlr.run.interval_log import Weighted
from drlr.run.updates import AlgorithmStepper
from drlr.selection.pi_episodes import PI_EPISODE_KEY

ACTING_KEYS = {
    "ref_selected": "acting/ref_selected",
    "q_ref": "acting/q_ref",
    "q_rl": "acting/q_rl",
}


class ReplayHook(StatelessHook):
    """Online replay writes and mixed-batch sampling.

    ``prepare`` (optional) completes the transitions before they are stored, e.g.
    :class:`drlr.data.reference_actions.StoreReferenceActions`.
    """

    def __init__(
        self,
        replay: TensorDictPrioritizedReplayBuffer,
        sampler: MixedSampler,
        prepare: Callable[[TensorDictBase], TensorDictBase] | None = None,
    ) -> None:
        self.replay, self.sampler, self.prepare = replay, sampler, prepare

    def extend(self, batch: TensorDictBase) -> TensorDictBase:
        transitions = as_transitions(batch)
        if self.prepare is not None:
            transitions = self.prepare(transitions)
        self.replay.extend(transitions)
        return batch

    def sample(self, batch: TensorDictBase) -> TensorDictBase:
        return self.sampler.sample()

    def register(self, trainer: Trainer, name: str = "replay") -> None:
        trainer.register_op("batch_process", self.extend)
        trainer.register_op("process_optim_batch", self.sample)
        trainer.register_module(name, self)


def ended_success(
    flat: TensorDictBase, done: torch.Tensor, success_on_termination: bool
) -> torch.Tensor | None:
    """Success flags of the episodes ending in a flat batch; None when the task has no success.

    Success comes from the env's ``success`` entry, else (``success_on_termination``) from
    ``terminated`` at the episode end.
    """
    if ("next", "success") in flat.keys(True):
        return flat["next", "success"].reshape(-1)[done]
    if success_on_termination:
        return flat["next", "terminated"].reshape(-1)[done]
    return None


def collection_metrics(
    batch: TensorDictBase, replay_size: int, success_on_termination: bool = False
) -> dict[str, Any]:
    """Metrics of a collected batch (episodes that ended in it, acting diagnostics)."""
    flat = batch.reshape(-1)
    out: dict[str, Any] = {"replay/size": replay_size}
    done = flat["next", "done"].reshape(-1)
    if done.any():
        out["train/episode_return"] = flat["next", "episode_reward"].reshape(-1)[done].mean()
        out["train/episode_length"] = flat["next", "step_count"].reshape(-1)[done].float().mean()
        success = ended_success(flat, done, success_on_termination)
        if success is not None:
            out["train/success"] = success.float().mean()
    for key, name in ACTING_KEYS.items():
        if key in flat.keys():
            out[name] = flat[key].float().mean()
    return out


EPISODE_METRICS = ("train/episode_return", "train/episode_length", "train/success")
PHASE_STEPS = 100  # width of the episode-phase bins of mu's share of the actions


def phase_shares(flat: TensorDictBase, width: int = PHASE_STEPS) -> dict[str, Weighted]:
    """mu's share of the actions by episode phase: ``acting/ref_selected_by_step/<a>-<b>`` for the
    steps ``a..b`` of an episode (bins of ``width`` steps), each weighted by its frames."""
    if "ref_selected" not in flat.keys() or "step_count" not in flat.keys():
        return {}
    chosen = flat["ref_selected"].reshape(-1).float()
    phase = flat["step_count"].reshape(-1) // width
    out = {}
    for b in torch.unique(phase).tolist():
        rows = phase == b
        lo = int(b) * width
        out[f"acting/ref_selected_by_step/{lo:03d}-{lo + width - 1:03d}"] = Weighted(
            chosen[rows].mean(), int(rows.sum())
        )
    return out


def pi_episode_metrics(flat: TensorDictBase, success_on_termination: bool) -> dict[str, Weighted]:
    """Training episodes pi acted alone (``algo.pi_episodes``, :mod:`drlr.selection.pi_episodes`)
    that ended in a flat batch: ``train/pi_episode_return`` and ``train/pi_episode_success``, each
    weighted by the number of such episodes; ``{}`` when none ended or the env has no flag."""
    if PI_EPISODE_KEY not in flat.keys():
        return {}
    done = flat["next", "done"].reshape(-1)
    ended = done & flat[PI_EPISODE_KEY].reshape(-1)
    count = int(ended.sum())
    if not count:
        return {}
    out = {
        "train/pi_episode_return": Weighted(
            flat["next", "episode_reward"].reshape(-1)[ended].mean(), count
        )
    }
    success = ended_success(flat, ended, success_on_termination)
    if success is not None:
        out["train/pi_episode_success"] = Weighted(success.float().mean(), count)
    return out


class CollectionLogHook(TrainerHookBase):
    """Logs :func:`collection_metrics` (episode metrics weighted by the episodes that ended in
    the batch, acting metrics by its frames: :mod:`drlr.run.interval_log` averages them over the log
    interval), :func:`phase_shares` and the overall frames per second."""

    def __init__(
        self, replay: TensorDictPrioritizedReplayBuffer, success_on_termination: bool = False
    ) -> None:
        self.replay, self.success_on_termination = replay, success_on_termination
        self._t0, self._frames0 = time.perf_counter(), None
        self.episodes = self.successes = 0
        self.has_success = False  # whether the task defines success at all

    def __call__(self, batch: TensorDictBase) -> dict[str, Any]:
        flat = batch.reshape(-1)
        ended = int(flat["next", "done"].sum())
        out: dict[str, Any] = {
            key: Weighted(value, ended if key in EPISODE_METRICS else flat.numel())
            for key, value in collection_metrics(
                batch, len(self.replay), self.success_on_termination
            ).items()
        }
        out.update(phase_shares(flat))
        out.update(pi_episode_metrics(flat, self.success_on_termination))
        self._count_episodes(batch)
        trainer = self._trainer
        if self._frames0 is None:
            self._frames0 = trainer.collected_frames - batch.numel()
        elapsed = time.perf_counter() - self._t0
        out["train/fps"] = (trainer.collected_frames - self._frames0) / max(elapsed, 1e-9)
        return out

    def _count_episodes(self, batch: TensorDictBase) -> None:
        """Running totals of finished training episodes and successful ones."""
        flat = batch.reshape(-1)
        done = flat["next", "done"].reshape(-1)
        self.episodes += int(done.sum())
        success = ended_success(flat, done, self.success_on_termination)
        if success is not None:
            self.successes += int(success.sum())
            self.has_success = True

    def state_dict(self) -> dict:
        return {
            "episodes": self.episodes,
            "successes": self.successes,
            "has_success": self.has_success,
        }

    def load_state_dict(self, state_dict: dict) -> None:
        self.episodes, self.successes = state_dict["episodes"], state_dict["successes"]
        self.has_success = state_dict.get("has_success", False)

    def register(self, trainer: Trainer, name: str = "collection_log") -> None:
        self._trainer = trainer
        trainer.register_op("pre_steps_log", self)


class RoundEndHook(StatelessHook):
    """After an update round: stop on non-finite losses, refresh the acting selector's cached
    demo-side value (:meth:`drlr.selection.ActionSelector.refresh_demo_value`), then push the
    weights (and that value) to the workers."""

    def __init__(
        self, stepper: AlgorithmStepper, collector: BaseCollector, policy: Any = None
    ) -> None:
        self.stepper, self.collector = stepper, collector
        self.refresh = getattr(policy, "refresh_demo_value", None)

    def __call__(self) -> None:
        self.stepper.check_finite(self._trainer.collected_frames)
        if self.refresh is not None:
            self.refresh()
        self.collector.update_policy_weights_()

    def register(self, trainer: Trainer, name: str = "round_end") -> None:
        self._trainer = trainer
        trainer.register_op("post_steps", self)


class EvalCheckpointHook(StatelessHook):
    """Every ``eval_interval`` frames: evaluate and log; every ``ckpt_interval`` frames: checkpoint.

    ``evaluate(frames) -> dict`` and ``checkpoint(frames)`` are the run's own callables;
    ``diagnostics() -> dict`` runs at the log interval. Both side tasks run without moving the
    training generators (:func:`drlr.run.checkpoint.rng_untouched`): the intervals never change what
    is learned.
    """

    def __init__(
        self,
        evaluate: Callable[[int], dict[str, float]],
        checkpoint: Callable[[int], None],
        diagnostics: Callable[[], dict[str, Any]],
        eval_interval: int,
        ckpt_interval: int,
        log_interval: int,
        start_frames: int = 0,
    ) -> None:
        self.evaluate, self.checkpoint, self.diagnostics = evaluate, checkpoint, diagnostics
        self.eval_interval, self.ckpt_interval, self.log_interval = (
            eval_interval,
            ckpt_interval,
            log_interval,
        )
        self.last_eval = self.last_ckpt = self.last_diag = start_frames
        self.last_eval_return: float | None = None

    def state_dict(self) -> dict[str, int]:
        """The schedule (frames of the last evaluation, checkpoint and diagnostics): a resumed
        run evaluates, checkpoints and logs at the frames an uninterrupted run would."""
        return {"eval": self.last_eval, "ckpt": self.last_ckpt, "diag": self.last_diag}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.last_eval, self.last_ckpt, self.last_diag = state["eval"], state["ckpt"], state["diag"]

    def __call__(self, batch: TensorDictBase) -> dict[str, Any] | None:
        frames = self._trainer.collected_frames
        done = frames >= self._trainer.total_frames
        out: dict[str, Any] = {}
        if self.log_interval and frames - self.last_diag >= self.log_interval:
            self.last_diag = frames
            with rng_untouched():
                out.update(self.diagnostics())
        if self.eval_interval and (frames - self.last_eval >= self.eval_interval or done):
            self.last_eval = frames
            with rng_untouched():
                metrics = self.evaluate(frames)
            self.last_eval_return = metrics.get("eval/rl/return")
        if self.ckpt_interval and (frames - self.last_ckpt >= self.ckpt_interval or done):
            self.last_ckpt = frames
            self.checkpoint(frames)
        return out or None

    def register(self, trainer: Trainer, name: str = "eval_checkpoint") -> None:
        self._trainer = trainer
        trainer.register_op("post_steps_log", self)


def to_float(metrics: dict[str, Any]) -> dict[str, float]:
    return {k: float(v) if isinstance(v, torch.Tensor) else v for k, v in metrics.items()}
