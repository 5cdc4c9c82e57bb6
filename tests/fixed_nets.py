"""Tiny networks with fixed weights, so that loss targets and selections can be computed by hand."""

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import ValueOperator

from drlr.config.loss_options import LossOptions

# Q_k(s, a) = u_k . s + v_k a + b_k, two heads (the loss tests' twin critics)
HEADS = [([1.0, 0.0], 1.0, 0.0), ([0.0, 1.0], -1.0, 0.5)]


class CatLinear(nn.Linear):
    """A linear Q network on cat([observation, action])."""

    def forward(self, obs, action):
        return super().forward(torch.cat([obs, action], -1))


class Const(nn.Module):
    """An action that is a constant (a buffer, so it ships with the module)."""

    def __init__(self, value: float) -> None:
        super().__init__()
        self.register_buffer("value", torch.tensor([value]))

    def forward(self, obs):
        return self.value.expand(*obs.shape[:-1], 1)


def const_policy(value: float) -> TensorDictModule:
    return TensorDictModule(Const(value), in_keys=["observation"], out_keys=["action"])


def critic(u, v, b) -> ValueOperator:
    """Q(s, a) = u . s + v a + b for 2-dim states and 1-dim actions."""
    lin = CatLinear(3, 1)
    with torch.no_grad():
        lin.weight.copy_(torch.tensor([[*u, v]]))
        lin.bias.fill_(b)
    return ValueOperator(lin, in_keys=["observation", "action"])


def q_by_hand(s, a, heads=HEADS):
    """min_k (u_k . s + v_k a + b_k) for s [B, 2], a [B, 1] -> [B]."""
    qs = [s @ torch.tensor(u) + v * a[:, 0] + b for u, v, b in heads]
    return torch.stack(qs).min(0)[0]


def batch():
    """4 online rows (row 0 terminated, row 1 truncated) + 2 demo rows."""
    nxt = torch.tensor([[0.0, 1.0], [1.0, -1.0], [2.0, 0.5], [-1.0, 0.0], [3.0, 3.0], [2.0, 4.0]])
    n = nxt.shape[0]
    return TensorDict(
        {
            "observation": torch.linspace(-1, 1, 2 * n).reshape(n, 2),
            "action": torch.linspace(-0.5, 0.5, n).reshape(n, 1),
            "is_demo": torch.tensor([[False]] * 4 + [[True]] * 2),
            "next": {
                "observation": nxt,
                "reward": torch.arange(n, dtype=torch.float32).reshape(n, 1),
                "done": torch.tensor([[True], [True], [False], [False], [False], [False]]),
                "terminated": torch.tensor([[True], [False], [False], [False], [False], [False]]),
                "truncated": torch.tensor([[False], [True], [False], [False], [False], [False]]),
            },
        },
        [n],
    )


def with_options(kwargs: dict) -> dict:
    """A loss's keywords with the :class:`LossOptions` fields among them moved into ``options=``."""
    options = {k: kwargs.pop(k) for k in list(kwargs) if k in LossOptions.names()}
    return {**kwargs, "options": LossOptions(**options)}
