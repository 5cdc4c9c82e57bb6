"""One physics substep of the coupled loader-soil plant, as a pure tensor function.

Order within a substep (dt = 0.1 s / substeps):

1. cutting-edge kinematics and depth in the pile; FEE force ``F = k_force * d^2`` along the
   resultant ``e`` (:mod:`drlr.envs.bucket_soil`), gated by the edge's speed into the soil (the
   loader's drive pushes at its commanded speed, stalled or not);
2. true external torque ``tau_e = F J_edge^T e + J_payload^T (0, -m g)`` and its momentum-observer
   estimate ``tau_e_hat' = K_o (tau_e - tau_e_hat)``;
3. admittance correction of the boom reference (P1 only) and the flow-limited position reference;
4. inverse-dynamics torque, clamped to the hydraulic limits; linearly implicit integration of the
   joints with the end stops (:mod:`drlr.envs.bucket_dynamics`);
5. loader advance at its commanded speed, reduced by the torque converter's droop when the soil's
   horizontal resistance approaches the tractive limit.

The substep is pure (state in, state out, no Python branching on tensor values, no host syncs).
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from drlr.envs.bucket_dynamics import LoaderModel
from drlr.envs.bucket_soil import cut_depth


class PlantState(NamedTuple):
    """Per-env plant state (``[N, 2]`` joint vectors, ``[N, 1]`` scalars)."""

    q: torch.Tensor
    qd: torch.Tensor
    q_ref: torch.Tensor
    tau_hat: torch.Tensor
    qf: torch.Tensor
    qfd: torch.Tensor
    x_load: torch.Tensor
    soil_fx: torch.Tensor


class StepInputs(NamedTuple):
    """Quantities held constant over one control step."""

    q_cmd: torch.Tensor  # [N, 2] position references from the action, rad
    tau_d: torch.Tensor  # [N, 1] admittance torque reference, N m
    p1: torch.Tensor  # [N, 1] 1.0 in phase P1, 0.0 in P2&P3
    v_cmd: torch.Tensor  # [N, 1] commanded loader speed (0 in P2&P3), m/s
    ex: torch.Tensor  # [N, 1] soil resultant direction, x
    ez: torch.Tensor  # [N, 1] soil resultant direction, z
    k_force: torch.Tensor  # [N, 1] w * rho * g * N_gamma: F = k_force * d^2, N/m^2
    m_payload: torch.Tensor  # [N, 1] payload mass, kg
    toe: torch.Tensor  # [N, 1] pile toe, world x
    tan_b: torch.Tensor  # [N, 1] pile slope
    cos_b: torch.Tensor  # [N, 1]


def plant_substep(
    m: LoaderModel, s: PlantState, u: StepInputs, dt: float, pile_height: float, two_sided: bool
) -> PlantState:
    """Advance the plant by ``dt`` (see the module docstring for the order of operations)."""
    p = m.p
    sc = (torch.sin(s.q), torch.cos(s.q))
    x, z, jx1, jz1, jx2, jz2 = m.point(sc, p.edge)
    _, depth, _ = cut_depth(
        s.x_load + (p.pivot_x + x), p.pivot_z + z, u.toe, u.tan_b, u.cos_b, pile_height
    )
    force = u.k_force * depth.square()
    a_vec = torch.cat([jx1 * u.ex + jz1 * u.ez, jx2 * u.ex + jz2 * u.ez], -1)  # J^T e
    qd1, qd2 = s.qd[:, :1], s.qd[:, 1:]
    v_into = -((jx1 * qd1 + jx2 * qd2 + u.v_cmd) * u.ex + (jz1 * qd1 + jz2 * qd2) * u.ez)
    sat = (v_into >= p.v_gate).float()
    damp = force * ((v_into > 0).float() - sat) / p.v_gate  # linear zone of the gate: implicit
    f_now = force * sat + damp * v_into.clamp_min(0.0)
    payload = m.payload_torque(sc, u.m_payload)
    tau_hat = s.tau_hat + (p.observer_gain * dt) * (f_now * a_vec + payload - s.tau_hat)
    acc, active = m.admittance_accel(-tau_hat[:, :1], u.tau_d, s.qf, s.qfd, two_sided)
    qfd = (s.qfd + dt * acc) * active.float() * u.p1
    qf = s.qf + dt * qfd
    target = u.q_cmd + torch.cat([qf, torch.zeros_like(qf)], -1)
    target = torch.maximum(torch.minimum(target, m.q_hi), m.q_lo)
    ref_step = torch.maximum(torch.minimum(target - s.q_ref, m.rate_max * dt), -m.rate_max * dt)
    q_ref = s.q_ref + ref_step
    terms = m.terms(s.q, s.qd)
    tau = m.inverse_dynamics(terms, s.q, s.qd, q_ref, ref_step / dt, tau_hat)
    tau_ext = (force * sat - damp * u.v_cmd * u.ex) * a_vec + payload
    qd_new = m.forward_velocity(terms, s.qd, tau, tau_ext, damp, a_vec, dt)
    q, qd = m.clamp_joints(s.q + dt * qd_new, qd_new)
    soil_fx = f_now * u.ex
    droop = ((p.traction_max + soil_fx.clamp_max(0.0)) / (p.traction_droop * p.traction_max)).clamp(
        0.0, 1.0
    )
    x_load = s.x_load + dt * u.v_cmd * droop
    return PlantState(q, qd, q_ref, tau_hat, qf, qfd, x_load, soil_fx)


def plant_advance(
    m: LoaderModel,
    s: PlantState,
    u: StepInputs,
    dt: float,
    substeps: int,
    pile_height: float,
    two_sided: bool,
) -> PlantState:
    """Run ``substeps`` substeps of ``dt`` (one control step)."""
    for _ in range(substeps):
        s = plant_substep(m, s, u, dt, pile_height, two_sided)
    return s
