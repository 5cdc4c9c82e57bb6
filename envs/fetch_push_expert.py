"""A scripted expert for gymnasium-robotics' ``FetchPush-v4``, as a policy function.

It is an example of the ``expert=module:callable`` contract (:mod:`drlr.envs.callable_expert`)::

    drlr demos record env=gym env.id=FetchPush-v4 expert=drlr.envs.fetch_push_expert:push n=20

It reads the flat observation of ``env=gym`` (Dict entries in gymnasium's order, docs/envs/gym.md):
``achieved_goal [0:3]`` (the block), ``desired_goal [3:6]``, then the robot's ``observation``, of
which ``grip_pos [6:9]`` and ``object_pos [9:12]``. It goes behind the block on the line from the
goal through the block (above it while far, so it does not knock it over), lowers the closed
gripper to the block's height and pushes along that line; when the block drifts off the line it
repositions. An action of 1 moves the gripper 5 cm.
"""

from __future__ import annotations

import numpy as np

STANDOFF = 0.06  # gripper distance behind the block's centre before a push (block half-size 0.025)
HOVER = 0.06  # height above the block while moving behind it
GAIN = 10.0  # action per metre of position error (1 = 5 cm)


def push(observation: np.ndarray) -> np.ndarray:
    """The action ``[dx, dy, dz, gripper]`` for a flat ``FetchPush-v4`` observation."""
    goal, grip, block = observation[3:6], observation[6:9], observation[9:12]
    to_goal = goal[:2] - block[:2]
    dist = float(np.linalg.norm(to_goal))
    action = np.zeros(4, dtype=np.float32)
    action[3] = -1.0  # fingers closed: one solid pusher
    if dist < 0.01:
        return action
    u = to_goal / dist
    rel = grip[:2] - block[:2]
    along = float(rel @ u)
    lateral = float(np.linalg.norm(rel - along * u))
    behind = block[:2] - STANDOFF * u
    if along < -0.03 and lateral < 0.015 and abs(grip[2] - block[2]) < 0.02:
        target_xy = block[:2] + u * min(dist, 0.05)  # in position: push along the line
        target_z = block[2]
    else:
        target_xy = behind
        near = np.linalg.norm(grip[:2] - behind) < 0.015
        target_z = block[2] if near else block[2] + HOVER
    action[:2] = GAIN * (target_xy - grip[:2])
    action[2] = GAIN * (target_z - grip[2])
    return np.clip(action, -1.0, 1.0)
