"""Open drawer: IsaacGymEnvs FrankaCabinet ported to MuJoCo, as a batched TorchRL environment.

The paper's high-dimensional task (Shen & Sloth, Section "Experiments", open drawer): a Franka
Panda opens the top drawer of a cabinet. Interface of the original (REFERENCE.md section 2):

- 60 Hz control (10 MuJoCo substeps of 1/600 s), 500-step episodes; the env truncates itself at
  500 steps. ``success_rule`` decides what opening the drawer past 0.39 m does: ``"absorbing"``
  (default) keeps the episode running, so that holding the drawer open keeps paying and success is
  the return's optimum; ``"terminate"`` ends the episode (``terminated``), the original's rule.
- action (9, Bounded [-1, 1]): joint position targets accumulate,
  ``targets += speed_scale * dt * action * 7.5`` clamped to the joint limits (speed_scale 1 for the
  arm, 0.1 for the fingers); targets are reset to the measured joints only at reset.
- ``"observation"`` (23, float32, clipped to +-5): ``2 (q - lo) / (hi - lo) - 1`` (9),
  ``0.1 qdot`` (9), drawer grasp point minus hand grasp point (3), drawer opening (1), drawer
  velocity (1).
- reset: ``q = clamp(default + 0.25 (U(0, 1) - 0.5), lo, hi)`` per joint, zero velocity,
  targets = q, drawer closed.
- reward: :mod:`drlr.envs.open_drawer_reward` (dense: the original; sparse: distance gain 0).

Extra entries written at every reset and step (all ``[*B, k]``): ``success`` (bool, sticky: the
drawer has been past 0.39 m at some step of this episode; under either rule its value at the
episode's last step is the episode's outcome),
``drawer_opening`` (m), the weighted reward terms ``reward_dist, reward_rot, reward_around,
reward_open, reward_finger, reward_action, reward_bonus`` and ``bad_style`` (1.0 where the reward
was replaced by -1), and for the scripted expert ``joint_pos`` (9, rad / m), ``joint_target``
(9, the accumulated targets), ``drawer_grasp_pos`` (3, world frame, m) and ``episode_step``
(int64, steps since the last reset).
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from drlr import DrlrError
from drlr.envs import open_drawer_model as om
from drlr.envs.open_drawer_reward import TERM_KEYS, RewardScales, reward_terms, total_reward

CONTROL_DT = 1.0 / 60.0
SUBSTEPS = 10
HORIZON = 500
SUCCESS_OPENING = 0.39
ACTION_SCALE = 7.5
SPEED_SCALES = np.array([1.0] * 7 + [0.1] * 2)
DOF_VEL_SCALE = 0.1
OBS_CLIP = 5.0
OBS_DIM, ACT_DIM = 23, 9
SUCCESS_RULES = ("absorbing", "terminate")

# Keys of the env config that the project's env factory consumes itself (never task kwargs).
_FACTORY_KEYS = frozenset(
    {"name", "max_episode_steps", "num_envs", "success_on_termination", "task_metrics"}
    | {"task_defaults"}
)
_TASK_KEYS = (
    "reward",
    "success_rule",
    "reset_noise",
    "render_width",
    "render_height",
    "render_geoms",
)
# Geom groups drawn by render(): the Franka's visual meshes (group 0, ~134k triangles) or its
# collision meshes and pads (group 3, ~2.4k triangles, about twice the frame rate on llvmpipe).
_RENDER_GROUPS = {"visual": (1, 1, 1, 0, 0, 0), "collision": (0, 1, 1, 1, 0, 0)}


class OpenDrawerEnv(EnvBase):
    """Franka Panda opening a drawer in MuJoCo; ``num_envs`` MjData stepped in one batch.

    Args:
        num_envs: number of simulations; 1 gives ``batch_size=[]``, more give ``[num_envs]``.
        seed: seed of the reset noise (each simulation gets its own stream).
        device: torch device of the tensordicts.
        reward: ``"dense"`` (the original) or ``"sparse"`` (the paper: distance gain 0).
        success_rule: ``"absorbing"`` (the drawer past 0.39 m does not end the episode) or
            ``"terminate"`` (it terminates the episode, as in IsaacGymEnvs).
        reset_noise: width of the uniform joint noise at reset (0.25: +-0.125 rad per joint).
        render_width, render_height: size of :meth:`render` frames.
        render_geoms: ``"visual"`` (the robot's visual meshes) or ``"collision"`` (its collision
            meshes: coarser, faster to render).

    Example:
        >>> env = OpenDrawerEnv(num_envs=2, seed=0)
        >>> td = env.rollout(3)
        >>> td["next", "observation"].shape
        torch.Size([2, 3, 23])
    """

    task_metrics = ("drawer_opening",)
    batch_locked = True

    def __init__(
        self,
        num_envs: int = 1,
        seed: int = 0,
        device: str | torch.device = "cpu",
        reward: str = "dense",
        success_rule: str = "absorbing",
        reset_noise: float = 0.25,
        render_width: int = 84,
        render_height: int = 84,
        render_geoms: str = "visual",
    ) -> None:
        _check_args(num_envs, reward, reset_noise, render_width, render_height, render_geoms)
        _check_rule(success_rule)
        batch = torch.Size([]) if num_envs == 1 else torch.Size([num_envs])
        super().__init__(device=device, batch_size=batch)
        self.num_envs, self.reward_type, self.reset_noise = int(num_envs), reward, reset_noise
        self.success_rule = success_rule
        self.scales = RewardScales(dist=0.0) if reward == "sparse" else RewardScales()
        self.render_size = (int(render_width), int(render_height))
        self._scene_option = mujoco.MjvOption()
        self._scene_option.geomgroup[:] = _RENDER_GROUPS[render_geoms]
        self.model = om.build_model(*self.render_size)
        self.datas = [mujoco.MjData(self.model) for _ in range(self.num_envs)]
        self._index_model()
        self._targets = np.zeros((self.num_envs, ACT_DIM))
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._succeeded = np.zeros(self.num_envs, dtype=bool)  # sticky per-episode success
        self._renderer: mujoco.Renderer | None = None
        self._make_specs()
        self.set_seed(seed)

    # ----------------------------------------------------------------------------- setup
    def _index_model(self) -> None:
        m = self.model
        joint_ids = [m.joint(n).id for n in om.ROBOT_JOINTS]
        self._qadr = np.array([m.jnt_qposadr[j] for j in joint_ids])
        self._dadr = np.array([m.jnt_dofadr[j] for j in joint_ids])
        drawer = m.joint(om.DRAWER_JOINT).id
        self._drawer_qadr, self._drawer_dadr = m.jnt_qposadr[drawer], m.jnt_dofadr[drawer]
        self._hand_site = m.site(om.HAND_GRASP_SITE).id
        self._drawer_site = m.site(om.DRAWER_GRASP_SITE).id
        self._lfinger, self._rfinger = m.body(om.LEFT_FINGER).id, m.body(om.RIGHT_FINGER).id
        self._lo, self._hi = om.JOINT_LOWER.copy(), om.JOINT_UPPER.copy()

    def _make_specs(self) -> None:
        b, dev = self.batch_size, self.device

        def vec(k: int) -> Unbounded:
            return Unbounded(shape=(*b, k), dtype=torch.float32, device=dev)

        def flag() -> Categorical:
            return Categorical(2, shape=(*b, 1), dtype=torch.bool, device=dev)

        obs = {"observation": vec(OBS_DIM), "joint_pos": vec(ACT_DIM)}
        obs.update(joint_target=vec(ACT_DIM), drawer_grasp_pos=vec(3), drawer_opening=vec(1))
        obs.update({k: vec(1) for k in TERM_KEYS})
        steps = Unbounded(shape=(*b, 1), dtype=torch.int64, device=dev)
        self.observation_spec = Composite(obs, success=flag(), episode_step=steps, shape=b)
        self.action_spec = Bounded(-1.0, 1.0, shape=(*b, ACT_DIM), dtype=torch.float32, device=dev)
        self.reward_spec = vec(1)
        self.done_spec = Composite(
            {k: flag() for k in ("done", "terminated", "truncated")}, shape=b
        )

    def _set_seed(self, seed: int | None) -> None:
        children = np.random.SeedSequence(0 if seed is None else int(seed)).spawn(self.num_envs)
        self._rngs = [np.random.default_rng(s) for s in children]

    # ----------------------------------------------------------------------------- physics
    def _reset_sim(self, i: int) -> None:
        m, d = self.model, self.datas[i]
        mujoco.mj_resetData(m, d)
        noise = self.reset_noise * (self._rngs[i].random(ACT_DIM) - 0.5)
        q = np.clip(om.DEFAULT_QPOS + noise, self._lo, self._hi)
        d.qpos[self._qadr] = q
        d.ctrl[:] = q
        self._targets[i] = q
        self._steps[i] = 0
        self._succeeded[i] = False
        mujoco.mj_forward(m, d)

    def _gather(self) -> dict[str, np.ndarray]:
        """Joint states, grasp frames and finger positions of every simulation, (n, ...)."""
        ds = self.datas
        hand_mat = np.stack([d.site_xmat[self._hand_site].reshape(3, 3) for d in ds])
        drawer_mat = np.stack([d.site_xmat[self._drawer_site].reshape(3, 3) for d in ds])
        return {
            "q": np.stack([d.qpos[self._qadr] for d in ds]),
            "qd": np.stack([d.qvel[self._dadr] for d in ds]),
            "drawer_pos": np.array([d.qpos[self._drawer_qadr] for d in ds]),
            "drawer_vel": np.array([d.qvel[self._drawer_dadr] for d in ds]),
            "hand_grasp": np.stack([d.site_xpos[self._hand_site] for d in ds]),
            "drawer_grasp": np.stack([d.site_xpos[self._drawer_site] for d in ds]),
            "forward": hand_mat[:, :, 2],
            "up": hand_mat[:, :, 1],
            "inward": -drawer_mat[:, :, 0],
            "drawer_up": drawer_mat[:, :, 2],
            "lfinger": np.stack([d.xpos[self._lfinger] for d in ds]),
            "rfinger": np.stack([d.xpos[self._rfinger] for d in ds]),
        }

    def observation(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """The original's 23-dim observation (``compute_observations``), clipped to +-5."""
        scaled = 2.0 * (state["q"] - self._lo) / (self._hi - self._lo) - 1.0
        obs = np.concatenate(
            [
                scaled,
                DOF_VEL_SCALE * state["qd"],
                state["drawer_grasp"] - state["hand_grasp"],
                state["drawer_pos"][:, None],
                state["drawer_vel"][:, None],
            ],
            axis=-1,
        )
        return np.clip(obs, -OBS_CLIP, OBS_CLIP)

    # ----------------------------------------------------------------------------- TorchRL
    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        mask = np.ones(self.num_envs, bool) if mask is None else mask.reshape(-1).cpu().numpy()
        for i in np.flatnonzero(mask):
            self._reset_sim(i)
        state = self._gather()
        zeros = {k: np.zeros(self.num_envs) for k in TERM_KEYS}
        false = np.zeros(self.num_envs, bool)
        return self._output(state, zeros, None, false, false, self._succeeded.copy())

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").reshape(self.num_envs, ACT_DIM).cpu().numpy()
        action = np.clip(action.astype(np.float64), -1.0, 1.0)
        step = SPEED_SCALES * CONTROL_DT * ACTION_SCALE * action
        self._targets = np.clip(self._targets + step, self._lo, self._hi)
        for d, target in zip(self.datas, self._targets, strict=True):
            d.ctrl[:] = target
            mujoco.mj_step(self.model, d, nstep=SUBSTEPS)
        self._steps += 1
        return self._evaluate(action, commit=True)

    def _evaluate(self, action: np.ndarray, commit: bool = False) -> TensorDictBase:
        """Outputs of the current states; ``commit`` records this step's success (sticky)."""
        state = self._gather()
        terms = reward_terms(state, action, self.scales)
        opened = state["drawer_pos"] > SUCCESS_OPENING
        success = self._succeeded | opened
        if commit:
            self._succeeded = success
        terminated = opened if self.success_rule == "terminate" else np.zeros_like(opened)
        truncated = self._steps >= HORIZON
        return self._output(state, terms, total_reward(terms), terminated, truncated, success)

    # ----------------------------------------------------------------------------- hand-set states
    def set_state(self, qpos, drawer_pos: float = 0.0, qvel=None, index: int = 0) -> None:
        """Hand-set simulation ``index``: robot joints ``qpos`` (9: rad, fingers m, this model's
        convention), drawer opening (m) and optional joint velocities; targets are set to ``qpos``.
        """
        qpos = np.asarray(qpos, dtype=np.float64).reshape(ACT_DIM)
        d = self.datas[index]
        d.qpos[self._qadr], d.qpos[self._drawer_qadr] = qpos, float(drawer_pos)
        d.qvel[:] = 0.0
        if qvel is not None:
            d.qvel[self._dadr] = np.asarray(qvel, dtype=np.float64).reshape(ACT_DIM)
        d.ctrl[:] = qpos
        self._targets[index] = qpos
        mujoco.mj_forward(self.model, d)

    # ----------------------------------------------------------------------------- exact resume
    def get_exact_state(self) -> dict:
        """Every simulation's full MuJoCo integration state (``mjSTATE_INTEGRATION``: time, qpos,
        qvel, act, ctrl, solver warm start, ...), the accumulated joint targets, step counters,
        sticky success flags and the reset-noise generators: :meth:`set_exact_state` continues
        the episodes bitwise (:mod:`drlr.run.exact_resume`). Tensors, ints and strings only."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        sims = np.empty((self.num_envs, mujoco.mj_stateSize(self.model, spec)))
        for d, row in zip(self.datas, sims, strict=True):
            mujoco.mj_getState(self.model, d, row, spec)
        return {
            "sim": torch.from_numpy(sims),
            "targets": torch.from_numpy(self._targets.copy()),
            "steps": torch.from_numpy(self._steps.copy()),
            "succeeded": torch.from_numpy(self._succeeded.copy()),
            "rngs": [rng.bit_generator.state for rng in self._rngs],
        }

    def set_exact_state(self, state: dict) -> None:
        """Restore :meth:`get_exact_state` (same ``num_envs``)."""
        missing = [k for k in ("sim", "targets", "steps", "succeeded", "rngs") if k not in state]
        if missing:
            raise DrlrError(f"open_drawer: the saved env state lacks {missing[0]!r}")
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        sims = state["sim"].numpy()
        if sims.shape != (self.num_envs, mujoco.mj_stateSize(self.model, spec)):
            raise DrlrError(
                f"open_drawer: the saved env state has shape {tuple(sims.shape)}, this env needs "
                f"{self.num_envs} simulations: resume with the run's env.num_envs"
            )
        for d, row in zip(self.datas, sims, strict=True):
            mujoco.mj_setState(self.model, d, row, spec)
            mujoco.mj_forward(self.model, d)
        self._targets = state["targets"].numpy().copy()
        self._steps = state["steps"].numpy().copy()
        self._succeeded = state["succeeded"].numpy().copy()
        for rng, saved in zip(self._rngs, state["rngs"], strict=True):
            rng.bit_generator.state = saved

    def state_tensordict(self, action=None) -> TensorDictBase:
        """What a step would output for the current states (observation, reward, its terms,
        flags), without stepping; ``action`` (default zeros) enters the action penalty."""
        act = np.zeros((self.num_envs, ACT_DIM)) if action is None else np.asarray(action)
        return self._evaluate(np.clip(act.reshape(self.num_envs, ACT_DIM), -1.0, 1.0))

    def _output(self, state, terms, reward, terminated, truncated, success) -> TensorDictBase:
        floats = {
            "observation": self.observation(state),
            "joint_pos": state["q"],
            "joint_target": self._targets,
            "drawer_grasp_pos": state["drawer_grasp"],
            "drawer_opening": state["drawer_pos"][:, None],
        }
        floats.update({k: v[:, None] for k, v in terms.items()})
        if reward is not None:
            floats["reward"] = reward[:, None]
        flags = {"terminated": terminated, "truncated": truncated, "done": terminated | truncated}
        flags["success"] = success
        td = self._split(floats, torch.float32)  # one conversion per dtype, then views
        td.update(self._split({k: v[:, None] for k, v in flags.items()}, torch.bool))
        td["episode_step"] = torch.tensor(self._steps).reshape(*self.batch_size, 1).to(self.device)
        return TensorDict(td, batch_size=self.batch_size, device=self.device)

    def _split(self, arrays: dict[str, np.ndarray], dtype: torch.dtype) -> dict[str, torch.Tensor]:
        """Concatenate (n, k_i) arrays, convert once, and split into [*B, k_i] tensors."""
        sizes = [a.shape[-1] for a in arrays.values()]
        flat = torch.as_tensor(np.concatenate(list(arrays.values()), axis=-1), dtype=dtype)
        flat = flat.to(self.device).reshape(*self.batch_size, sum(sizes))
        return dict(zip(arrays, flat.split(sizes, dim=-1), strict=True))

    # ----------------------------------------------------------------------------- rendering
    def render(self, index: int = 0) -> np.ndarray:
        """An (H, W, 3) uint8 offscreen frame of simulation ``index`` (MUJOCO_GL=egl, no shadows)."""
        if not 0 <= index < self.num_envs:
            raise DrlrError(f"render index {index} out of range: use 0..{self.num_envs - 1}")
        if self._renderer is None:
            width, height = self.render_size
            self._renderer = mujoco.Renderer(self.model, height=height, width=width)
            self._camera = _default_camera()
        self._renderer.update_scene(
            self.datas[index], camera=self._camera, scene_option=self._scene_option
        )
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        return self._renderer.render()

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Free the offscreen renderer, then close the env."""
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None
        super().close(raise_if_closed=raise_if_closed)


