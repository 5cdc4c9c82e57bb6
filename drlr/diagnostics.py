"""Diagnostics of DRLR / IBRL training: pure functions of the networks and a batch.

Every metric drlr logs, one line each (the README glossary is built from this list):

- ``ref_selected``: fraction of environment steps on which the reference policy mu acted (acting
  selection probability; the mean of the selector's ``ref_selected`` flags over a collected batch).
- ``q_ref``: reference value the acting rule compared (``drlr``: mean Q'(s', mu(s')) over a demo
  batch; ``ibrl``: Q'(s, mu(s))), averaged over the collected batch.
- ``q_rl``: Q'(s, pi(s)) of the RL proposal at the acting states, averaged over the collected batch.
- ``bootstrap_ref_selected``: fraction of online rows whose critic target used mu's action at s_{t+1}.
- ``bootstrap_q_ref``: reference value the bootstrap rule compared (``drlr``: mean Q'(s', mu(s'))
  over demo next-states), averaged over the online rows.
- ``bootstrap_q_rl``: mean Q'(s_{t+1}, pi(s_{t+1})) of the RL candidate over the online rows.
- ``target_value_mean``: mean critic target y over the online rows (eq. target_est_sac).
- ``alpha``: SAC entropy temperature (fixed or learned).
- ``entropy``: mean of -log pi(a~ given s) over the actor's samples on the batch.
- ``loss_qvalue``: critic loss, the soft Bellman residual summed over the critics (eq. crtic_update).
- ``loss_actor``: actor loss, alpha log pi - Q (SAC, eq. actor_update) or -Q (TD3).
- ``loss_alpha``: temperature loss, -log alpha (log pi + target entropy) (SAC only).
- ``bc_loss_rl``: mean squared error sum_d (pi(s)_d - a_d)^2 of the deterministic RL policy on replay rows; a
  diagnostic, not a loss term.
- ``demo_mahalanobis``: mean Mahalanobis distance of the sampled online states to the Gaussian of the
  demo states (ridge-regularised covariance).
- ``q_return_bias``: mean over evaluation steps of Q(s_t, a_t) minus the discounted Monte-Carlo
  return from t (positive = overestimation).
- ``loss_bc``: Q-filtered behaviour-cloning term of the actor (``bc_weight`` > 0 only; Nair et al.
  2018): bc_weight times the batch mean of ||pi(s) - a*(s)||^2 on the rows whose filter is on.
- ``bc_filtered``: fraction of the batch rows where Q'(s, a*(s)) > Q'(s, pi(s)), i.e. the rows the
  ``loss_bc`` term trains on (a* = mu(s), or the demo action on demo rows).
- ``gap``: ``eval/gap/<metric>``, the hybrid policy's evaluation return or success minus the RL
  policy's alone (methods with a reference policy), at each evaluation.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from drlr import DrlrError
from drlr.selection import critic_values, masked_mean, online_weight


class DemoGaussian:
    """Gaussian fitted on demo states: mean, covariance + ridge, precision and its whitener.

    The demo covariance is often singular (few demos, constant coordinates), so ``ridge`` times the
    identity (scaled by the mean variance, floor 1e-6) is added before inverting.
    """

    def __init__(self, demo_states: torch.Tensor, ridge: float = 1e-3) -> None:
        if demo_states.ndim != 2 or demo_states.shape[0] < 2:
            raise DrlrError(
                f"DemoGaussian needs demo states [N>=2, obs], got {tuple(demo_states.shape)}"
            )
        x = demo_states.detach().double()
        self.mean = x.mean(0)
        cov = torch.cov(x.T).reshape(x.shape[1], x.shape[1])
        scale = cov.diagonal().mean().clamp_min(1e-6)
        self.cov = cov + ridge * scale * torch.eye(x.shape[1], dtype=x.dtype)
        self.precision = torch.linalg.inv(self.cov)
        dtype = demo_states.dtype
        self.whitener = torch.linalg.cholesky(self.precision).to(dtype)  # W W^T = precision
        self.mean, self.precision = self.mean.to(dtype), self.precision.to(dtype)

    def mahalanobis(self, states: torch.Tensor) -> torch.Tensor:
        """sqrt((x - m)^T P (x - m)) per state: ``[..., obs] -> [...]``."""
        return ((states - self.mean.to(states.device)) @ self.whitener.to(states.device)).norm(
            dim=-1
        )


def _online(batch: TensorDictBase) -> torch.Tensor | None:
    return online_weight(batch)


@torch.no_grad()
def bc_loss(actor, batch: TensorDictBase) -> torch.Tensor:
    """Mean ||pi(s) - a||^2 of the deterministic RL policy over the online rows of ``batch``."""
    td = batch.select(*actor.in_keys).copy()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        pred = actor(td).get("action")
    err = (pred - batch.get("action")).pow(2).sum(-1)
    return masked_mean(
        err.reshape(-1), None if _online(batch) is None else _online(batch).reshape(-1)
    )


def discounted_returns(reward: torch.Tensor, done: torch.Tensor, gamma: float) -> torch.Tensor:
    """Monte-Carlo return G_t = r_t + gamma G_{t+1}, restarted after each done: ``[..., T]``."""
    out = torch.zeros_like(reward)
    running = torch.zeros_like(reward[..., 0])
    for t in range(reward.shape[-1] - 1, -1, -1):
        running = reward[..., t] + gamma * running * (~done[..., t]).to(reward.dtype)
        out[..., t] = running
    return out


@torch.no_grad()
def q_return_bias(loss, rollout: TensorDictBase, gamma: float | None = None) -> torch.Tensor:
    """Mean of Q(s_t, a_t) - G_t over an evaluation rollout ``[T]`` or ``[N, T]`` (time last).

    Q is the min over the loss's own critic heads (``loss.qvalue_network_params``); G_t is the
    discounted return to the end of the episode (or of the rollout). ``gamma`` defaults to the loss's
    value estimator's.
    """
    if gamma is None:
        gamma = float(loss.value_estimator.gamma)
    reward = rollout.get(("next", "reward")).squeeze(-1)
    done = rollout.get(("next", "done")).squeeze(-1)
    returns = discounted_returns(reward, done, gamma)
    obs_td = rollout.select("observation")
    q = critic_values(
        loss.qvalue_network, loss.qvalue_network_params, obs_td, rollout.get("action")
    )
    return (q.min(0)[0] - returns).mean()


@torch.no_grad()
def training_diagnostics(
    algorithm, batch: TensorDictBase, demo_gaussian: DemoGaussian | None = None
) -> Mapping[str, torch.Tensor]:
    """The log-interval diagnostics of a training batch: ``bc_loss_rl`` and ``demo_mahalanobis``.

    ``algorithm`` is a :class:`drlr.losses.Algorithm`; ``batch`` a training batch (mixed or not);
    ``demo_gaussian`` the Gaussian of the demo states (``algorithm.extras["demo_gaussian"]``), or
    None to skip the distance. Every value is a detached scalar tensor.
    """
    loss = algorithm.loss
    out = {"bc_loss_rl": bc_loss(loss.actor_network, batch)}
    if demo_gaussian is not None:
        online = _online(batch)
        dist = demo_gaussian.mahalanobis(batch.get("observation")).reshape(-1)
        out["demo_mahalanobis"] = masked_mean(dist, None if online is None else online.reshape(-1))
    return out
