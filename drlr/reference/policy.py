"""Reference policies mu trained from demonstrations: BC and TD3+BC; their checkpoints.

- ``bc``: behaviour cloning, min E_D ||mu(s) - a||^2 (the paper's L_BC);
- ``td3bc``: TD3+BC (Fujimoto & Gu 2021) through TorchRL's ``TD3BCLoss``: actor loss
  -lambda Q(s, mu(s)) + (mu(s) - a)^2 with lambda = alpha / mean|Q| and alpha = 2.5 (the authors'
  latest code has alpha = 0 by accident, which is plain BC: not copied here). As in TD3+BC, the
  actor and the critic both see states standardised with the demo statistics.

``train_reference(ref_cfg, demos, obs_dim, action_spec, seed)`` returns a frozen deterministic actor
(reads ``observation``, writes ``action``). A checkpoint stores the weights, the ref config, the
demo fingerprint and the specs; :func:`load_reference` refuses one that does not match the env or
the demos with a one-line :class:`~drlr.DrlrError`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import Actor
from torchrl.objectives import SoftUpdate, TD3BCLoss, ValueEstimators

from drlr import DrlrError
from drlr.files.output_files import atomic_output
from drlr.losses.factory import net_config
from drlr.modules.nets import ScaledTanh, make_critic, make_deterministic_actor
from drlr.modules.stacked_members import StackedMembers
from drlr.modules.standardize import Standardize

KINDS = ("bc", "td3bc")
FORMAT = "drlr-reference-v1"


def _check(
    ref_cfg: Mapping[str, Any], demos: TensorDictBase, obs_dim: int, action_spec: Bounded
) -> str:
    kind = ref_cfg.get("kind", "bc")
    if kind not in KINDS:
        raise DrlrError(f"unknown reference kind {kind!r}: choose one of {list(KINDS)}")
    if demos is None or demos.shape[0] == 0:
        raise DrlrError("a reference policy needs demonstrations: pass demos.path=<dataset>")
    if (
        demos["observation"].shape[-1] != obs_dim
        or demos["action"].shape[-1] != action_spec.shape[-1]
    ):
        raise DrlrError(
            f"demos have obs {demos['observation'].shape[-1]} / action {demos['action'].shape[-1]}, the env "
            f"{obs_dim} / {action_spec.shape[-1]}: use demos recorded on this task"
        )
    n_val, n_ep = int(ref_cfg.get("val_episodes", 0)), int(episode_ids(demos).max()) + 1
    if n_val and n_val >= n_ep:
        raise DrlrError(
            f"ref.val_episodes={n_val} leaves no training episode of the {n_ep} demo episodes: "
            f"use at most {n_ep - 1} (0 = no validation split)"
        )
    return kind


# ------------------------------------------------------------------------ demo episodes, split


def episode_ids(demos: TensorDictBase) -> torch.Tensor:
    """The episode index of every demo transition (the ``episode`` column, else counted at ``done``)."""
    if "episode" in demos.keys():
        ids = demos["episode"].reshape(-1).long()
        return torch.unique(ids, return_inverse=True)[1]
    done = demos["next", "done"].reshape(-1).long()
    return torch.cat([done.new_zeros(1), done.cumsum(0)[:-1]])


def split_episodes(
    demos: TensorDictBase, n_val: int, member: int, gen: torch.Generator
) -> tuple[TensorDictBase, TensorDictBase | None]:
    """Hold out ``n_val`` whole demo episodes for validation (ensemble members rotate through them)."""
    if not n_val:
        return demos, None
    ids = episode_ids(demos)
    n_ep = int(ids.max()) + 1
    order = torch.randperm(n_ep, generator=gen)
    held = order[torch.arange(member * n_val, (member + 1) * n_val) % n_ep]
    is_val = torch.isin(ids, held)
    return demos[~is_val], demos[is_val]


# ----------------------------------------------------------------------------- BC objective


class BestSnapshot:
    """Early stopping: remembers the weights at the step of the lowest validation loss."""

    def __init__(self) -> None:
        self.step, self.loss, self.state = 0, math.inf, None
        self.history: list[tuple[int, float]] = []

    def offer(self, step: int, loss: float, module: nn.Module) -> None:
        self.history.append((step, loss))
        if loss < self.loss:
            self.step, self.loss = step, loss
            self.state = {k: v.detach().clone() for k, v in module.state_dict().items()}

    def restore(self, module: nn.Module) -> None:
        if self.state is not None:
            module.load_state_dict(self.state)


def action_weights(actions: torch.Tensor, normalize: bool) -> torch.Tensor:
    """Per-dimension weights of the BC error: 1 / Var(a) (MSE on standardised actions) or 1."""
    if not normalize or actions.shape[0] < 2:
        return torch.ones(actions.shape[-1])
    return 1.0 / actions.var(0).clamp_min(1e-4)


def bc_loss(net: nn.Module, obs: torch.Tensor, act: torch.Tensor, weights: torch.Tensor):
    """The paper's L_BC = E_D ||mu(s) - a||^2, optionally weighted per action dimension."""
    return ((net(obs) - act).pow(2) * weights).sum(-1).mean()


