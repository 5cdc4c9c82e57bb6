"""A gymnasium task that exists only once this module is imported (tests/test_gym_env.py).

``DrlrTestPoint-v0``: a point in the plane moves by ``0.2 * action`` toward a goal; the reward is
minus the distance; within ``tol`` of the goal ``info`` reports success. It needs the keyword
``goal`` (no default), so ``gymnasium.make`` fails without ``env.kwargs``. Its observation is a
Dict ``{"position": (2,), "goal": (2,), "speed": (1,)}`` (gymnasium sorts it: goal, position,
speed). ``success_as`` picks how success appears in ``info``: ``is_success`` as a Python float,
``success`` as a Python bool, or ``is_success`` as a NumPy float32 (gymnasium-robotics' way).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

ID = "DrlrTestPoint-v0"


class PointTask(gym.Env):
    def __init__(self, goal, tol: float = 0.15, success_as: str = "float") -> None:
        self.goal = np.asarray(goal, dtype=np.float64)
        self.tol, self.success_as = float(tol), success_as
        box = gym.spaces.Box(-2.0, 2.0, (2,), np.float64)
        self.observation_space = gym.spaces.Dict(
            {"position": box, "goal": box, "speed": gym.spaces.Box(0.0, 1.0, (1,), np.float64)}
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.pos = np.zeros(2)
        self.speed = np.zeros(1)

    def _obs(self):
        return {"position": self.pos.copy(), "goal": self.goal.copy(), "speed": self.speed.copy()}

    def _info(self, success: bool):
        if self.success_as == "float":
            return {"is_success": float(success)}
        if self.success_as == "bool":
            return {"success": bool(success)}
        return {"is_success": np.float32(success)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = self.np_random.uniform(-1.0, 1.0, 2)
        self.speed = np.zeros(1)
        return self._obs(), self._info(False)

    def step(self, action):
        step = 0.2 * np.clip(np.asarray(action, dtype=np.float64), -1, 1)
        self.pos = np.clip(self.pos + step, -2, 2)
        self.speed = np.array([min(1.0, float(np.linalg.norm(step)))])
        dist = float(np.linalg.norm(self.pos - self.goal))
        return self._obs(), -dist, False, False, self._info(dist < self.tol)


def greedy(observation: np.ndarray) -> np.ndarray:
    """An expert for the default layout (goal, position, speed): head for the goal."""
    return np.clip(5.0 * (observation[0:2] - observation[2:4]), -1, 1)


gym.register(ID, entry_point=f"{__name__}:PointTask", max_episode_steps=20)