def _default_camera() -> mujoco.MjvCamera:
    """A three-quarter view of robot and cabinet."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (0.55, 0.0, 0.55)
    cam.distance, cam.azimuth, cam.elevation = 2.0, 215.0, -25.0
    return cam


def _check_args(num_envs, reward, reset_noise, width, height, geoms) -> None:
    if int(num_envs) < 1:
        raise DrlrError(f"num_envs must be >= 1, got {num_envs}")
    if reward not in ("dense", "sparse"):
        raise DrlrError(f"open_drawer reward must be 'dense' or 'sparse', got {reward!r}")
    if not 0.0 <= float(reset_noise) <= 1.0:
        raise DrlrError(f"open_drawer reset_noise must lie in [0, 1] (rad), got {reset_noise}")
    if int(width) < 1 or int(height) < 1:
        raise DrlrError(f"render size must be positive, got {width}x{height}")
    if geoms not in _RENDER_GROUPS:
        raise DrlrError(f"render_geoms must be 'visual' or 'collision', got {geoms!r}")


def _check_rule(success_rule) -> None:
    if success_rule not in SUCCESS_RULES:
        raise DrlrError(
            f"open_drawer success_rule must be 'absorbing' or 'terminate', got {success_rule!r}"
        )


def make_open_drawer_env(num_envs: int = 1, seed: int = 0, device: str = "cpu", **task_kwargs):
    """The project factory entry point (``drlr.envs.open_drawer:make_open_drawer_env``).

    ``task_kwargs`` are the keys of ``configs/env/open_drawer.yaml`` other than the factory's own:
    ``reward``, ``success_rule``, ``reset_noise``, ``render_width``, ``render_height``,
    ``render_geoms``. Factory keys that reach this
    function are ignored; any other key is an error.
    """
    kwargs = {k: v for k, v in task_kwargs.items() if k not in _FACTORY_KEYS}
    unknown = sorted(set(kwargs) - set(_TASK_KEYS))
    if unknown:
        raise DrlrError(
            f"unknown open_drawer option {unknown[0]!r}: the task accepts {', '.join(_TASK_KEYS)}"
        )
    return OpenDrawerEnv(num_envs=num_envs, seed=seed, device=device, **kwargs)
