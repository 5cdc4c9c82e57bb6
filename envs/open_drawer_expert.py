"""Scripted expert for the open-drawer task: damped-least-squares IK through five phases.

The expert reads the env's output tensordict (``joint_pos``, ``joint_target``,
``drawer_grasp_pos`` and, for mixed50, ``episode_step``) and writes ``"action"``. It is
stateless from step to step (the phase is recomputed from the state every step), keeps its own
MjModel of the same scene for kinematics and no reference to the env, so it pickles into
collector workers. Phases, for the tool centre point (TCP, between the finger pads):

1. pre-grasp: fingers open, go to 0.10 m in front of the handle (+x, towards the robot);
2. align: in the same move, turn the gripper to face the drawer (forward = -x), fingers vertical
   (left finger up), until the TCP is within 1 cm of the handle's line and 0.1 rad of that pose;
3. approach: slide along -x onto the handle;
4. close: at the handle, close the fingers;
5. pull: with the fingers closed on the handle, move +x, at most 0.04 m per step, until the
   drawer is open ``max_opening`` (default: its 0.4 m end stop); then hold it there, fingers closed
   (under the default absorbing success rule the episode goes on, and the open drawer keeps paying).

Each step turns the Cartesian goal into a joint goal with one damped-least-squares step (with a
null-space pull to the default posture) and the action into the accumulated joint targets:
``action = (q_goal - joint_target) / (speed_scale * dt * 7.5)``, clipped to [-1, 1].

Demo quality (the paper's robustness study): ``quality="expert"``; ``"noisy"`` adds Gaussian noise
of std ``noise`` to the expert's action (then clips to [-1, 1]); ``"mixed50"`` takes the action of a
uniform random policy (U[-1, 1]^9) on alternate blocks of ``mixed_block`` steps of every episode,
counted by the env's ``episode_step`` (0 at reset): with the default ``mixed_block=1`` the
transitions leaving steps 0, 2, 4, ... are random and those leaving steps 1, 3, 5, ... are the
expert's, so an episode of T transitions holds ceil(T/2) random ones. (Blocks of 2 or more random
steps drive the arm away faster than the expert recovers: it then never opens the drawer.)
``noise`` also applies to the expert's transitions of mixed50.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from drlr import DrlrError
from drlr.envs import open_drawer_model as om
from drlr.envs.open_drawer import ACT_DIM, ACTION_SCALE, CONTROL_DT, SPEED_SCALES

QUALITIES = ("expert", "noisy", "mixed50")
# Handle bar centre minus the drawer grasp point (cabinet.xml: bar at (0.305, 0, 0), grasp
# point at (0.3, 0.01, 0) in the drawer frame).
HANDLE_FROM_GRASP = np.array([0.005, -0.01, 0.0])
# Goal orientation of the TCP frame: forward (z) = -x, up (y, towards the left finger) = +z.
GOAL_ROT = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

PREGRASP_DIST = 0.10  # m in front of the handle
ALIGN_POS_TOL = 0.01  # m off the handle's line (y, z)
ALIGN_ROT_TOL = 0.10  # rad
AT_HANDLE_TOL = 0.012  # m along x
APPROACH_OVERSHOOT = 0.01  # m: aim past the bar centre against the IK's steady-state lag
MAX_CART_STEP = 0.04  # m per step
# The closing target sits inside the 2 cm bar (contact at ~0.0075 m per finger): ~25 N grip.
FINGER_OPEN, FINGER_CLOSED = 0.04, 0.004
HOLDING_MAX = 0.016  # finger opening (m, each) below which the fingers hold the 2 cm handle
MISSED_MAX = 0.0055  # finger opening below which the fingers closed on nothing
DLS_DAMPING = 0.05
IK_GAIN = 1.5
NULL_GAIN = 0.05


class OpenDrawerExpert(TensorDictModuleBase):
    """Scripted open-drawer policy; ``quality`` selects expert, noisy or mixed50 demonstrations.

    Args:
        env: the env it will act in (read for its batch size only; no reference is kept).
        noise: std of the Gaussian noise added to the expert's actions.
        seed: seed of the noise and of the random actions.
        quality: ``"expert"``, ``"noisy"`` or ``"mixed50"``.
        mixed_block: length (steps) of the alternating random / expert blocks of mixed50.
        max_opening: drawer opening (m) at which the pull stops and the expert holds the drawer;
            ``None`` pulls against the drawer's end stop (0.4 m), the full opening.

    Example:
        >>> from drlr.envs.open_drawer import OpenDrawerEnv
        >>> env = OpenDrawerEnv(seed=0)
        >>> expert = OpenDrawerExpert(env)
        >>> td = env.rollout(500, expert)
        >>> bool(td["next", "success"][-1])
        True
    """

    in_keys = ["joint_pos", "joint_target", "drawer_grasp_pos", "episode_step"]
    out_keys = ["action"]

    def __init__(
        self,
        env=None,
        noise: float = 0.0,
        seed: int = 0,
        quality: str = "expert",
        mixed_block: int = 1,
        max_opening: float | None = None,
    ) -> None:
        super().__init__()
        if quality not in QUALITIES:
            raise DrlrError(
                f"unknown expert quality {quality!r}: use one of {', '.join(QUALITIES)}"
            )
        if noise < 0 or (quality == "noisy" and noise == 0):
            raise DrlrError(f"expert noise must be >= 0 (and > 0 for quality=noisy), got {noise}")
        if int(mixed_block) < 1:
            raise DrlrError(f"mixed_block must be >= 1, got {mixed_block}")
        self.noise, self.quality, self.mixed_block = float(noise), quality, int(mixed_block)
        self.max_opening = None if max_opening is None else float(max_opening)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self._build_kinematics()

    def _build_kinematics(self) -> None:
        self.model = om.build_model()
        self.data = mujoco.MjData(self.model)
        m = self.model
        joints = [m.joint(n).id for n in om.ARM_JOINTS]
        self._qadr = np.array([m.jnt_qposadr[j] for j in joints])
        self._dadr = np.array([m.jnt_dofadr[j] for j in joints])
        self._tcp = m.site(om.TCP_SITE).id
        mujoco.mj_kinematics(m, self.data)  # drawer closed: its grasp point's x is the zero opening
        self._closed_x = float(self.data.site_xpos[m.site(om.DRAWER_GRASP_SITE).id][0])

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in ("model", "data"):  # MjData does not pickle; rebuilt from the same spec
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._build_kinematics()

    # ----------------------------------------------------------------------------- policy
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.batch_size
        q, target, grasp = (_flat(tensordict.get(k), batch) for k in self.in_keys[:3])
        action = np.stack([self.expert_action(*row) for row in zip(q, target, grasp, strict=True)])
        action = self._degrade(action, tensordict, batch)
        out = torch.as_tensor(action, dtype=torch.float32).reshape(*batch, ACT_DIM)
        tensordict.set("action", out.to(tensordict.device or "cpu"))
        return tensordict

    def _degrade(self, action: np.ndarray, tensordict: TensorDictBase, batch) -> np.ndarray:
        if self.noise > 0:
            action = action + self.rng.normal(0.0, self.noise, size=action.shape)
        if self.quality == "mixed50":
            step = _flat(tensordict.get("episode_step"), batch)[:, 0]
            random_block = (step // self.mixed_block) % 2 == 0
            uniform = self.rng.uniform(-1.0, 1.0, size=action.shape)
            action = np.where(random_block[:, None], uniform, action)
        return np.clip(action, -1.0, 1.0)

    def expert_action(self, q: np.ndarray, target: np.ndarray, drawer_grasp: np.ndarray):
        """The noiseless expert action for one simulation (all arguments are 1-D arrays)."""
        tcp, rot = self._tcp_pose(q)
        handle = drawer_grasp + HANDLE_FROM_GRASP
        goal, fingers = self._phase_goal(tcp, rot, handle, q[7:9])
        q_goal = np.empty(ACT_DIM)
        q_goal[:7] = q[:7] + IK_GAIN * self._dls_step(q, tcp, rot, goal)
        q_goal[7:] = fingers
        q_goal = np.clip(q_goal, om.JOINT_LOWER, om.JOINT_UPPER)
        return np.clip((q_goal - target) / (SPEED_SCALES * CONTROL_DT * ACTION_SCALE), -1.0, 1.0)

    def _phase_goal(self, tcp, rot, handle, fingers) -> tuple[np.ndarray, float]:
        """Cartesian TCP goal and finger target of the current phase."""
        rel = tcp - handle
        lateral = np.linalg.norm(rel[1:])
        aligned = lateral < ALIGN_POS_TOL and _rot_angle(rot) < ALIGN_ROT_TOL
        width = float(fingers.mean())
        at_handle = aligned and abs(rel[0]) < AT_HANDLE_TOL
        if at_handle and MISSED_MAX < width < HOLDING_MAX:  # pull, or hold at max_opening
            return self._pull_goal(tcp, rel, handle), FINGER_CLOSED
        if at_handle and width >= HOLDING_MAX:
            return handle, FINGER_CLOSED  # close
        if aligned and rel[0] > 0:  # approach along -x
            return handle - np.array([APPROACH_OVERSHOOT, 0.0, 0.0]), FINGER_OPEN
        return handle + np.array([PREGRASP_DIST, 0.0, 0.0]), FINGER_OPEN  # pre-grasp and align

    def _pull_goal(self, tcp, rel, handle) -> np.ndarray:
        """+x along the handle's line; with ``max_opening`` set, the handle at that opening."""
        on_line = tcp - np.r_[0.0, rel[1:]]
        if self.max_opening is None:
            return on_line + np.array([MAX_CART_STEP, 0.0, 0.0])
        excess = handle[0] - HANDLE_FROM_GRASP[0] - self._closed_x - self.max_opening
        return on_line + np.array([np.clip(-excess, -MAX_CART_STEP, MAX_CART_STEP), 0.0, 0.0])

    # ----------------------------------------------------------------------------- kinematics
    def _tcp_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m, d = self.model, self.data
        d.qpos[self._qadr] = q[:7]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        return d.site_xpos[self._tcp].copy(), d.site_xmat[self._tcp].reshape(3, 3).copy()

    def _dls_step(self, q, tcp, rot, goal) -> np.ndarray:
        """One damped-least-squares joint step towards ``goal`` and ``GOAL_ROT`` (+ null space)."""
        jacp, jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jacp, jacr, self._tcp)
        jac = np.vstack([jacp[:, self._dadr], jacr[:, self._dadr]])
        dx = goal - tcp
        norm = np.linalg.norm(dx)
        if norm > MAX_CART_STEP:
            dx *= MAX_CART_STEP / norm
        err = np.concatenate([dx, _rot_error(rot)])
        pinv = jac.T @ np.linalg.inv(jac @ jac.T + DLS_DAMPING**2 * np.eye(6))
        null = (np.eye(7) - pinv @ jac) @ (NULL_GAIN * (om.DEFAULT_QPOS[:7] - q[:7]))
        return pinv @ err + null


