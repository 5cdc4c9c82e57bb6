"""pi starts at mu: the RL actor's deterministic action regressed onto the reference before RL.

Beyond the paper (``docs/beyond-the-paper.md``, off by default: ``algo.pretrain_steps: 0``). The
paper trains pi from a random initialisation; the deployed policy then has to rediscover, through
the critic, the precision the reference mu already has. IBRL's "RFT" baseline (Hu et al. 2023)
and Jump-start RL instead start the RL policy from the behaviour-cloned one. Here, before the
first frame is collected, pi is fitted for ``pretrain_steps`` Adam steps to

.. math::

    \\min_\\theta \\; \\frac{1}{B} \\sum_i \\lVert \\pi_\\theta(\\tilde s_i) - a^*_i \\rVert^2,
    \\qquad \\tilde s_i = s_i + \\sigma\\, \\mathrm{std}_D \\odot \\varepsilon_i

on minibatches of demo states s_i, with

- pi(s): pi's deterministic action (for SAC the tanh of the Gaussian mean scaled to the action
  box, what evaluation and export deploy; for TD3 the actor's output): the same action the
  Q-filtered BC term of :mod:`drlr.losses.bootstrap` clones;
- a*: mu(s~), the reference's action at the noisy state (``pretrain_target: reference``, the
  default with a reference), or the demonstrator's action at the clean state (``demos``);
- sigma = ``pretrain_noise`` in units of the demo states' std (null: the reference's
  ``input_noise``), the input noise that makes BC robust near the demos (``configs/ref/bc.yaml``).

The batches and the noise come from a generator seeded by the run's seed, and a run's
pretraining restores the global random streams it found (an actor's dropout draws from them),
so it leaves them as they were: a run with pretraining differs from one without only
by pi's weights at frame 0. A TD3-family target actor is set to the pretrained weights. Resumed
runs restore the trained weights and never pretrain again.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase

from drlr import DrlrError
from drlr.losses import Algorithm
from drlr.modules.device import module_device

TARGETS = ("reference", "demos")


@dataclass
class PretrainSettings:
    """The ``algo.pretrain_*`` keys, resolved (see the module docstring); batch 256 and the
    actor's learning rate, as the reference's BC."""

    steps: int = 0
    target: str = "reference"
    noise: float = 0.0
    batch_size: int = 256
    lr: float = 3e-4

    @classmethod
    def of(
        cls, algo_cfg: Mapping[str, Any], ref_cfg: Mapping[str, Any], has_reference: bool
    ) -> PretrainSettings:
        target = algo_cfg.get("pretrain_target") or ("reference" if has_reference else "demos")
        if target not in TARGETS:
            raise DrlrError(f"unknown algo.pretrain_target {target!r}: choose one of {TARGETS}")
        if target == "reference" and not has_reference:
            raise DrlrError(
                f"algo.pretrain_target=reference needs a reference policy, and algo "
                f"{algo_cfg.get('name')!r} has none: use algo.pretrain_target=demos"
            )
        noise = algo_cfg.get("pretrain_noise")
        noise = ref_cfg.get("input_noise") if noise is None else noise
        return cls(
            steps=int(algo_cfg.get("pretrain_steps") or 0),
            target=target,
            noise=float(noise or 0.0),
            lr=float(algo_cfg.get("actor_lr", 3e-4)),
        )


def deterministic_action(loss, obs: torch.Tensor) -> torch.Tensor:
    """pi's deterministic action at ``obs`` (the loss's
    :meth:`~drlr.losses.bootstrap.BootstrapSelectionMixin.deterministic_action`)."""
    return loss.deterministic_action(TensorDict({"observation": obs}, obs.shape[:-1]))


def _targets(settings: PretrainSettings, reference, noisy: torch.Tensor, act) -> torch.Tensor:
    if settings.target == "demos":
        return act
    with torch.no_grad():
        return reference(TensorDict({"observation": noisy}, noisy.shape[:-1])).get("action")


def _sync_target_actor(loss) -> None:
    """TD3's target actor starts where the pretrained actor is (SAC has none)."""
    target = getattr(loss, "target_actor_network_params", None)
    if target is not None:
        target.data.update_(loss.actor_network_params.data)