def _optimizer(params, ref_cfg: Mapping[str, Any]) -> torch.optim.Optimizer:
    lr, wd = ref_cfg.get("lr", 3e-4), float(ref_cfg.get("weight_decay", 0.0))
    return (
        torch.optim.AdamW(params, lr=lr, weight_decay=wd) if wd else torch.optim.Adam(params, lr=lr)
    )


def _minibatches(n: int, batch_size: int, steps: int, generator: torch.Generator):
    for _ in range(steps):
        yield torch.randint(n, (min(batch_size, n),), generator=generator)


def _noisy(obs: torch.Tensor, std: torch.Tensor, noise: float, gen: torch.Generator):
    """Input noise in units of the demo std (states near the demos keep the demo's action)."""
    if not noise:
        return obs
    return obs + noise * std * torch.randn(obs.shape, generator=gen)


def fit_bc(
    net: nn.Module,
    train: TensorDictBase,
    val: TensorDictBase | None,
    ref_cfg: Mapping[str, Any],
    gen: torch.Generator,
) -> BestSnapshot:
    """Minimise L_BC on ``train``; with ``val``, keep the weights of the best validation step."""
    opt = _optimizer(net.parameters(), ref_cfg)
    obs, act = train["observation"], train["action"]
    weights = action_weights(act, bool(ref_cfg.get("normalize_actions", False)))
    std, noise = (
        obs.std(0) if obs.shape[0] > 1 else torch.ones(obs.shape[-1]),
        float(ref_cfg.get("input_noise") or 0.0),
    )
    every, best = int(ref_cfg.get("val_interval", 100)), BestSnapshot()
    steps = int(ref_cfg.get("steps", 2000))
    for i, idx in enumerate(_minibatches(obs.shape[0], ref_cfg.get("batch_size", 256), steps, gen)):
        loss = bc_loss(net, _noisy(obs[idx], std, noise, gen), act[idx], weights)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if val is not None and ((i + 1) % every == 0 or i + 1 == steps):
            with torch.no_grad():
                best.offer(
                    i + 1, float(bc_loss(net, val["observation"], val["action"], weights)), net
                )
    best.restore(net)
    return best


def td3bc_critic(actor: Actor, obs_dim: int, action_spec: Bounded, ref_cfg: Mapping[str, Any]):
    """TD3+BC's Q(s, a), its states standardised with the actor's demo statistics.

    Fujimoto & Gu normalise the dataset's states, so the critic and the actor both see
    standardised states. Demo states vary little (std 0.01-0.1 per entry on the drawer) beside
    actions in [-1, 1]: on raw states the critic would resolve actions far better than states.
    """
    layer = Standardize(obs_dim)
    layer.load_state_dict(actor.module[0].state_dict())
    return make_critic(
        obs_dim, action_spec.shape[-1], net_config(ref_cfg.get("critic_net")), input_layer=layer
    )


