"""Actor and critic factories on TorchRL modules.

Every network reads the flat ``"observation"`` entry and writes the keys TorchRL's losses expect:

- :func:`make_sac_actor`: a tanh-squashed Gaussian ``ProbabilisticActor`` writing ``loc``, ``scale``
  and ``action`` (the RL policy of SAC, DRLR and RLPD; the losses draw and score their own samples,
  so acting does not compute the log-prob).
- :func:`make_deterministic_actor`: a tanh ``Actor`` writing ``action`` (TD3 / IBRL actors and the
  BC or TD3+BC reference policy).
- :func:`make_critic`: a ``ValueOperator`` Q(s, a) writing ``state_action_value``; LayerNorm and
  dropout are options (RLPD and IBRL use LayerNorm critics).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MLP, Actor, ProbabilisticActor, TanhNormal, ValueOperator

OBSERVATION_KEY = "observation"


@dataclass
class NetConfig:
    """Network shape shared by actors and critics.

    Attributes:
        hidden: widths of the hidden layers (the paper and the authors' code: 256-256).
        activation: name of a ``torch.nn`` activation class.
        layer_norm: LayerNorm after each hidden linear layer (RLPD, IBRL critics).
        dropout: dropout probability after each hidden layer (IBRL actor: 0.1 in the paper), 0 = off.
    """

    hidden: Sequence[int] = (256, 256)
    activation: str = "ReLU"
    layer_norm: bool = False
    dropout: float = 0.0


def _activation(name: str) -> type[nn.Module]:
    cls = getattr(nn, name, None)
    if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
        raise ValueError(
            f"unknown activation {name!r}: use a torch.nn class name such as ReLU or Tanh"
        )
    return cls


def mlp(in_features: int, out_features: int, cfg: NetConfig) -> nn.Module:
    """A TorchRL ``MLP`` with the options of ``cfg`` (explicit layers when LayerNorm is on)."""
    if cfg.layer_norm:
        return _mlp_with_layer_norm(in_features, out_features, cfg)
    return MLP(
        in_features=in_features,
        out_features=out_features,
        num_cells=list(cfg.hidden),
        activation_class=_activation(cfg.activation),
        dropout=cfg.dropout or None,
    )


class LayerNormMLP(nn.Sequential):
    """An ``nn.Sequential`` that, like TorchRL's ``MLP``, concatenates several inputs (s, a) first."""

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return super().forward(inputs[0] if len(inputs) == 1 else torch.cat(inputs, -1))


def _mlp_with_layer_norm(in_features: int, out_features: int, cfg: NetConfig) -> nn.Module:
    """Linear -> LayerNorm -> activation (-> dropout) per hidden layer, then a linear head.

    TorchRL's ``MLP`` takes one ``norm_kwargs`` for every layer, so layers of different widths need
    their own LayerNorm sizes; this builds the same structure explicitly.
    """
    act = _activation(cfg.activation)
    layers: list[nn.Module] = []
    width = in_features
    for h in cfg.hidden:
        layers += [nn.Linear(width, h), nn.LayerNorm(h), act()]
        if cfg.dropout:
            layers.append(nn.Dropout(cfg.dropout))
        width = h
    layers.append(nn.Linear(width, out_features))
    return LayerNormMLP(*layers)


def _action_bounds(action_spec: Bounded) -> tuple[torch.Tensor, torch.Tensor]:
    space = action_spec.space
    return space.low, space.high


def _inputs(first: nn.Module | None) -> list[nn.Module]:
    return [] if first is None else [first]


def make_sac_actor(
    obs_dim: int,
    action_spec: Bounded,
    cfg: NetConfig | None = None,
    input_layer: nn.Module | None = None,
) -> ProbabilisticActor:
    """SAC policy pi(a|s): tanh-squashed Gaussian, log-std bounded by TorchRL's ``NormalParamExtractor``.

    ``input_layer``: a module applied to the observation first (e.g. a
    :class:`~drlr.modules.standardize.Standardize`, ``algo.obs_norm: demo``)."""
    cfg = cfg or NetConfig()
    act_dim = action_spec.shape[-1]
    net = nn.Sequential(
        *_inputs(input_layer), mlp(obs_dim, 2 * act_dim, cfg), NormalParamExtractor()
    )
    low, high = _action_bounds(action_spec)
    return ProbabilisticActor(
        TensorDictModule(net, in_keys=[OBSERVATION_KEY], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": low, "high": high},
    )


class ScaledTanh(nn.Module):
    """Maps the network output to the action box [low, high] with tanh."""

    def __init__(self, low: torch.Tensor, high: torch.Tensor) -> None:
        super().__init__()
        self.register_buffer("center", (high + low) / 2)
        self.register_buffer("half_range", (high - low) / 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.center + self.half_range * torch.tanh(x)


def make_deterministic_actor(
    obs_dim: int,
    action_spec: Bounded,
    cfg: NetConfig | None = None,
    input_layer: nn.Module | None = None,
) -> Actor:
    """Deterministic policy mu(s) in the action box (TD3 actor, BC / TD3+BC reference policy);
    ``input_layer`` as in :func:`make_sac_actor`."""
    cfg = cfg or NetConfig()
    low, high = _action_bounds(action_spec)
    net = nn.Sequential(
        *_inputs(input_layer), mlp(obs_dim, action_spec.shape[-1], cfg), ScaledTanh(low, high)
    )
    return Actor(net, in_keys=[OBSERVATION_KEY], spec=action_spec)


class ObservationFirst(nn.Module):
    """Q's network on (layer(s), a): ``layer`` (a :class:`~drlr.modules.standardize.Standardize`)
    sees the observation only, never the action."""

    def __init__(self, layer: nn.Module, net: nn.Module) -> None:
        super().__init__()
        self.layer, self.net = layer, net

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(self.layer(observation), action)


def make_critic(
    obs_dim: int,
    action_dim: int,
    cfg: NetConfig | None = None,
    input_layer: nn.Module | None = None,
) -> ValueOperator:
    """Q(s, a) -> ``state_action_value`` (shape ``[..., 1]``); ``input_layer`` applied to s first."""
    cfg = cfg or NetConfig()
    net = mlp(obs_dim + action_dim, 1, cfg)
    if input_layer is not None:
        net = ObservationFirst(input_layer, net)
    return ValueOperator(net, in_keys=[OBSERVATION_KEY, "action"])