def pretrain_actor(
    algorithm: Algorithm,
    demos: TensorDictBase,
    reference: TensorDictModuleBase | None,
    settings: PretrainSettings,
    seed: int,
) -> dict[str, float]:
    """Fit pi to ``settings.target`` on the demo states (the module docstring's objective);
    returns ``{"pretrain/loss_first", "pretrain/loss_last"}``: the minibatch loss of the first and
    the mean of the last 100 steps."""
    if demos is None or demos.shape[0] == 0:
        raise DrlrError("algo.pretrain_steps > 0 needs demonstrations: pass demos.path=<dataset>")
    loss = algorithm.loss
    device = module_device(loss)  # the learner's (the same tensors on the CPU)
    obs_all = demos["observation"].detach().to(device)
    act_all = demos["action"].detach().to(device)
    std = obs_all.std(0) if obs_all.shape[0] > 1 else torch.ones(obs_all.shape[-1], device=device)
    gen = torch.Generator().manual_seed(int(seed))
    params = [p for p in loss.actor_network_params.flatten_keys().values() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=settings.lr)
    first, tail = None, []
    for step in range(settings.steps):
        idx = torch.randint(
            obs_all.shape[0], (min(settings.batch_size, obs_all.shape[0]),), generator=gen
        )
        obs = obs_all[idx.to(device)]
        noisy = obs + settings.noise * std * torch.randn(obs.shape, generator=gen).to(device)
        target = _targets(settings, reference, noisy, act_all[idx])
        value = (deterministic_action(loss, noisy) - target).pow(2).sum(-1).mean()
        opt.zero_grad(set_to_none=True)
        value.backward()
        opt.step()
        value = float(value.detach())
        first = value if first is None else first
        if step >= settings.steps - 100:
            tail.append(value)
    _sync_target_actor(loss)
    return {"pretrain/loss_first": first, "pretrain/loss_last": sum(tail) / len(tail)}


def pretrain_at_start(cfg, algorithm: Algorithm, demos, reference) -> dict[str, float]:
    """:func:`pretrain_actor` with the run's ``algo`` and ``ref`` configs; ``{}`` when
    ``algo.pretrain_steps`` is 0 (nothing runs, no random number is drawn)."""
    from drlr.config.compose import plain
    from drlr.reference.policy import task_ref_config

    ref_cfg = task_ref_config(plain(cfg.ref), plain(cfg.env))
    settings = PretrainSettings.of(plain(cfg.algo), ref_cfg, reference is not None)
    if settings.steps == 0:
        return {}
    from drlr.run.checkpoint import rng_untouched

    with rng_untouched():  # e.g. the dropout of IBRL's actor draws from the global stream
        return pretrain_actor(algorithm, demos, reference, settings, int(cfg.seed))


def log_pretrained_at_start(
    losses: Mapping[str, float],
    policy: TensorDictModuleBase,
    env,
    episodes: int,
    logger,
    success_on_termination: bool = False,
) -> dict[str, float]:
    """Log the pretraining losses and pi alone, evaluated right after pretraining, as
    ``pretrain/*`` at step 0 (the start of the unlearning curve), and print one line."""
    if not losses:
        return {}
    from tqdm.auto import tqdm

    from drlr.run.checkpoint import rng_untouched
    from drlr.run.evaluation import evaluate

    metrics = dict(losses)
    if episodes > 0:
        with rng_untouched():
            evaluated, _ = evaluate(
                policy, env, episodes, success_on_termination=success_on_termination
            )
        metrics.update({f"pretrain/{k}": v for k, v in evaluated.items() if k != "episode_length"})
    for key, value in metrics.items():
        logger.log_scalar(key, value, step=0)
    tqdm.write(
        "drlr: pi after pretraining: " + ", ".join(f"{k[9:]} {v:.3g}" for k, v in metrics.items())
    )
    return metrics