def _fit_td3bc(actor, demos, obs_dim, action_spec, ref_cfg, gen) -> None:
    critic = td3bc_critic(actor, obs_dim, action_spec, ref_cfg)
    loss = TD3BCLoss(
        actor,
        critic,
        action_spec=action_spec,
        alpha=ref_cfg.get("alpha", 2.5),
        policy_noise=ref_cfg.get("policy_noise", 0.2),
        noise_clip=ref_cfg.get("noise_clip", 0.5),
        loss_function="l2",
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=ref_cfg.get("gamma", 0.99))
    updater = SoftUpdate(loss, tau=ref_cfg.get("tau", 0.005))
    opt_q = _optimizer(list(loss.qvalue_network_params.flatten_keys().values()), ref_cfg)
    opt_pi = _optimizer(list(loss.actor_network_params.flatten_keys().values()), ref_cfg)
    data = demos.select("observation", "action", "next")
    every = ref_cfg.get("actor_update_interval", 2)
    steps = ref_cfg.get("steps", 2000)
    for i, idx in enumerate(
        _minibatches(data.shape[0], ref_cfg.get("batch_size", 256), steps, gen)
    ):
        batch = data[idx]
        q_loss, _ = loss.qvalue_loss(batch)
        opt_q.zero_grad(set_to_none=True)
        q_loss.backward()
        opt_q.step()
        if i % every == 0:
            pi_loss, _ = loss.actor_loss(batch)
            opt_pi.zero_grad(set_to_none=True)
            pi_loss.backward()
            opt_pi.step()
            updater.step()


# ------------------------------------------------------------------------------- the network


_MEMBER_BUFFER_LAYERS = {
    Standardize: (("mean", "std"), lambda x, mean, std: (x - mean) / std),
    ScaledTanh: (("center", "half_range"), lambda x, c, h: c + h * torch.tanh(x)),
}


class EnsembleMean(nn.Module):
    """mu(s) = mean_k mu_k(s) over independently trained members (each in the action box).

    Without gradients (acting, the losses' frozen reference) the members run stacked, in one
    batched pass (:class:`drlr.modules.stacked_members.StackedMembers`); with gradients, traced or
    compiled, one after the other.
    """

    def __init__(self, members: list[nn.Module]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)

    def _stacked_members(self) -> StackedMembers:
        stacked = self.__dict__.get("_stacked_members_cache")
        if stacked is None or stacked.members != list(self.members):
            stacked = StackedMembers(self.members, _MEMBER_BUFFER_LAYERS)
            self.__dict__["_stacked_members_cache"] = stacked
        return stacked

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        stacked = self._stacked_members()
        if stacked.usable():
            return stacked(x)
        return torch.stack([m(x) for m in self.members], 0).mean(0)


def _member(ref_cfg: Mapping[str, Any], obs_dim: int, action_spec: Bounded) -> Actor:
    actor = make_deterministic_actor(obs_dim, action_spec, net_config(ref_cfg.get("net")))
    actor.module = nn.Sequential(Standardize(obs_dim), actor.module)
    return actor


def build_reference(ref_cfg: Mapping[str, Any], obs_dim: int, action_spec: Bounded) -> Actor:
    """An untrained reference network of the configured shape (``ensemble`` members), input standardised."""
    k = 1 if ref_cfg.get("ensemble") is None else int(ref_cfg["ensemble"])
    if k < 1:
        raise DrlrError(f"ref.ensemble={k}: use 1 (one network) or more members")
    if k == 1:
        return _member(ref_cfg, obs_dim, action_spec)
    nets = [_member(ref_cfg, obs_dim, action_spec).module for _ in range(k)]
    return Actor(EnsembleMean(nets), in_keys=["observation"], spec=action_spec)


def members(actor: Actor) -> list[nn.Module]:
    """The member networks of a reference (one, or the ensemble's)."""
    net = actor.module
    return list(net.members) if isinstance(net, EnsembleMean) else [net]


def freeze(module: Actor) -> Actor:
    """Evaluation mode, no gradients: the reference policy is never trained by RL."""
    module.requires_grad_(False)
    return module.eval()


