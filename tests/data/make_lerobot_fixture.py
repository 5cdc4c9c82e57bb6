"""Writes tests/data/lerobot_v3_pendulum/ with LeRobot's own writer, and the same frames as
tests/data/lerobot_v3_pendulum.npz (drlr's flat .npz layout), for tests/test_lerobot.py.

LeRobot itself cannot be installed beside drlr's torch (README, Demonstrations); the standalone
``lerobot-dataset`` package (import name ``ledataset``, LeRobot's dataset code) can, in a scratch
environment: ``pip install lerobot-dataset==0.4.4 torchvision==0.29.1 gymnasium``, then
``python tests/data/make_lerobot_fixture.py``. Two Pendulum-v1 episodes of seeded random actions:
episode 0 ends with ``next.done`` (terminal), episode 1 stops without it (its last frame has no
successor).
"""

from pathlib import Path

import gymnasium as gym
import numpy as np
from ledataset.datasets.lerobot_dataset import LeRobotDataset

HERE = Path(__file__).parent
ROOT, NPZ = HERE / "lerobot_v3_pendulum", HERE / "lerobot_v3_pendulum.npz"
FEATURES = {
    "observation.state": {"dtype": "float32", "shape": (3,), "names": ["cos", "sin", "omega"]},
    "action": {"dtype": "float32", "shape": (1,), "names": ["torque"]},
    "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
    "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    "next.success": {"dtype": "bool", "shape": (1,), "names": None},
}


def main() -> None:
    env = gym.make("Pendulum-v1")
    rng = np.random.default_rng(0)
    ds = LeRobotDataset.create(
        "drlr/pendulum", fps=20, features=FEATURES, root=ROOT, use_videos=False
    )
    rows = {k: [] for k in ("observations", "actions", "rewards", "terminations", "truncations")}
    for episode, (steps, terminal) in enumerate([(12, True), (10, False)]):
        obs, _ = env.reset(seed=episode)
        for t in range(steps):
            action = rng.uniform(-2, 2, 1).astype(np.float32)
            nxt, reward, *_ = env.step(action)
            end = t == steps - 1
            ds.add_frame(
                {
                    "observation.state": obs.astype(np.float32),
                    "action": action,
                    "next.reward": np.array([reward], np.float32),
                    "next.done": np.array([end and terminal]),
                    "next.success": np.array([end and terminal]),
                    "task": "swing the pendulum up",
                }
            )
            rows["observations"].append(obs.astype(np.float32))
            rows["actions"].append(action)
            rows["rewards"].append(np.float32(reward))
            rows["terminations"].append(end and terminal)
            rows["truncations"].append(end and not terminal)
            obs = nxt
        ds.save_episode()
    ds.finalize()
    np.savez(NPZ, **{k: np.stack(v) for k, v in rows.items()})


if __name__ == "__main__":
    main()
