"""A scripted expert for gymnasium's MuJoCo ``Reacher-v5``, as a policy function.

An example of the ``expert=module:callable`` contract (docs/envs/gym.md)::

    drlr demos record env=gym env.id=Reacher-v5 expert=drlr.envs.reacher_expert:reach n=20

The observation (10 entries) holds cos and sin of both joint angles ``[0:4]``, the target ``[4:6]``,
the joint velocities ``[6:8]`` and fingertip minus target ``[8:10]``. The expert solves the planar
two-link arm's inverse kinematics for the target (links 0.1 m and 0.11 m; of the two elbow
solutions, the one nearer the current angles) and drives the joints there with a PD controller,
``K_p (q* - q) - K_d qdot``, clipped to the action box.
"""

from __future__ import annotations

import numpy as np

LINKS = (0.1, 0.11)  # arm and forearm lengths to the fingertip (Reacher's MJCF)
KP, KD = (
    0.5,
    0.1,
)  # torque per radian of joint error, per rad/s of joint velocity (tuned on 30 episodes)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def joint_target(target: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The joint angles that put the fingertip on ``target``, nearest ``q`` (clamped to reach)."""
    l1, l2 = LINKS
    d2 = float(np.clip(target @ target, (l1 - l2) ** 2, (l1 + l2) ** 2))
    cos_elbow = np.clip((d2 - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0)
    best = None
    for elbow in (np.arccos(cos_elbow), -np.arccos(cos_elbow)):
        shoulder = np.arctan2(target[1], target[0]) - np.arctan2(
            l2 * np.sin(elbow), l1 + l2 * np.cos(elbow)
        )
        candidate = np.array([shoulder, elbow])
        if best is None or np.abs(_wrap(candidate - q)).sum() < np.abs(_wrap(best - q)).sum():
            best = candidate
    return best


def reach(observation: np.ndarray) -> np.ndarray:
    """The torques ``[tau_1, tau_2]`` for a ``Reacher-v5`` observation."""
    c1, c2, s1, s2 = observation[0:4]
    q = np.array([np.arctan2(s1, c1), np.arctan2(s2, c2)])
    target, qdot = observation[4:6], observation[6:8]
    torque = KP * _wrap(joint_target(target, q) - q) - KD * qdot
    return np.clip(torque, -1.0, 1.0).astype(np.float32)