def task_ref_config(ref_cfg: Mapping[str, Any], env_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The ``ref`` config with its null keys filled from the task's ``task_defaults.ref``.

    As for the algo keys, a task sets its own defaults (e.g. the drawer's BC input noise, which
    wants less than the bucket's) and a key given on the command line wins.
    """
    out = dict(ref_cfg)
    for key, value in ((env_cfg.get("task_defaults") or {}).get("ref") or {}).items():
        if out.get(key) is None:
            out[key] = value
    return out


def train_reference(
    ref_cfg: Mapping[str, Any],
    demos: TensorDictBase,
    obs_dim: int,
    action_spec: Bounded,
    seed: int = 0,
) -> Actor:
    """Train mu on the demo transitions (``ref_cfg["kind"]``: bc | td3bc); return it frozen.

    Each ensemble member gets its own initialisation, minibatches and (with ``val_episodes``) its
    own held-out episodes; :attr:`Actor.fit_report` lists each member's chosen step.
    """
    kind = _check(ref_cfg, demos, obs_dim, action_spec)
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    actor = build_reference(ref_cfg, obs_dim, action_spec)
    demos = demos.detach()
    n_val, report = int(ref_cfg.get("val_episodes", 0)), []
    for k, net in enumerate(members(actor)):
        train, val = split_episodes(demos, n_val, k, gen)
        if ref_cfg.get("normalize_obs", True):
            net[0].fit(train["observation"])
        if kind == "bc":
            best = fit_bc(net, train, val, ref_cfg, gen)
            report.append({"step": best.step, "val_loss": best.loss} if val is not None else {})
        else:
            member = Actor(net, in_keys=["observation"], spec=action_spec)
            _fit_td3bc(member, train, obs_dim, action_spec, ref_cfg, gen)
            report.append({})
    actor.fit_report = report
    return freeze(actor)


def save_reference(
    path: str | os.PathLike,
    module: Actor,
    ref_cfg: Mapping[str, Any],
    fingerprint: str | None,
    obs_dim: int,
    action_spec: Bounded,
) -> Path:
    """Write the checkpoint atomically (a temp file in the same folder, then rename; the
    umask's mode, :mod:`drlr.files.output_files`)."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "ref_cfg": dict(ref_cfg),
        "fingerprint": fingerprint,
        "obs_dim": int(obs_dim),
        "action_low": action_spec.space.low.detach().cpu().clone(),
        "action_high": action_spec.space.high.detach().cpu().clone(),
        "state_dict": {k: v.detach().cpu() for k, v in module.state_dict().items()},
    }
    with atomic_output(path) as tmp:
        torch.save(payload, tmp)
    return path


def _read(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise DrlrError(f"reference checkpoint {path} not found: train one with `drlr ref train`")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # a truncated or foreign file
        raise DrlrError(
            f"{path} is not a drlr reference checkpoint ({type(err).__name__})"
        ) from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise DrlrError(f"{path} is not a drlr reference checkpoint (expected format {FORMAT})")
    return payload


def trained_fingerprint(path: str | os.PathLike) -> str | None:
    """The fingerprint of the demos a reference checkpoint was trained on (None if not recorded)."""
    return _read(Path(path)).get("fingerprint")


def load_reference(
    path: str | os.PathLike, obs_dim: int, action_spec: Bounded, fingerprint: str | None = None
) -> Actor:
    """Load a frozen reference policy; refuse one trained for other specs or other demos."""
    path = Path(path)
    payload = _read(path)
    low, high = action_spec.space.low.cpu(), action_spec.space.high.cpu()
    if payload["obs_dim"] != obs_dim:
        raise DrlrError(
            f"reference {path} was trained for observations of size {payload['obs_dim']}, the env has {obs_dim}: "
            "retrain it on this task (drlr ref train)"
        )
    same_box = payload["action_low"].shape == low.shape and bool(
        torch.equal(payload["action_low"], low) and torch.equal(payload["action_high"], high)
    )
    if not same_box:
        raise DrlrError(
            f"reference {path} was trained for actions in [{payload['action_low'].tolist()}, "
            f"{payload['action_high'].tolist()}], the env's box differs: retrain it on this task"
        )
    if fingerprint is not None and payload["fingerprint"] != fingerprint:
        raise DrlrError(
            f"reference {path} was trained on demos {payload['fingerprint']}, these are {fingerprint}: "
            "retrain it on these demos or pass the original demos.path"
        )
    module = build_reference(payload["ref_cfg"], obs_dim, action_spec)
    module.load_state_dict(payload["state_dict"])
    return freeze(module)
