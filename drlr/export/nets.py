"""Plain ``torch.nn`` copies of a trained policy, free of TensorDict and TorchRL, for export.

:mod:`drlr.export.writer` traces these modules into an ONNX or TorchScript file. Each one takes the raw
observation ``[batch, obs_dim]`` in the env's own dtype, applies the preprocessing drlr's env
pipeline applies to observations (:func:`drlr.envs.make_env`: ``DoubleToFloat``, a cast to
float32; the observation is already the flat ``observation`` vector, and the reference policy
standardises its input with its own demo statistics inside its network), and returns the action:

- :class:`RLPolicyNet`: the RL policy's deterministic action. SAC family: the Gaussian mean
  squashed by tanh and scaled to the action box, ``(high + low) / 2 + (high - low) / 2 *
  tanh(loc)`` (TorchRL's ``TanhNormal`` deterministic sample); TD3 family: the deterministic
  actor mu(s) (dropout off).
- :class:`HybridPolicyNet`: the action selector at batch one (Algorithm 1, lines 7-9): the
  reference action mu(s) where its value beats Q'(s, pi(s)), else pi(s). For the DRLR rules the
  reference side is a stored constant, the demo-side value mean_j Q'(s'_j, mu(s'_j)); for the
  batch of one the paper's batch mean of Q'(s_i, pi(s_i)) is that state's own value, so the rule
  is a per-state comparison (and a batch of states is compared state by state). IBRL: Q'(s, mu(s))
  against Q'(s, pi(s)) (greedy).

Every module is a deep copy in eval mode without gradients: the run's modules are not changed.
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.modules import Actor, ProbabilisticActor, TanhNormal

from drlr import DrlrError
from drlr.selection import DEMO_MEAN, STATE, ActionSelector, InferenceMode, get_rule, rule_names

# The exported hybrid implements the rules registered as exportable (a per-state q_ref > q_rl
# when deterministic), compared with the stored demo-side value (side demo_mean) or with
# Q'(s, mu(s)) (side state).
EXPORT_SIDES = (DEMO_MEAN, STATE)


def _exportable_rules() -> list[str]:
    return [
        name
        for name in rule_names()
        if get_rule(name).exportable and get_rule(name).side in EXPORT_SIDES
    ]


def frozen(module: nn.Module) -> nn.Module:
    """A deep copy of ``module`` in eval mode without gradients."""
    out = copy.deepcopy(module)
    out.requires_grad_(False)
    return out.eval()


class TanhMean(nn.Module):
    """``(high + low) / 2 + (high - low) / 2 * tanh(loc)`` of a net writing ``(loc, scale)``."""

    def __init__(self, net: nn.Module, low: torch.Tensor, high: torch.Tensor) -> None:
        super().__init__()
        self.net = net
        self.register_buffer("center", ((high + low) / 2).detach().clone().float())
        self.register_buffer("half_range", ((high - low) / 2).detach().clone().float())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        loc = self.net(obs)[0]
        return self.center + self.half_range * torch.tanh(loc)


def deterministic_net(policy: TensorDictModuleBase) -> nn.Module:
    """``observation -> action`` of a drlr actor (see the module docstring), as a plain module."""
    if isinstance(policy, InferenceMode):
        policy = policy.module
    if isinstance(policy, ProbabilisticActor):
        params, dist = policy.module[0], policy.module[-1]
        if dist.distribution_class is not TanhNormal or list(params.out_keys) != ["loc", "scale"]:
            raise DrlrError(
                f"cannot export a {dist.distribution_class.__name__} policy: drlr exports "
                "tanh-Gaussian (SAC) and deterministic (TD3) actors"
            )
        kwargs = dist.distribution_kwargs
        if kwargs.get("tanh_loc") or "low" not in kwargs:
            raise DrlrError("cannot export this SAC actor: it has no action bounds or a tanh_loc")
        return frozen(TanhMean(params.module, kwargs["low"], kwargs["high"]))
    if isinstance(policy, Actor):
        return frozen(policy.module)
    raise DrlrError(
        f"cannot export a {type(policy).__name__} policy: drlr exports its SAC and TD3 actors"
    )


class RLPolicyNet(nn.Module):
    """Raw observation -> the RL policy's deterministic action."""

    def __init__(self, actor: nn.Module) -> None:
        super().__init__()
        self.actor = actor

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.actor(observation.to(torch.float32))