def _rot_error(rot: np.ndarray) -> np.ndarray:
    """Rotation vector (world frame) taking ``rot`` to ``GOAL_ROT``."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (GOAL_ROT @ rot.T).reshape(-1))
    vec = np.empty(3)
    mujoco.mju_quat2Vel(vec, quat, 1.0)
    return vec


def _rot_angle(rot: np.ndarray) -> float:
    return float(np.linalg.norm(_rot_error(rot)))


def _flat(value: torch.Tensor, batch: torch.Size) -> np.ndarray:
    return value.reshape(int(np.prod(batch, dtype=np.int64)), -1).cpu().numpy().astype(np.float64)


def evaluate_expert(
    episodes: int = 50,
    seed: int = 0,
    noise: float = 0.0,
    quality: str = "expert",
    reward: str = "dense",
    success_rule: str = "absorbing",
) -> dict:
    """Run the expert for ``episodes`` seeded resets (one env, seed ``seed``) and summarise.

    Returns ``success_rate`` (fraction of episodes that opened the drawer past 0.39 m),
    ``mean_steps_to_success`` (steps until the drawer first passed 0.39 m, over the successful
    episodes; nan if none), ``mean_return`` (undiscounted, over all episodes),
    ``mean_final_opening`` (m) and ``episodes``.
    """
    from drlr.envs.open_drawer import OpenDrawerEnv

    if int(episodes) < 1:
        raise DrlrError(f"episodes must be >= 1, got {episodes}")
    env = OpenDrawerEnv(num_envs=1, seed=seed, reward=reward, success_rule=success_rule)
    expert = OpenDrawerExpert(env, noise=noise, seed=seed, quality=quality)
    successes, steps, returns, openings = [], [], [], []
    try:
        for _ in range(int(episodes)):
            traj = env.rollout(500, expert, break_when_any_done=True)
            success = traj["next", "success"].reshape(-1)
            successes.append(bool(success[-1]))
            if success[-1]:
                steps.append(int(success.float().argmax()) + 1)
            returns.append(float(traj["next", "reward"].sum()))
            openings.append(float(traj["next", "drawer_opening"][-1]))
    finally:
        env.close()
    return {
        "episodes": int(episodes),
        "success_rate": float(np.mean(successes)),
        "mean_steps_to_success": float(np.mean(steps)) if steps else float("nan"),
        "mean_return": float(np.mean(returns)),
        "mean_final_opening": float(np.mean(openings)),
    }


def main(argv: list[str] | None = None) -> None:
    """``python -m drlr.envs.open_drawer_expert [episodes] [seed] [noise] [quality]``."""
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    defaults = ["50", "0", "0.0", "expert"]
    episodes, seed, noise, quality = args + defaults[len(args) :]
    result = evaluate_expert(int(episodes), int(seed), float(noise), quality)
    print(
        " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in result.items())
    )


if __name__ == "__main__":
    main()
