"""Soil model of the bucket-loading task: a planar pile and the Fundamental Earthmoving Equation.

The paper's simulator (IsaacGym particles) is not public; drlr replaces the particles by the
Fundamental Earthmoving Equation (FEE; Reece 1964, McKyes 1985 "Soil Cutting and Tillage", ch. 4),
the low-cost soil model of the excavation literature (Salas et al. 2024, LHD loading with DRL;
Abdolmohammadi et al. 2025 report the FEE within 10-15 % of high-fidelity wheel-loader simulation).

Geometry (side view, x forward from the loader, z up, ground at z = 0): the pile rises from its toe
``toe`` at slope ``beta`` up to a flat top at height ``height``. All functions are pure, batched
tensor functions (leading batch dims, trailing singleton feature dim) with no Python loops over envs.

Force on the cutting edge (McKyes 1985, eqs. 4.7-4.10, cohesionless soil: c = c_a = 0, no surcharge)::

    F = w * gamma * g * d^2 * N_gamma(alpha, phi, delta)
    N_gamma = min_rho (cot alpha + cot rho) * sin(rho + phi) / (2 * sin(alpha + delta + rho + phi))

with ``d`` the cut depth normal to the pile face, ``alpha`` the rake angle of the bucket's mouth
from the horizontal (90 deg for a level bucket, laid back by curling), ``rho`` the failure-plane angle (minimised, the passive-failure
condition), ``phi`` the internal friction angle and ``delta = atan(mu)`` the soil-tool friction
angle. The resultant acts at ``delta`` to the blade normal (:func:`resultant_direction`). The passive failure is only mobilised while
the edge moves against that force, so the force is gated by the edge's speed into the soil
(linear below ``v_gate``, full above); the gate's linear part is integrated implicitly by
:mod:`drlr.envs.bucket_dynamics`.
"""

from __future__ import annotations

import math

import torch

GRAVITY = 9.81  # m/s^2
N_RHO = 16  # failure-plane angles tried when minimising N_gamma (resolution < 1 % of the minimum)


def n_gamma(
    alpha: torch.Tensor, phi: torch.Tensor, delta: torch.Tensor, n_rho: int = N_RHO
) -> torch.Tensor:
    """FEE weight factor N_gamma (McKyes 1985 eq. 4.8), minimised over the failure angle rho.

    Angles in radians, broadcastable, ``alpha + delta + phi < pi``. Returns the same shape. For a
    smooth vertical wall (alpha = pi/2, delta = 0) it reduces to Rankine's passive coefficient
    ``tan^2(pi/4 + phi/2) / 2``.
    """
    rho_max = (math.pi - 0.02) - (alpha + delta + phi)  # keeps sin(alpha + delta + rho + phi) > 0
    frac = (torch.arange(n_rho, device=alpha.device, dtype=alpha.dtype) + 0.5) / n_rho
    rho = rho_max.unsqueeze(-1) * frac  # [..., n_rho]
    a, p, s = alpha.unsqueeze(-1), phi.unsqueeze(-1), (alpha + delta + phi).unsqueeze(-1)
    val = (
        (1.0 / torch.tan(a) + 1.0 / torch.tan(rho)) * torch.sin(rho + p) / (2 * torch.sin(s + rho))
    )
    return val.amin(-1)


def pile_height(
    x: torch.Tensor, toe: torch.Tensor, tan_beta: torch.Tensor, height: float
) -> torch.Tensor:
    """Surface height of the pile above ground at horizontal position ``x`` (0 before the toe)."""
    return ((x - toe) * tan_beta).clamp(0.0, height)


def cut_depth(
    x: torch.Tensor,
    z: torch.Tensor,
    toe: torch.Tensor,
    tan_beta: torch.Tensor,
    cos_beta: torch.Tensor,
    height: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Depth of the point (x, z) in the pile.

    Returns ``(d_vertical, d_normal, on_face)``: the depth below the surface (<= 0 outside), the
    depth normal to the local surface (the FEE cut depth: ``d_vertical * cos(beta)`` under the face,
    ``d_vertical`` under the flat top), and a bool mask telling which of the two surfaces is above.
    """
    h = pile_height(x, toe, tan_beta, height)
    d_vert = h - z
    on_face = h < height
    d_norm = torch.where(on_face, d_vert * cos_beta, d_vert).clamp_min(0.0)
    return d_vert, d_norm, on_face


def fee_magnitude(
    depth: torch.Tensor, rho_soil: torch.Tensor, width: float, ngamma: torch.Tensor
) -> torch.Tensor:
    """FEE force magnitude ``w * gamma * g * d^2 * N_gamma`` in N (McKyes eq. 4.7, c = q = 0)."""
    return width * rho_soil * GRAVITY * depth.square() * ngamma


def resultant_direction(
    pitch: torch.Tensor, delta: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """World (x, z) unit vector of the soil force on the bucket, at ``delta`` to the blade normal.

    The blade is the bucket's mouth (the material already in the bucket forms the cutting face,
    as in bucket-filling models built on the FEE), whose normal is the floor direction
    ``(cos pitch, sin pitch)``. The soil wedge slides up the face, so its friction tilts the
    resultant upwards: ``e = -(cos(pitch - delta), sin(pitch - delta))``; for a level bucket
    ``(-cos delta, sin delta)``.
    """
    return -torch.cos(pitch - delta), -torch.sin(pitch - delta)


def swept_fill(
    volume: torch.Tensor,
    d_vert: torch.Tensor,
    dx_edge: torch.Tensor,
    width: float,
    capacity: float,
) -> torch.Tensor:
    """Bucket volume after the edge moved ``dx_edge`` forward at depth ``d_vert`` below the surface.

    The material above the edge's path enters the bucket: ``dV = w * max(d, 0) * max(dx, 0)``
    (the area swept by the cutting edge inside the pile, times the bucket width), capped at the
    heaped capacity (SAE J742).
    """
    gain = width * d_vert.clamp_min(0.0) * dx_edge.clamp_min(0.0)
    return (volume + gain).clamp_max(capacity)


def hold_fraction(pitch: torch.Tensor, flat_hold: float, rack_pitch: float) -> torch.Tensor:
    """Fraction of the heaped capacity a bucket out of the pile holds at floor pitch ``pitch``.

    A level bucket (pitch 0) keeps ``flat_hold`` of its heaped load (the heap above the strike-off
    plane slides off), a bucket racked back to ``rack_pitch`` keeps all of it (SAE J742 rates
    heaped capacity racked back); linear in between.
    """
    return (flat_hold + (1.0 - flat_hold) * pitch / rack_pitch).clamp(flat_hold, 1.0)