class MinCritic(nn.Module):
    """Q'(s, a) = min over the target critic heads (at most ``num_min`` heads: all of them)."""

    def __init__(self, heads: list[nn.Module]) -> None:
        super().__init__()
        self.heads = nn.ModuleList(heads)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        q = torch.stack([head(obs, action) for head in self.heads], 0)  # [N, B, 1]
        return q.min(0)[0].squeeze(-1)


def target_critic(critic: TensorDictModuleBase, params: TensorDictBase) -> MinCritic:
    """One plain copy of the critic network per head of the stacked target parameters."""
    heads = []
    for i in range(params.batch_size[0]):
        with params[i].to_module(critic):
            heads.append(frozen(critic.module))
    return MinCritic(heads)


class HybridPolicyNet(nn.Module):
    """Raw observation -> (the selector's action, whether the reference acted) per state."""

    def __init__(
        self,
        rl: nn.Module,
        reference: nn.Module,
        critic: MinCritic,
        demo_value: torch.Tensor | None,
    ) -> None:
        super().__init__()
        self.rl, self.reference, self.critic = rl, reference, critic
        self.use_demo_value = demo_value is not None
        self.register_buffer(
            "demo_value", torch.zeros(()) if demo_value is None else demo_value.detach().clone()
        )

    def forward(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        obs = observation.to(torch.float32)
        a_rl, a_ref = self.rl(obs), self.reference(obs)
        q_rl = self.critic(obs, a_rl)
        q_ref = self.demo_value.expand_as(q_rl) if self.use_demo_value else self.critic(obs, a_ref)
        use_ref = q_ref > q_rl
        return torch.where(use_ref.unsqueeze(-1), a_ref, a_rl), use_ref


def exportable_selector(selector: ActionSelector) -> None:
    """Refuse, with one line, a selector whose batch-of-one rule has no deterministic file form."""
    rule, n = selector.rule, selector.critic_params.batch_size[0]
    if rule not in _exportable_rules():
        raise DrlrError(
            f"policy=hybrid export supports the rules {_exportable_rules()}, "
            f"this run uses {rule!r}: export policy=rl"
        )
    if n > selector.num_min:
        raise DrlrError(
            f"policy=hybrid export needs a target critic of at most {selector.num_min} heads; this "
            f"run has {n} and takes a random {selector.num_min} of them at every step, which no "
            "fixed file reproduces: export policy=rl"
        )


@torch.no_grad()
def demo_side_value(selector: ActionSelector, critic: MinCritic, reference: nn.Module):
    """mean_j Q'(s'_j, mu(s'_j)) over every demo state: the expectation of the value the selector
    draws on ``compare_batch_size`` demo states (:meth:`ActionSelector.refresh_demo_value`)."""
    demo = selector.demo_states.to(torch.float32)
    return critic(demo, reference(demo)).mean()


def hybrid_net(selector: ActionSelector, rl_policy: TensorDictModuleBase) -> HybridPolicyNet:
    """The plain-module hybrid of ``selector``, acting with ``rl_policy`` (the run's eval actor).

    For the DRLR rules the selector's ``demo_value`` buffer is set to the full demo mean, so the
    torch selector and the exported file compare against the same stored value.
    """
    exportable_selector(selector)
    critic = target_critic(selector.critic, selector.critic_params)
    reference = frozen(selector.reference.module)
    demo_value = None
    if selector.side == DEMO_MEAN:
        demo_value = demo_side_value(selector, critic, reference)
        selector.demo_value.copy_(demo_value)
    return HybridPolicyNet(deterministic_net(rl_policy), reference, critic, demo_value)
