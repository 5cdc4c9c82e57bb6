"""Rewards of the bucket-loading task (paper, section "DRLR implementation").

Pure tensor functions of the final-state quantities, so that the reward formula can be checked on
hand-built states: :func:`sparse_reward` (the paper's), :func:`dense_shaping` (potential-based
shaping added by ``reward: dense``), :func:`fill_reward_from_torque` (``R_f`` from the estimated
payload torque) and :func:`end_reward` (``R_e`` from the joint-space distance to the end pose).
"""

from __future__ import annotations

import torch

from drlr.envs.bucket_soil import GRAVITY

DENSE_SCALE = 10.0  # weight of the potential difference in the dense reward


def sparse_reward(
    r_fill: torch.Tensor,
    r_end: torch.Tensor,
    t: torch.Tensor,
    horizon: int,
    window: int,
    fail_cost: float = 10.0,
) -> torch.Tensor:
    """The paper's sparse reward (section "DRLR implementation"), with its failure cost a parameter.

    ``r_t = R_f + R_e`` on each of the final ``window`` steps (``t > horizon - window``, ``t`` the
    number of steps taken), replaced by ``-fail_cost`` at the final step when the episode fails
    (``R_f < 0.5`` or ``R_e < 0.5``: below half their maximum of 1), ``0`` otherwise. The paper's
    cost is 10; the env's default is ``window``, which takes back all the ``R_e`` a failed
    episode collected (docs/envs/bucket_loading.md). Holding a full bucket at the end pose earns
    up to ``2 * window`` (100, the scale of the paper's returns).
    """
    r = torch.where(t > horizon - window, r_fill + r_end, torch.zeros_like(r_fill))
    return torch.where((t >= horizon) & failed(r_fill, r_end), torch.full_like(r, -fail_cost), r)


def failed(r_fill: torch.Tensor, r_end: torch.Tensor) -> torch.Tensor:
    """The paper's failure condition: ``R_f < 0.5`` or ``R_e < 0.5``."""
    return (r_fill < 0.5) | (r_end < 0.5)


def dense_shaping(potential: torch.Tensor, potential_prev: torch.Tensor) -> torch.Tensor:
    """Potential-based shaping (Ng et al. 1999) added to the sparse reward by ``reward: dense``.

    ``Phi = fill_rate + R_e``; shaping ``DENSE_SCALE * (Phi_t - Phi_{t-1})`` keeps the optimal
    policy of the sparse task.
    """
    return DENSE_SCALE * (potential - potential_prev)


def fill_reward_from_torque(
    tau_load: torch.Tensor,
    density: torch.Tensor,
    q1: torch.Tensor,
    boom_length: float,
    capacity: float,
) -> torch.Tensor:
    """``R_f = V / V_max`` with ``V = tau_e / (rho g l1 cos q1)``, clipped to [0, 1].

    The paper's ``V = tau_e / (rho g l1)`` holds for a horizontal boom; with absolute joint angles
    the payload's lever about the boom pivot is exactly ``l1 cos q1``.
    """
    v = tau_load / (density * GRAVITY * boom_length * torch.cos(q1))
    return (v / capacity).clamp(0.0, 1.0)


def end_reward(
    q: torch.Tensor, q_end: torch.Tensor, d_max: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``R_e = 1 - d / d_max`` with ``d`` the joint-space distance to the end pose; returns (R_e, d)."""
    d = (q - q_end).norm(dim=-1, keepdim=True)
    return 1.0 - d / d_max, d
