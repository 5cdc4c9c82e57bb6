"""Evaluate a critic ensemble with batched matrix products instead of ``torch.vmap``.

TorchRL's losses keep the N critics of an ensemble as one set of stacked parameters (``[N, ...]``
per tensor) and evaluate them with ``vmap`` over ``to_module`` parameter swaps. For the small MLPs
of this field that costs more than the matrix work itself on a CPU (about 1.4 ms against 0.5 ms
for a twin 256-256 critic on 128 rows). :class:`StackedCritic` reads the layer structure of a
critic built from ``nn.Linear``, ``nn.LayerNorm`` and parameter-free activations (TorchRL's
``MLP``, :func:`drlr.modules.nets.make_critic`) once, and evaluates all members at once with
``torch.baddbmm`` on the stacked parameters: the same function, the same parameters (gradients
reach them as before), no parameter swaps. Critics of any other structure (dropout, custom
modules) are not supported and keep the ``vmap`` path (:func:`stacked_critic` returns None).

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from drlr.modules.nets import make_critic
    >>> critic = make_critic(3, 2)
    >>> params = TensorDict.from_modules(critic, make_critic(3, 2), as_module=True)
    >>> q = stacked_critic(critic)(params, torch.randn(5, 3), torch.randn(5, 2))
    >>> q.shape
    torch.Size([2, 5])
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn

_PARAMETER_FREE = (nn.ReLU, nn.Tanh, nn.ELU, nn.GELU, nn.SiLU, nn.LeakyReLU, nn.Identity)
_NO_PLAN = "_drlr_no_stacked_plan"


class StackedCritic:
    """All members of a critic ensemble in one pass (see the module docstring).

    Call it as ``stacked(params, observation, action)`` with ``params`` the stacked parameters
    (``[N, ...]``, e.g. ``loss.qvalue_network_params``) and inputs ``[B, d]`` shared by every member
    or ``[N, B, d]`` per member; it returns ``[N, B]``.
    """

    def __init__(self, layers: list[tuple[str, tuple[str, ...], Callable | float]], out_key):
        self.layers, self.out_key = layers, out_key

    def __call__(
        self, params: TensorDictBase, observation: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        n = params.batch_size[0]
        x = torch.cat([observation, action], -1)
        if x.ndim == 2:
            x = x.expand(n, *x.shape)
        return run_stacked_layers(self.layers, params, x).squeeze(-1)

    def as_vmap(self, td_batched: bool) -> Callable[[TensorDictBase, TensorDictBase], TensorDict]:
        """A drop-in for TorchRL's ``_vmap_*`` critic functions (``in_dims`` (None, 0) or (0, 0)).

        The result holds ``state_action_value`` ``[N, B, 1]``, the only entry the losses read.
        """

        def call(td: TensorDictBase, params: TensorDictBase) -> TensorDict:
            q = self(params, td.get("observation"), td.get("action")).unsqueeze(-1)
            return TensorDict._new_unsafe({self.out_key: q}, q.shape[:-1])

        return call


def _chains(module: nn.Module) -> bool:
    """Whether ``module`` applies its children in order to one input (``nn.Sequential``, TorchRL's
    ``MLP``, drlr's LayerNorm MLP: the last two only concatenate several inputs first)."""
    from torchrl.modules import MLP

    from drlr.modules.nets import LayerNormMLP

    plain = isinstance(module, nn.Sequential) and type(module).forward is nn.Sequential.forward
    return plain or isinstance(module, (MLP, LayerNormMLP))


def run_stacked_layers(layers: list, params: TensorDictBase, x: torch.Tensor) -> torch.Tensor:
    """``x`` ``[N, B, d]`` through the planned ``layers`` of N members at once (``params`` ``[N]``).

    Kinds: ``linear`` (``baddbmm``), ``layer_norm`` (normalise, then the members' affine),
    ``act`` (a parameter-free module), ``affine`` (``(x - shift) / scale`` or ``shift + scale *
    f(x)`` from a member's buffers, see :func:`plan_layers`' ``extra_kinds``).
    """
    for kind, prefix, extra in layers:
        if kind == "linear":
            weight, bias = params.get((*prefix, "weight")), params.get((*prefix, "bias"))
            x = torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))
        elif kind == "layer_norm":
            weight, bias = params.get((*prefix, "weight")), params.get((*prefix, "bias"))
            x = torch.nn.functional.layer_norm(x, x.shape[-1:], eps=extra)
            x = torch.addcmul(bias.unsqueeze(1), x, weight.unsqueeze(1))
        elif kind == "act":
            x = extra(x)
        else:
            x = extra(x, *(params.get((*prefix, name)).unsqueeze(1) for name in kind[1]))
    return x


def plan_layers(
    module: nn.Module, prefix: tuple[str, ...], extra_kinds: dict | None = None
) -> list | None:
    """The layers of a sequence of ``nn.Linear``, ``nn.LayerNorm`` and parameter-free activations
    (nested ``nn.Sequential`` flattened), or None when another module is in it.

    ``extra_kinds`` maps a module class to ``(buffer names, fn)``: the layer computes
    ``fn(x, *buffers)`` with each member's buffers (e.g. an input standardisation).
    """
    extra_kinds = extra_kinds or {}
    layers: list = []
    for name, layer in module.named_children():
        key = (*prefix, name)
        if type(layer) in extra_kinds:
            names, fn = extra_kinds[type(layer)]
            layers.append((("affine", tuple(names)), key, fn))
        elif isinstance(layer, nn.Linear) and layer.bias is not None:
            layers.append(("linear", key, None))
        elif (
            isinstance(layer, nn.LayerNorm) and layer.elementwise_affine and layer.bias is not None
        ):
            layers.append(("layer_norm", key, layer.eps))
        elif isinstance(layer, _PARAMETER_FREE):
            layers.append(("act", key, layer))
        elif _chains(layer):
            inner = plan_layers(layer, key, extra_kinds)
            if inner is None:
                return None
            layers += inner
        else:
            return None
    return layers


def stacked_critic(critic: TensorDictModuleBase) -> StackedCritic | None:
    """The :class:`StackedCritic` of a Q(s, a) module, or None when its structure is not supported.

    Supported: a TensorDictModule (e.g. TorchRL's ``ValueOperator``) reading ``(observation,
    action)`` and writing one entry, whose ``module`` is a sequence of ``nn.Linear``,
    ``nn.LayerNorm`` and parameter-free activations that concatenates its inputs (TorchRL's
    ``MLP``, drlr's LayerNorm MLP). The result is cached on the module.
    """
    cached = critic.__dict__.get("_drlr_stacked")
    if cached is not None or critic.__dict__.get(_NO_PLAN):
        return cached
    module = getattr(critic, "module", None)
    layers = None
    ok_keys = list(getattr(critic, "in_keys", ())) == ["observation", "action"]
    if ok_keys and isinstance(module, nn.Sequential) and len(critic.out_keys) == 1:
        layers = plan_layers(module, ("module",))
    if not layers or layers[-1][0] != "linear":
        critic.__dict__[_NO_PLAN] = True
        return None
    stacked = StackedCritic(layers, critic.out_keys[0])
    critic.__dict__["_drlr_stacked"] = stacked
    return stacked
