"""Boom and bucket dynamics of a ~20 t wheel loader, and its two controllers (paper, Appendix).

Joint coordinates are the paper's IMU angles, both absolute inclinations in radians:
``q1`` the boom angle above horizontal (up positive), ``q2`` the bucket attitude (positive tilts
the cutting edge down, i.e. dumps; negative racks the bucket back, i.e. curls; the bucket floor's
pitch is ``-q2``). Bucket points are given in the bucket frame (x forward along the floor, z up,
origin at the bucket pin). A parallel (Z-bar) linkage makes the bucket cylinder act on the absolute
bucket angle, so both actuators are modelled as generalised torques on (q1, q2).

Equations (paper, Appendix "Admittance controller", eqs. dynamics-d / dynamics-n)::

    M(q) q'' + C(q, q') q' + tau_f(q') + g(q) = tau + tau_e

``M, C, g`` are the exact two-link Euler-Lagrange terms of the boom and the empty bucket (the
payload is an external load, as in the paper where ``V = tau_e / (rho g l1)``: its weight enters
``tau_e``, its inertia is neglected); ``tau_f = F_c tanh(q'/eps) + b q'`` is Coulomb plus viscous
friction (the paper's model of hydraulic dead zones). ``tau_e`` is the soil force at the cutting
edge and the payload weight mapped through the Jacobians; the controllers see its estimate from a
momentum observer (first-order, gain ``observer_gain``; the paper uses a sliding-mode MOB).

Controllers (paper, section "DRLR implementation"): phase P1 tracks the position references
through the admittance law, P2+P3 track them with the inverse-dynamics (computed-torque) law
``tau = M (Kp e + Kd e') + C q' + g + tau_f - tau_e_hat`` clamped to the hydraulic torque limits.
See :meth:`LoaderModel.admittance_accel` for the one-sided and two-sided admittance forms.

Every constant of :class:`LoaderParams` states its source. Magnitudes follow the 20 t class of
wheel loaders (Volvo L120H, Cat 950M, Komatsu WA380 spec sheets: operating weight 18-20 t, bucket
3-4 m^3, breakout force 100-200 kN, hinge-pin height about 4 m, hydraulic raise time 5-6 s,
dump time about 1.5 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import torch

from drlr.envs.bucket_soil import GRAVITY


@dataclass(frozen=True)
class LoaderParams:
    """Physical constants of the loader arm (SI units). Sources in the comments."""

    # Geometry: boom pivot about 2 m above ground and 1.6 m ahead of the loader reference point,
    # boom 3 m pivot-to-pin: hinge-pin height 2 + 3 sin(0.6) = 3.7 m at full lift (spec sheets of
    # the 20 t class: 3.9-4.2 m).
    pivot_x: float = 1.6
    pivot_z: float = 2.0
    boom_length: float = 3.0
    # Boom plus linkage mass about 3 t, centre of mass mid-length, slender-rod inertia m l^2 / 12.
    boom_mass: float = 3000.0
    boom_com: float = 1.5
    # General-purpose bucket for a 20 t loader: about 1.8 t, 3.0 m wide, 3.5 m^3 heaped (SAE J742).
    bucket_mass: float = 1800.0
    bucket_inertia: float = 450.0  # about m r^2 with r = 0.5 m, kg m^2
    bucket_com: tuple[float, float] = (0.55, -0.15)  # bucket frame, m
    bucket_width: float = 3.0
    capacity: float = 3.5
    # Bucket profile in the bucket frame (m): cutting edge, heel, top of the back plate; the pin
    # sits 0.55 m above the floor, the floor is 1.35 m long (a 3.5 m^3 bucket's cross-section of
    # about 1.2 m^2 times its width). The payload's centroid is fixed in the bucket frame.
    edge: tuple[float, float] = (1.35, -0.55)
    heel: tuple[float, float] = (0.1, -0.55)
    back_top: tuple[float, float] = (0.05, 0.65)
    payload_centroid: tuple[float, float] = (0.6, -0.2)
    # Hydraulic capacity as generalised torques (N m): the boom lifts a full stone bucket
    # (3.5 m^3 x 2700 kg/m^3 ~ 9.5 t at 3 m ~ 280 kN m) plus arm weight (~210 kN m) with margin;
    # the bucket curl gives a breakout force of about 150 kN at the 1.35 m edge lever.
    torque_max: tuple[float, float] = (700e3, 250e3)
    # Friction (hydraulic dead zones modelled as friction, paper Appendix): Coulomb and viscous.
    coulomb: tuple[float, float] = (20e3, 8e3)
    viscous: tuple[float, float] = (50e3, 20e3)
    friction_eps: float = 0.01  # rad/s, tanh smoothing of the Coulomb term
    # Flow limits of the position references: raise 1.1 rad in about 4 s, curl at 0.6 rad/s
    # (spec sheets: raise time 5-6 s over the full lift, dump time ~1.5 s).
    rate_max: tuple[float, float] = (0.27, 0.6)
    # Computed-torque gains: critically damped, 12 rad/s closed-loop bandwidth (stiff enough that
    # the observer's lag on a 50 kN m load step moves the bucket by < 0.1 rad).
    kp: float = 144.0
    kd: float = 24.0
    # Momentum observer bandwidth (1/s): the estimate lags the true external torque by ~0.04 s.
    observer_gain: float = 25.0
    # Admittance law (paper eq. "mechanical admittance"): M_d qf'' + K_D qf' + K_P qf = torque error.
    # 100 kN m over the saturation torque raises the boom reference by 0.1 rad (K_P), critically
    # damped (K_D = 2 sqrt(K_P M_d)) at sqrt(K_P / M_d) = 1.4 rad/s. tau_sat is set on the load torque scale of this machine (the paper's
    # 800 N m is on its own machine's scale and units; not transferable).
    adm_md: float = 5e5
    adm_kd: float = 1.414e6
    adm_kp: float = 1e6
    tau_sat: float = 180e3
    # Joint ranges (rad): boom end stop with the level bucket resting on the ground, full lift
    # 0.6 rad; bucket from racked back 57 deg (-1.0) to tilted 34 deg forward (0.6).
    boom_max: float = 0.6
    bucket_range: tuple[float, float] = (-1.0, 0.6)
    # Tractive force: 20 t x 9.81 x 0.75 traction coefficient ~ 150 kN; the torque converter holds
    # the commanded speed up to 70 % of it and stalls at 100 %.
    traction_max: float = 150e3
    traction_droop: float = 0.3
    # Speed below which the soil's passive resistance is only partly mobilised (m/s).
    v_gate: float = 0.05

    @property
    def boom_min(self) -> float:
        """Boom end stop: the level bucket's cutting edge at ground height."""
        return math.asin((-self.edge[1] - self.pivot_z) / self.boom_length)


