"""Physics and control laws of the bucket-loading task, checked with numbers (no env loop)."""

from __future__ import annotations

import math

import pytest
import torch

from drlr.envs.bucket_dynamics import LoaderModel, LoaderParams
from drlr.envs.bucket_soil import (
    GRAVITY,
    cut_depth,
    fee_magnitude,
    hold_fraction,
    n_gamma,
    swept_fill,
)

P = LoaderParams()
M = LoaderModel(P)
POSES = torch.tensor([[P.boom_min, 0.0], [-0.2, -0.5], [0.3, 0.4], [P.boom_max, -1.0]])


def _potential(q: torch.Tensor) -> torch.Tensor:
    """Gravity potential of the boom and the empty bucket (independent of LoaderModel.gravity)."""
    z_boom = P.boom_com * torch.sin(q[..., 0])
    z_bucket = M.point((torch.sin(q), torch.cos(q)), P.bucket_com)[1][..., 0]
    return GRAVITY * (P.boom_mass * z_boom + P.bucket_mass * z_bucket)


def test_gravity_is_the_gradient_of_the_potential():
    q = POSES.double().requires_grad_(True)
    (grad,) = torch.autograd.grad(_potential(q).sum(), q)
    torch.testing.assert_close(M.gravity(q.detach()), grad, rtol=1e-9, atol=1e-6)


def test_joint_at_rest_needs_the_gravity_torque():
    q, zero = POSES, torch.zeros_like(POSES)
    terms = M.terms(q, zero)
    tau = M.inverse_dynamics(terms, q, zero, q, zero, zero)
    torch.testing.assert_close(tau, M.gravity(q))
    # boom lowered, level bucket: 85 kN m holds the boom, the bucket needs -9.7 kN m (curl side)
    boom = (
        GRAVITY * (P.boom_mass * P.boom_com + P.bucket_mass * P.boom_length) * math.cos(P.boom_min)
    )
    assert tau[0, 0].item() == pytest.approx(boom, rel=1e-5) and boom == pytest.approx(
        85.0e3, rel=0.01
    )
    assert tau[0, 1].item() == pytest.approx(-GRAVITY * P.bucket_mass * P.bucket_com[0], rel=1e-6)
    held = M.forward_velocity(terms, zero, tau, zero, zero[:, :1], zero, dt=0.05)
    assert held.abs().max().item() < 1e-6


def test_unpowered_joint_falls_by_the_implicit_euler_step():
    q, zero, dt = POSES[:1], torch.zeros(1, 2), 0.05
    terms = M.terms(q, zero)
    qd = M.forward_velocity(terms, zero, zero, zero, zero[:, :1], zero, dt=dt)
    b = torch.tensor([[terms.m11, terms.m12.item()], [terms.m12.item(), terms.m22]])
    b += dt * torch.diag(terms.dfriction[0])
    expected = torch.linalg.solve(b, -dt * terms.gravity[0])
    torch.testing.assert_close(qd[0], expected, rtol=1e-4, atol=1e-7)
    assert qd[0, 0] < 0  # the boom drops


def test_inverse_dynamics_clamps_to_the_hydraulic_limits():
    q, zero = POSES, torch.zeros_like(POSES)
    tau = M.inverse_dynamics(M.terms(q, zero), q, zero, q + 10.0, zero, zero)
    torch.testing.assert_close(tau.abs(), M.torque_max.expand_as(tau))


@pytest.mark.parametrize("two_sided", [False, True])
def test_admittance_saturated_branch_follows_its_equation(two_sided):
    tau_load = torch.tensor([[P.tau_sat + 50e3]])
    qf, qfd, tau_d = torch.tensor([[0.01]]), torch.tensor([[0.02]]), torch.tensor([[1e6]])
    acc, active = M.admittance_accel(tau_load, tau_d, qf, qfd, two_sided=two_sided)
    expected = (50e3 - P.adm_kd * 0.02 - P.adm_kp * 0.01) / P.adm_md  # = 0.0234 rad/s^2
    assert acc.item() == pytest.approx(expected, rel=1e-5)
    assert expected == pytest.approx(0.02344, rel=1e-4) and active.item()


