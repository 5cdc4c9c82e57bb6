"""One gradient step of an :class:`~drlr.losses.Algorithm`, as a TorchRL ``OptimizationStepper``.

Per step: the loss runs on the sampled batch (online rows, plus the demo rows when the algorithm
reads them or ``demos_in_loss`` is set; its actor terms are left out on steps where no optimiser
that reads them steps, e.g. TD3's delayed actor, and reported at their last values), each :class:`~drlr.losses.OptimizerGroup` whose interval
has come steps on the sum of its loss terms (one backward pass, per-group gradient-norm clipping),
the ``td_error`` priorities of the online rows are written back, and the target networks are
soft-updated (``Algorithm.tau``). Non-finite losses are flagged without a host sync and checked
once per update round by :meth:`AlgorithmStepper.check_finite`. In a training run the step's
scalars go to a :class:`~drlr.run.round_mean.RoundMean` (the round's means in one packed tensor)
instead of TorchRL's per-key averaging.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.trainers import OptimizationStepper, Trainer

from drlr import DrlrError
from drlr.data import MixedSampler
from drlr.losses import Algorithm

if TYPE_CHECKING:
    from drlr.run.round_mean import RoundMean


class AlgorithmStepper(OptimizationStepper):
    """Steps the algorithm's optimisers on one batch (see the module docstring)."""

    updates_replay_priority = True

    def __init__(
        self,
        algorithm: Algorithm,
        sampler: MixedSampler,
        grad_clip: float | None,
        demos_in_loss: bool,
        round_mean: RoundMean | None = None,
    ) -> None:
        self.algorithm = algorithm
        self.sampler = sampler
        self.grad_clip = grad_clip
        self.demos_in_loss = demos_in_loss
        self.target_updater = algorithm.target_updater
        self.optimizer_step_count = 0
        self._finite = torch.ones((), dtype=torch.bool)
        self._last_actor_terms: dict[str, torch.Tensor] = {}
        self.round_mean = round_mean

    def _loss_batch(self, batch: TensorDictBase) -> TensorDictBase:
        no_demo_rows = not self.sampler.demo_batch_size
        if no_demo_rows or self.demos_in_loss or self.algorithm.reads_demo_rows:
            return batch
        return batch[batch["index"] >= 0]  # rows from the demo storage carry index -1

    def _actor_terms_unused(self, active: list) -> bool:
        """Whether no optimiser stepping this time reads the loss's actor terms."""
        keys = getattr(self.algorithm.loss, "actor_output_keys", ())
        return bool(keys) and not {k for g in active for k in g.loss_keys}.intersection(keys)

    def step(self, trainer: Trainer, sub_batch: TensorDictBase) -> TensorDictBase:
        """One gradient step; returns its detached scalars (loss terms, diagnostics, gradient
        norms), or, with ``round_mean``, folds them into it and returns an empty TensorDict."""
        scalars = self._update(sub_batch)
        if self.round_mean is not None:
            self.round_mean.add(scalars)
            return TensorDict()
        return TensorDict({k: v.detach() for k, v in scalars.items()}, [])

    def _update(self, sub_batch: TensorDictBase) -> dict[str, torch.Tensor]:
        batch = self._loss_batch(sub_batch)
        active = [
            g for g in self.algorithm.optimizers.values() if g.steps_at(self.optimizer_step_count)
        ]
        loss, skipped = self.algorithm.loss, self._actor_terms_unused(active)
        if skipped:  # only losses that declare actor_output_keys (drlr's) read the flag
            loss.skip_actor_terms = True
        try:
            losses = loss(batch)
        finally:
            if skipped:
                loss.skip_actor_terms = False
        total = sum(losses[k] for g in active for k in g.loss_keys)
        total.backward()
        self._finite = self._finite & torch.isfinite(total.detach())
        grad_norms = {}
        for name, group in self.algorithm.optimizers.items():
            if group in active:
                if self.grad_clip:
                    grad_norms[f"grad_norm_{name}"] = torch.nn.utils.clip_grad_norm_(
                        group.params, self.grad_clip
                    )
                group.optimizer.step()
        for group in self.algorithm.optimizers.values():
            group.optimizer.zero_grad(set_to_none=True)
        self.target_updater.step()
        self.sampler.update_priority(batch)
        self.optimizer_step_count += 1
        return self._scalars(losses, grad_norms, skipped)

    def _scalars(
        self, losses: TensorDictBase, grad_norms: dict, skipped: bool
    ) -> dict[str, torch.Tensor]:
        """The step's 0-d entries; on a step whose actor terms were not computed, their last
        computed values."""
        scalars = {k: v for k, v in losses.items() if isinstance(v, torch.Tensor) and v.ndim == 0}
        actor_keys = getattr(self.algorithm.loss, "actor_output_keys", ())
        if skipped:  # (none yet during a critic warm-up: the actor terms are not logged then)
            for key in actor_keys:
                scalars.pop(key, None)
            scalars.update(self._last_actor_terms)
        else:
            self._last_actor_terms = {k: scalars[k].detach() for k in actor_keys if k in scalars}
        scalars.update(grad_norms)
        return scalars

    def check_finite(self, frames: int) -> None:
        """Raise if any loss since the last check was NaN or infinite."""
        if not bool(self._finite):
            raise DrlrError(
                f"non-finite loss during the update round ending at frame {frames}: training stopped "
                "(checkpoints written before it are unchanged); lower the learning rates, clip gradients (algo.grad_clip) or check rewards"
            )

    def state_dict(self) -> dict:
        return {
            "optimizer_step_count": self.optimizer_step_count,
            "optimizers": {
                k: g.optimizer.state_dict() for k, g in self.algorithm.optimizers.items()
            },
        }

    def load_state_dict(self, state_dict: dict) -> None:
        self.optimizer_step_count = state_dict["optimizer_step_count"]
        for k, g in self.algorithm.optimizers.items():
            g.optimizer.load_state_dict(state_dict["optimizers"][k])