class Terms(NamedTuple):
    """Dynamics terms at one state: mass matrix entries, ``C q'``, ``g``, friction and its slope."""

    m11: float
    m12: torch.Tensor
    m22: float
    coriolis: torch.Tensor
    gravity: torch.Tensor
    friction: torch.Tensor
    dfriction: torch.Tensor


def _pair(x: tuple[float, float], like: torch.Tensor) -> torch.Tensor:
    return torch.tensor(x, dtype=like.dtype, device=like.device)


class LoaderModel:
    """Batched kinematics, dynamics and control laws of the loader arm (no state of its own).

    Tensors are ``[..., 2]`` for joint vectors and ``[..., 1]`` for scalars.
    """

    def __init__(self, params: LoaderParams, device: torch.device | str = "cpu") -> None:
        self.p = params
        z = torch.zeros((), device=device)
        p = params
        # I1 + m1 lc1^2 with the slender-rod inertia I1 = m1 l1^2 / 12 about the centre of mass
        self.m11 = p.boom_mass * (p.boom_length**2 / 12.0 + p.boom_com**2)
        self.bx, self.bz = p.bucket_com
        self.m11_total = self.m11 + p.bucket_mass * p.boom_length**2
        self.m22 = p.bucket_inertia + p.bucket_mass * (self.bx**2 + self.bz**2)
        self.g1_coef = GRAVITY * (p.boom_mass * p.boom_com + p.bucket_mass * p.boom_length)
        self.torque_max = _pair(p.torque_max, z)
        self.coulomb = _pair(p.coulomb, z)
        self.viscous = _pair(p.viscous, z)
        self.rate_max = _pair(p.rate_max, z)
        self.q_lo = _pair((p.boom_min, p.bucket_range[0]), z)
        self.q_hi = _pair((p.boom_max, p.bucket_range[1]), z)

    # ---------------------------------------------------------------- kinematics
    def point(
        self, sc: tuple[torch.Tensor, torch.Tensor], b: tuple[float, float]
    ) -> tuple[torch.Tensor, ...]:
        """Position of bucket point ``b`` relative to the boom pivot, and its Jacobian.

        ``sc = (sin q, cos q)``. Returns ``(x, z, jx1, jz1, jx2, jz2)``, each ``[..., 1]``, with
        ``j*i = d(x, z) / d q_i``.
        """
        l1, (bx, bz) = self.p.boom_length, b
        s, c = sc
        s1, s2, c1, c2 = s[..., :1], s[..., 1:], c[..., :1], c[..., 1:]
        x = l1 * c1 + bx * c2 + bz * s2
        z = l1 * s1 - bx * s2 + bz * c2
        return x, z, -l1 * s1, l1 * c1, bz * c2 - bx * s2, -bx * c2 - bz * s2

    # ---------------------------------------------------------------- dynamics terms
    def terms(self, q: torch.Tensor, qd: torch.Tensor) -> Terms:
        """All configuration- and velocity-dependent terms of the dynamics at ``(q, q')``.

        ``M12 = -m2 l1 (bx cos s + bz sin s)`` depends on ``s = q1 + q2`` only, so
        ``C(q, q') q' = dM12/ds [q2'^2, q1'^2]``; ``M11, M22`` are constant.
        """
        l1, m2 = self.p.boom_length, self.p.bucket_mass
        s = q[..., :1] + q[..., 1:]
        cs, ss = torch.cos(s), torch.sin(s)
        m12 = -m2 * l1 * (self.bx * cs + self.bz * ss)
        dm12 = -m2 * l1 * (self.bz * cs - self.bx * ss)
        fric, dfric = self.friction(qd)
        return Terms(
            self.m11_total, m12, self.m22, dm12 * qd.flip(-1).square(), self.gravity(q), fric, dfric
        )

    def gravity(self, q: torch.Tensor) -> torch.Tensor:
        """``g(q) = dV/dq`` of the boom and the empty bucket, N m."""
        s, c = torch.sin(q[..., 1:]), torch.cos(q)
        g1 = self.g1_coef * c[..., :1]
        g2 = GRAVITY * self.p.bucket_mass * (-self.bx * c[..., 1:] - self.bz * s)
        return torch.cat([g1, g2], -1)

    def friction(self, qd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Coulomb + viscous friction torque and its derivative d tau_f / d q' (for implicit steps)."""
        th = torch.tanh(qd / self.p.friction_eps)
        tau = self.coulomb * th + self.viscous * qd
        dtau = self.coulomb * (1.0 - th.square()) / self.p.friction_eps + self.viscous
        return tau, dtau

    def payload_torque(
        self, sc: tuple[torch.Tensor, torch.Tensor], mass: torch.Tensor
    ) -> torch.Tensor:
        """External torque of the payload's weight ``J_c^T (0, -m g)`` (``mass`` is ``[..., 1]``)."""
        _, _, _, jz1, _, jz2 = self.point(sc, self.p.payload_centroid)
        return -GRAVITY * mass * torch.cat([jz1, jz2], -1)

    # ---------------------------------------------------------------- control laws
    def inverse_dynamics(
        self,
        t: Terms,
        q: torch.Tensor,
        qd: torch.Tensor,
        q_ref: torch.Tensor,
        qd_ref: torch.Tensor,
        tau_e_hat: torch.Tensor,
    ) -> torch.Tensor:
        """Computed-torque position control, clamped to the hydraulic limits.

        ``tau = M (Kp (q_r - q) + Kd (q_r' - q')) + C q' + tau_f(q') + g(q) - tau_e_hat``.
        """
        acc = self.p.kp * (q_ref - q) + self.p.kd * (qd_ref - qd)
        a1, a2 = acc[..., :1], acc[..., 1:]
        m_acc = torch.cat([t.m11 * a1 + t.m12 * a2, t.m12 * a1 + t.m22 * a2], -1)
        tau = m_acc + t.coriolis + t.friction + t.gravity - tau_e_hat
        return torch.maximum(torch.minimum(tau, self.torque_max), -self.torque_max)

    def admittance_accel(
        self,
        tau_load: torch.Tensor,
        tau_d: torch.Tensor,
        qf: torch.Tensor,
        qfd: torch.Tensor,
        two_sided: bool,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Acceleration of the boom-reference correction ``qf`` (paper, Appendix, both forms).

        ``tau_load`` is the estimated external load torque on the boom (positive pressing it down,
        i.e. ``-tau_e_hat[0]``) and ``qf`` raises the boom reference. The mechanical admittance
        ``M_d qf'' + K_D qf' + K_P qf = tau_load - tau_ref`` drives the load to ``tau_ref``:

        - two-sided: ``tau_ref = tau_sat`` when ``tau_load > tau_sat``, else the policy's ``tau_d``;
        - one-sided: the law with ``tau_ref = tau_sat`` when ``tau_load > tau_sat``, else
          ``qf'' = 0`` and the correction holds (its rate is zeroed: a ratchet that never pushes
          the bucket back into the pile). From rest the correction is exactly zero below tau_sat.

        The paper writes the saturated branch as ``-M_d^-1((tau_sat - tau_e) - K_D qf' - K_P qf)``;
        taken literally the damping and stiffness terms would be destabilising, so the leading
        minus is read as the sign of the torque error (raise the boom when the load exceeds
        ``tau_sat``). Returns ``(qf'', mask)`` where ``mask`` is where the law is active.
        """
        p = self.p
        over = tau_load > p.tau_sat
        tau_ref = (
            torch.full_like(tau_load, p.tau_sat)
            if not two_sided
            else torch.where(over, p.tau_sat, tau_d)
        )
        acc = ((tau_load - tau_ref) - p.adm_kd * qfd - p.adm_kp * qf) / p.adm_md
        if two_sided:
            return acc, torch.ones_like(over)
        return torch.where(over, acc, torch.zeros_like(acc)), over

    # ---------------------------------------------------------------- integration
    def forward_velocity(
        self,
        t: Terms,
        qd: torch.Tensor,
        tau: torch.Tensor,
        tau_ext: torch.Tensor,
        damp: torch.Tensor,
        a: torch.Tensor,
        dt: float,
    ) -> torch.Tensor:
        """Joint velocity after one step of ``M q'' + C q' + tau_f + g = tau + tau_ext - damp a a^T q'``.

        Linearly implicit in the friction and in the soil's gated resistance ``damp * a a^T``
        (``a = J^T e``, ``damp`` in N s/m, ``[..., 1]``): both are stiff at the gate and dead-zone
        slopes, so they are solved with the 2x2 system
        ``(M + dt (D_f + damp a a^T)) q'_+ = M q' + dt (tau + tau_ext - C - g - tau_f + D_f q')``.
        """
        rhs_f = tau + tau_ext - t.coriolis - t.gravity - t.friction + t.dfriction * qd
        q1d, q2d = qd[..., :1], qd[..., 1:]
        r1 = t.m11 * q1d + t.m12 * q2d + dt * rhs_f[..., :1]
        r2 = t.m12 * q1d + t.m22 * q2d + dt * rhs_f[..., 1:]
        a1, a2 = a[..., :1], a[..., 1:]
        k = dt * damp
        b11 = t.m11 + dt * t.dfriction[..., :1] + k * a1 * a1
        b22 = t.m22 + dt * t.dfriction[..., 1:] + k * a2 * a2
        b12 = t.m12 + k * a1 * a2
        det = b11 * b22 - b12 * b12
        return torch.cat([b22 * r1 - b12 * r2, b11 * r2 - b12 * r1], -1) / det

    def clamp_joints(self, q: torch.Tensor, qd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mechanical end stops: clamp positions, zero the velocity that pushes into a stop."""
        qc = torch.maximum(torch.minimum(q, self.q_hi), self.q_lo)
        qd = torch.where(qc != q, torch.zeros_like(qd), qd)
        return qc, qd