def test_one_sided_admittance_is_zero_below_tau_sat():
    tau_load = torch.linspace(-P.tau_sat, P.tau_sat, 7).unsqueeze(-1)
    qf, qfd = torch.full_like(tau_load, 0.05), torch.full_like(tau_load, -0.1)
    acc, active = M.admittance_accel(tau_load, tau_load * 0 + 5e5, qf, qfd, two_sided=False)
    assert torch.equal(acc, torch.zeros_like(acc)) and not active.any()


def test_two_sided_admittance_tracks_tau_d_below_tau_sat():
    tau_load, tau_d = torch.tensor([[100e3]]), torch.tensor([[60e3]])
    qf, qfd = torch.tensor([[0.0]]), torch.tensor([[0.0]])
    acc, _ = M.admittance_accel(tau_load, tau_d, qf, qfd, two_sided=True)
    assert acc.item() == pytest.approx(40e3 / P.adm_md, rel=1e-6)  # load above tau_d: raise


def test_admittance_correction_settles_at_the_torque_excess_over_k_p():
    excess, dt = 100e3, 0.01
    tau_load = torch.tensor([[P.tau_sat + excess]])
    qf, qfd = torch.zeros(1, 1), torch.zeros(1, 1)
    for _ in range(1500):  # 15 s, critically damped at 1.4 rad/s
        acc, _ = M.admittance_accel(tau_load, tau_load, qf, qfd, two_sided=False)
        qfd = qfd + dt * acc
        qf = qf + dt * qfd
    assert qf.item() == pytest.approx(excess / P.adm_kp, rel=0.01)  # 0.1 rad


def test_n_gamma_reduces_to_rankine_passive_for_a_smooth_wall():
    phi = torch.tensor([math.radians(30.0), math.radians(40.0)])
    ng = n_gamma(torch.full_like(phi, math.pi / 2), phi, torch.zeros_like(phi), n_rho=2000)
    rankine = torch.tan(math.pi / 4 + phi / 2) ** 2 / 2  # 1.5 and 2.30
    torch.testing.assert_close(ng, rankine, rtol=1e-3, atol=0)
    coarse = n_gamma(torch.full_like(phi, math.pi / 2), phi, torch.zeros_like(phi))
    torch.testing.assert_close(coarse, rankine, rtol=0.01, atol=0)


def test_no_soil_force_outside_the_pile():
    toe, tan_b, cos_b = torch.tensor([5.0]), torch.tensor([1.0]), torch.tensor([math.sqrt(0.5)])
    x = torch.tensor([4.0, 5.5, 6.0, 6.0, 7.0])
    z = torch.tensor([0.0, 0.6, 1.5, 0.5, 1.0])  # before the toe, above the face x2, inside x2
    d_vert, d_norm, _ = cut_depth(x, z, toe, tan_b, cos_b, height=3.0)
    force = fee_magnitude(d_norm, torch.tensor(1700.0), 3.0, torch.tensor(2.0))
    assert torch.equal(force[:3], torch.zeros(3))
    torch.testing.assert_close(d_vert[3:], torch.tensor([0.5, 1.0]))
    torch.testing.assert_close(d_norm[3:], torch.tensor([0.5, 1.0]) * math.sqrt(0.5))  # normal
    assert force[4].item() == pytest.approx(4 * force[3].item(), rel=1e-5)  # F ~ d^2
    assert force[4].item() == pytest.approx(3.0 * 1700 * GRAVITY * 0.5 * 2.0, rel=1e-5)  # 50 kN


def test_swept_fill_is_capped_at_capacity():
    v = torch.tensor([0.0, 3.0, 3.4])
    out = swept_fill(v, torch.tensor([1.0, 1.0, -0.5]), torch.tensor([0.5, 2.0, 1.0]), 3.0, 3.5)
    torch.testing.assert_close(out, torch.tensor([1.5, 3.5, 3.4]))


def test_hold_fraction_from_level_to_racked_back():
    out = hold_fraction(torch.tensor([-0.3, 0.0, 0.35, 0.7, 1.0]), flat_hold=0.6, rack_pitch=0.7)
    torch.testing.assert_close(out, torch.tensor([0.6, 0.6, 0.8, 1.0, 1.0]))
