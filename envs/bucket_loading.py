"""Bucket loading: a wheel loader filling its bucket from a pile (the paper's industrial task).

A batched, pure-torch TorchRL environment (paper, sections "Real industrial applications",
"Bucket-media simulation", "DRLR implementation"). The paper's IsaacGym particle simulator is not
public; this env keeps the paper's observation, action, phases, controllers, domain randomisation
and sparse reward, and replaces the particles by the Fundamental Earthmoving Equation on a planar
pile (:mod:`drlr.envs.bucket_soil`) and the Appendix's joint dynamics and controllers
(:mod:`drlr.envs.bucket_dynamics`).

- observation ``[q1, q2, L_a, tau_e, t/T]``: boom angle and bucket attitude (rad, IMU angles),
  advance length of the loader since the episode start (m), estimated external load torque on the
  boom scaled by ``TAU_SCALE`` and clipped to [-1, 1], with white noise U(-1e-4, 1e-4) on each of
  these four (the paper's observation); then the loading cycle's progress ``t / horizon`` in
  [0, 1] (``observe_time: true``, the default; ``false`` keeps the paper's four entries).
- action ``[q_d1, q_d2, tau_d]`` in [-1, 1]^3: boom and bucket position references normalised
  over the joint ranges (q_d1 = -1 boom down, +1 full lift; q_d2 = -1 fully racked back, +1
  tilted forward) and the admittance torque reference ``tau_d = a3 * TAU_SCALE`` (P1 only).
- phases (eq. phase): P1 while ``q_d2 > -0.5`` (admittance control, the loader advances at its
  randomised constant speed); once ``q_d2 <= -0.5`` the env latches P2&P3 (inverse-dynamics
  position control, the loader stops).
- reward: the paper's sparse reward or a dense potential-shaped variant
  (:mod:`drlr.envs.bucket_reward`), failure cost ``fail_cost`` (default ``reward_window``).
- episodes last ``horizon`` steps at 10 Hz: the end of the loading cycle is the end of the task,
  so the last step is ``terminated`` (``episode_end: terminated``, the default; ``truncated``
  restores the earlier time-limit ending, whose value bootstraps past the cycle's end).

Extra output entries (all ``[N, 1]``): ``success`` (bool: the episode's outcome, set at its last
step only, where it is not a failure), ``fill_rate`` (true bucket volume over
capacity), ``end_pose_error`` (joint-space distance to the end pose, rad), ``phase`` (bool, True
in P2&P3) and ``edge_depth`` (m, vertical depth of the cutting edge below the pile surface, <= 0
outside the pile). The scripted expert reads ``fill_rate``, ``phase`` and ``edge_depth`` (what an
operator sees); policies only see ``observation``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from drlr import DrlrError
from drlr.envs.bucket_dynamics import LoaderModel, LoaderParams
from drlr.envs.bucket_plant import PlantState, StepInputs, plant_advance
from drlr.envs.bucket_reward import (
    DENSE_SCALE,
    dense_shaping,
    end_reward,
    failed,
    fill_reward_from_torque,
    sparse_reward,
)
from drlr.envs.bucket_soil import GRAVITY, cut_depth, hold_fraction, n_gamma, resultant_direction

CONTROL_DT = 0.1  # s, the paper's 10 Hz sensor and control rate
TAU_SCALE = 700e3  # N m, scale of the observed load torque and of tau_d (the boom's torque limit)
PHASE_THRESHOLD = -0.5  # eq. phase: P1 while q_d2 > -0.5
PILE_HEIGHT = 3.0  # m, flat top of the pile (taller than the hinge pin at dig height)
FLAT_HOLD = 0.6  # fraction of the heaped load a level bucket keeps out of the pile
RACK_PITCH = 0.7  # rad of rack-back at which the bucket holds its full heaped load

# Domain randomisation (paper, Table domran) and the materials' internal friction angle (Das,
# "Principles of Geotechnical Engineering", typical phi: dense sand 32-38 deg, gravel 36-42 deg).
MATERIALS = {"sand": (1700.0, math.radians(34.0)), "stone": (2600.0, math.radians(40.0))}
DENSITY_SPREAD = 100.0  # kg/m^3, +-
SLOPES_DEG = (25.0, 45.0, 55.0)  # pile geometries
FRICTION_RANGE = (0.3, 0.4)  # particle (soil-tool) friction coefficient
SPEED_RANGE = (0.4, 0.8)  # m/s, loader approach speed (1.5-3 km/h)
GAP_RANGE = (0.3, 1.0)  # m, cutting edge to pile toe at the start
SETTINGS = ("train", "sand", "stone")

DEFAULTS: dict[str, Any] = {
    "reward": "sparse",
    "admittance": "one_sided",
    "setting": "train",
    "horizon": 150,
    "reward_window": 50,
    "obs_noise": 1e-4,
    "substeps": 2,
    "tau_sat": 180e3,
    "episode_end": "terminated",
    "observe_time": True,
    "fail_cost": None,
}
__all__ = [
    "BucketLoadingEnv",
    "make_bucket_loading_env",
    "DENSE_SCALE",
    "dense_shaping",
    "end_reward",
    "fill_reward_from_torque",
    "sparse_reward",
]
# Per-episode randomised quantities, and the state zeroed at reset (all [N, 1] but the first 2).
_EPISODE_KEYS = ("density", "phi", "delta", "v0", "toe", "tan_b", "cos_b")
_ZERO_AT_RESET = ("qd", "tau_hat", "qf", "qfd", "x_load", "volume", "soil_fx", "potential")
# Everything a step reads that changes during an episode (get_exact_state / set_exact_state).
_EXACT_KEYS = (
    *("q", "qd", "q_ref", "tau_hat", "q_init", "d_max", "t", "phase", "edge_x", "edge_depth"),
    *_EPISODE_KEYS,
    *(k for k in _ZERO_AT_RESET if k not in ("qd", "tau_hat")),
)
_CHOICES = {
    "reward": ("sparse", "dense"),
    "admittance": ("one_sided", "two_sided"),
    "setting": SETTINGS,
    "episode_end": ("terminated", "truncated"),
    "observe_time": (True, False),
}


class BucketLoadingEnv(EnvBase):
    """Batched wheel-loader bucket filling (see the module docstring for the task)."""

    task_metrics = ("fill_rate", "end_pose_error")
    batch_locked = True

    def __init__(
        self,
        num_envs: int = 1,
        seed: int = 0,
        device: str | torch.device = "cpu",
        **task_kwargs: Any,
    ):
        cfg = _check_kwargs(task_kwargs)
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.cfg = cfg
        self.params = replace(LoaderParams(), tau_sat=float(cfg["tau_sat"]))
        self.model = LoaderModel(self.params, device=self.device)
        self.horizon, self.window = int(cfg["horizon"]), int(cfg["reward_window"])
        self.substeps, self.obs_noise = int(cfg["substeps"]), float(cfg["obs_noise"])
        self.two_sided = cfg["admittance"] == "two_sided"
        self.dense = cfg["reward"] == "dense"
        self.terminal_end, self.observe_time = (
            cfg["episode_end"] == "terminated",
            cfg["observe_time"],
        )
        cost = cfg["fail_cost"]
        self.fail_cost = float(self.window if cost is None else cost)
        self._make_specs()
        self._init_state()
        self.set_seed(seed)

    # ------------------------------------------------------------------ specs and state
    def _make_specs(self) -> None:
        b, dev = self.batch_size, self.device
        flag = lambda: Categorical(2, shape=(*b, 1), dtype=torch.bool, device=dev)  # noqa: E731
        metric = lambda: Unbounded(shape=(*b, 1), dtype=torch.float32, device=dev)  # noqa: E731
        self.observation_spec = Composite(
            observation=Unbounded(
                shape=(*b, 5 if self.observe_time else 4), dtype=torch.float32, device=dev
            ),
            success=flag(),
            fill_rate=metric(),
            end_pose_error=metric(),
            phase=flag(),
            edge_depth=metric(),
            shape=b,
        )
        self.action_spec = Bounded(
            low=-1.0, high=1.0, shape=(*b, 3), dtype=torch.float32, device=dev
        )
        self.reward_spec = Unbounded(shape=(*b, 1), dtype=torch.float32, device=dev)
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=b)

    def _init_state(self) -> None:
        n, dev, p = self.batch_size[0], self.device, self.params
        for name in ("q", "qd", "q_ref", "tau_hat", "q_init"):
            setattr(self, name, torch.zeros(n, 2, device=dev))
        for name in (*_EPISODE_KEYS, *_ZERO_AT_RESET[2:], "d_max"):
            setattr(self, name, torch.zeros(n, 1, device=dev))
        self.t = torch.zeros(n, 1, dtype=torch.long, device=dev)
        self.phase = torch.zeros(n, 1, dtype=torch.bool, device=dev)
        self.act_lo = torch.tensor([p.boom_min, p.bucket_range[0]], device=dev)
        span = [p.boom_max - p.boom_min, p.bucket_range[1] - p.bucket_range[0]]
        self.act_span = torch.tensor(span, device=dev)
        self.q_end = torch.tensor([p.boom_max, p.bucket_range[0]], device=dev)  # action (+1, -1)

    def _set_seed(self, seed: int | None) -> None:
        self.rng = torch.Generator(device=self.device).manual_seed(int(seed or 0))

    # ------------------------------------------------------------------ reset
    def _uniform(self, lo: float, hi: float, cols: int = 1) -> torch.Tensor:
        u = torch.rand(self.batch_size[0], cols, generator=self.rng, device=self.device)
        return lo + (hi - lo) * u

    def _sample_episode(self) -> dict[str, torch.Tensor]:
        """Draw every randomised quantity for all envs (the caller keeps the reset ones)."""
        n, p = self.batch_size[0], self.params
        setting = self.cfg["setting"]
        stone = (
            self._uniform(0, 1) < 0.5
            if setting == "train"
            else torch.full((n, 1), setting == "stone")
        )
        stone = stone.to(self.device)
        (rho_s, phi_s), (rho_t, phi_t) = MATERIALS["sand"], MATERIALS["stone"]
        density = torch.where(stone, rho_t, rho_s) + self._uniform(-DENSITY_SPREAD, DENSITY_SPREAD)
        slope_idx = torch.randint(len(SLOPES_DEG), (n, 1), generator=self.rng, device=self.device)
        beta = torch.tensor(SLOPES_DEG, device=self.device).deg2rad()[slope_idx]
        q = torch.cat([p.boom_min + self._uniform(0.0, 0.04), self._uniform(-0.05, 0.05)], -1)
        edge_x = p.pivot_x + self.model.point((torch.sin(q), torch.cos(q)), p.edge)[0]
        return {
            "density": density,
            "phi": torch.where(stone, phi_t, phi_s),
            "delta": torch.atan(self._uniform(*FRICTION_RANGE)),
            "v0": self._uniform(*SPEED_RANGE),
            "toe": edge_x + self._uniform(*GAP_RANGE),
            "tan_b": torch.tan(beta),
            "cos_b": torch.cos(beta),
            "q": q,
        }

    def _reset(self, tensordict: TensorDictBase | None, **kwargs: Any) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None:
            mask = torch.ones(*self.batch_size, 1, dtype=torch.bool, device=self.device)
        mask = mask.reshape(*self.batch_size, 1)
        new = self._sample_episode()
        for name in (*_EPISODE_KEYS, "q"):
            setattr(self, name, torch.where(mask, new[name], getattr(self, name)))
        self.q_init = torch.where(mask, self.q, self.q_init)
        self.q_ref = torch.where(mask, self.q, self.q_ref)
        for name in _ZERO_AT_RESET:
            setattr(self, name, torch.where(mask, 0.0, getattr(self, name)))
        self.t = torch.where(mask, 0, self.t)
        self.phase = self.phase & ~mask
        self.d_max = torch.where(mask, (self.q - self.q_end).norm(dim=-1, keepdim=True), self.d_max)
        self._update_edge()
        return self._output(reward=None)

    # ------------------------------------------------------------------ step
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        a = tensordict.get("action").clamp(-1.0, 1.0)
        self.phase = self.phase | (a[:, 1:2] <= PHASE_THRESHOLD)
        edge_x0 = self.edge_x
        inputs = self._step_inputs(a)
        state = PlantState(
            self.q, self.qd, self.q_ref, self.tau_hat, self.qf, self.qfd, self.x_load, self.soil_fx
        )
        dt = CONTROL_DT / self.substeps
        state = plant_advance(
            self.model, state, inputs, dt, self.substeps, PILE_HEIGHT, self.two_sided
        )
        self.q, self.qd, self.q_ref, self.tau_hat = state.q, state.qd, state.q_ref, state.tau_hat
        self.qf, self.qfd, self.x_load, self.soil_fx = (
            state.qf,
            state.qfd,
            state.x_load,
            state.soil_fx,
        )
        self._update_fill(edge_x0)
        self.t = self.t + 1
        return self._output(reward=True)

    def _step_inputs(self, a: torch.Tensor) -> StepInputs:
        """Action mapping and the soil constants of this control step (they vary slowly with pitch)."""
        p1 = (~self.phase).float()
        pitch = -self.q[:, 1:]
        alpha = (0.5 * math.pi - pitch).clamp(0.3, math.pi - 0.15)  # rake of the bucket's mouth
        alpha = torch.minimum(alpha, math.pi - 0.15 - self.delta - self.phi)
        ex, ez = resultant_direction(pitch, self.delta)
        k_force = (
            (self.params.bucket_width * GRAVITY)
            * self.density
            * n_gamma(alpha, self.phi, self.delta)
        )
        return StepInputs(
            q_cmd=self.act_lo + self.act_span * (a[:, :2] + 1.0) * 0.5,
            tau_d=a[:, 2:] * TAU_SCALE,
            p1=p1,
            v_cmd=p1 * self.v0,
            ex=ex,
            ez=ez,
            k_force=k_force,
            m_payload=self.density * self.volume,
            toe=self.toe,
            tan_b=self.tan_b,
            cos_b=self.cos_b,
        )

    def _update_edge(self) -> None:
        """World x of the cutting edge and its vertical depth in the pile (kept for fill and output)."""
        x, z = self.model.point((torch.sin(self.q), torch.cos(self.q)), self.params.edge)[:2]
        self.edge_x = self.x_load + self.params.pivot_x + x
        z = self.params.pivot_z + z
        depth = cut_depth(self.edge_x, z, self.toe, self.tan_b, self.cos_b, PILE_HEIGHT)
        self.edge_depth = depth[0]

    def _update_fill(self, edge_x0: torch.Tensor) -> None:
        """Swept-area fill, capped at capacity; spill to the pitch's hold fraction out of the pile."""
        p = self.params
        self._update_edge()
        d_vert, dx = self.edge_depth, self.edge_x - edge_x0
        gain = p.bucket_width * d_vert.clamp_min(0.0) * dx.clamp_min(0.0)
        volume = (self.volume + gain).clamp_max(p.capacity)
        hold = p.capacity * hold_fraction(-self.q[:, 1:], FLAT_HOLD, RACK_PITCH)
        self.volume = torch.where(d_vert > 0, volume, torch.minimum(volume, hold))

    # ------------------------------------------------------------------ outputs
    def _output(self, reward: bool | None) -> TensorDictBase:
        p = self.params
        tau_load = -self.tau_hat[:, :1]
        r_fill = fill_reward_from_torque(
            tau_load, self.density, self.q[:, :1], p.boom_length, p.capacity
        )
        r_end, dist = end_reward(self.q, self.q_end, self.d_max)
        obs = torch.cat([self.q, self.x_load, (tau_load / TAU_SCALE).clamp(-1.0, 1.0)], -1)
        if self.obs_noise > 0:
            obs = obs + self.obs_noise * (
                2 * torch.rand(obs.shape, generator=self.rng, device=self.device) - 1
            )
        if self.observe_time:
            obs = torch.cat([obs, self.t.to(obs.dtype) / self.horizon], -1)
        end = self.t >= self.horizon
        fill_rate = self.volume / p.capacity
        out = {
            "observation": obs,
            "success": end & ~failed(r_fill, r_end),
            "fill_rate": fill_rate,
            "end_pose_error": dist,
            "phase": self.phase.clone(),
            "edge_depth": self.edge_depth,
            "done": end.clone(),
            "terminated": end if self.terminal_end else torch.zeros_like(end),
            "truncated": torch.zeros_like(end) if self.terminal_end else end,
        }
        if reward:
            r = sparse_reward(r_fill, r_end, self.t, self.horizon, self.window, self.fail_cost)
            potential = fill_rate + r_end
            if self.dense:
                r = r + dense_shaping(potential, self.potential)
            self.potential = potential
            out["reward"] = r
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    # ------------------------------------------------------------------ exact resume
    def get_exact_state(self) -> dict[str, torch.Tensor]:
        """The state of every env (joints, soil, fill, phase, step, the episode's randomised
        quantities) and the noise generator, as tensors: :meth:`set_exact_state` continues the
        episodes bitwise (:mod:`drlr.run.exact_resume`)."""
        state = {k: getattr(self, k).clone() for k in _EXACT_KEYS}
        state["rng"] = self.rng.get_state()
        return state

    def set_exact_state(self, state: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`get_exact_state` (same ``num_envs``)."""
        missing = [k for k in (*_EXACT_KEYS, "rng") if k not in state]
        if missing:
            raise DrlrError(f"bucket_loading: the saved env state lacks {missing[0]!r}")
        n = self.batch_size[0]
        for k in _EXACT_KEYS:
            if state[k].shape[0] != n:
                raise DrlrError(
                    f"bucket_loading: the saved env state is for {state[k].shape[0]} envs, "
                    f"this env has {n}: resume with the run's env.num_envs"
                )
            setattr(self, k, state[k].to(self.device).clone())
        self.rng.set_state(state["rng"])

    # ------------------------------------------------------------------ rendering
    def render(self, index: int = 0, height: int = 240, width: int = 400) -> np.ndarray:
        """Side view of env ``index`` as an (H, W, 3) uint8 image (see :mod:`drlr.envs.bucket_render`)."""
        from drlr.envs.bucket_render import render_side_view

        i = int(index)
        return render_side_view(
            self.params,
            q=self.q[i].detach().cpu().numpy(),
            x_load=float(self.x_load[i, 0]),
            toe=float(self.toe[i, 0]),
            tan_beta=float(self.tan_b[i, 0]),
            pile_height=PILE_HEIGHT,
            fill=float(self.volume[i, 0] / self.params.capacity),
            height=height,
            width=width,
        )


def _check_kwargs(task_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Merge the task kwargs into the defaults; raise DrlrError on an unknown key or value."""
    for key in task_kwargs:
        if key not in DEFAULTS:
            raise DrlrError(
                f"bucket_loading: unknown option {key!r}; valid options are {sorted(DEFAULTS)}"
            )
    cfg = {**DEFAULTS, **task_kwargs}
    for key, choices in _CHOICES.items():
        if cfg[key] not in choices:
            raise DrlrError(f"bucket_loading: {key}={cfg[key]!r} is not one of {list(choices)}")
    if not 0 < int(cfg["reward_window"]) <= int(cfg["horizon"]):
        raise DrlrError(
            f"bucket_loading: need 0 < reward_window <= horizon, got {cfg['reward_window']} and {cfg['horizon']}"
        )
    if int(cfg["substeps"]) < 1 or float(cfg["obs_noise"]) < 0 or float(cfg["tau_sat"]) <= 0:
        raise DrlrError("bucket_loading: need substeps >= 1, obs_noise >= 0 and tau_sat > 0")
    if cfg["fail_cost"] is not None and float(cfg["fail_cost"]) < 0:
        raise DrlrError(
            f"bucket_loading: fail_cost must be >= 0 or null (= reward_window), got {cfg['fail_cost']}"
        )
    return cfg


def make_bucket_loading_env(
    num_envs: int = 1, seed: int = 0, device: str | torch.device = "cpu", **task_kwargs: Any
) -> BucketLoadingEnv:
    """Build the bucket-loading env (``drlr.envs.factory`` calls this with the yaml's task keys)."""
    if int(num_envs) < 1:
        raise DrlrError(f"bucket_loading: num_envs must be >= 1, got {num_envs}")
    return BucketLoadingEnv(num_envs=int(num_envs), seed=seed, device=device, **task_kwargs)
