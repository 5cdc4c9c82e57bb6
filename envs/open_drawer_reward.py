"""Dense reward of IsaacGymEnvs FrankaCabinet (``compute_franka_reward``), term by term, in numpy.

Every function takes arrays with a leading batch dimension ``n`` and returns ``(n,)`` arrays. The
terms are returned already weighted, so that the reward is their sum unless the "bad style" rule
replaces it by -1 (REFERENCE.md section 2; the paper's sparse variant sets the distance gain to 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Names of the weighted terms written to the tensordict, in this order; reward = sum of them
# unless ``bad_style`` is 1, in which case reward = -1.
TERM_KEYS = (
    "reward_dist",
    "reward_rot",
    "reward_around",
    "reward_open",
    "reward_finger",
    "reward_action",
    "reward_bonus",
    "bad_style",
)


@dataclass(frozen=True)
class RewardScales:
    """The original's reward constants (``cfg/task/FrankaCabinet.yaml``)."""

    dist: float = 2.0  # distRewardScale (0 in the paper's sparse variant)
    rot: float = 0.5  # rotRewardScale
    around: float = 0.25  # aroundHandleRewardScale
    open: float = 7.5  # openRewardScale
    finger: float = 5.0  # fingerDistRewardScale
    action: float = 0.01  # actionPenaltyScale
    dist_x_offset: float = 0.04  # distX_offset: how far a finger may pass the handle along -x


def dist_term(hand_grasp: np.ndarray, drawer_grasp: np.ndarray) -> np.ndarray:
    """(1 / (1 + d^2))^2 with d the grasp-point distance, doubled when d <= 0.02 m."""
    d = np.linalg.norm(hand_grasp - drawer_grasp, axis=-1)
    r = (1.0 / (1.0 + d**2)) ** 2
    return np.where(d <= 0.02, 2.0 * r, r)


def rot_term(forward: np.ndarray, inward: np.ndarray, up: np.ndarray, drawer_up: np.ndarray):
    """0.5 (sign(c1) c1^2 + sign(c2) c2^2), c1 = <forward, inward>, c2 = <up, drawer up>."""
    c1 = np.sum(forward * inward, axis=-1)
    c2 = np.sum(up * drawer_up, axis=-1)
    return 0.5 * (np.sign(c1) * c1**2 + np.sign(c2) * c2**2)


def around_term(lfinger: np.ndarray, rfinger: np.ndarray, drawer_grasp: np.ndarray) -> np.ndarray:
    """0.5 if the left finger is above the drawer grasp point and the right one below, else 0."""
    return np.where(_around(lfinger, rfinger, drawer_grasp), 0.5, 0.0)


def finger_term(lfinger: np.ndarray, rfinger: np.ndarray, drawer_grasp: np.ndarray) -> np.ndarray:
    """(0.04 - |lf_z - h_z|) + (0.04 - |rf_z - h_z|) under the "around" condition, else 0."""
    hz = drawer_grasp[:, 2]
    r = (0.04 - np.abs(lfinger[:, 2] - hz)) + (0.04 - np.abs(rfinger[:, 2] - hz))
    return np.where(_around(lfinger, rfinger, drawer_grasp), r, 0.0)


def bad_style(lfinger: np.ndarray, rfinger: np.ndarray, drawer_grasp: np.ndarray, offset: float):
    """True where either finger is more than ``offset`` behind the drawer grasp point along x."""
    limit = drawer_grasp[:, 0] - offset
    return (lfinger[:, 0] < limit) | (rfinger[:, 0] < limit)


def _around(lfinger: np.ndarray, rfinger: np.ndarray, drawer_grasp: np.ndarray) -> np.ndarray:
    hz = drawer_grasp[:, 2]
    return (lfinger[:, 2] > hz) & (rfinger[:, 2] < hz)


def reward_terms(state: dict[str, np.ndarray], action: np.ndarray, scales: RewardScales):
    """Weighted terms of ``TERM_KEYS`` from the grasp frames, finger positions and drawer opening.

    ``state`` holds ``hand_grasp``, ``drawer_grasp``, ``forward``, ``up``, ``inward``,
    ``drawer_up``, ``lfinger``, ``rfinger`` (n, 3) and ``drawer_pos`` (n,).
    """
    s = state
    around = around_term(s["lfinger"], s["rfinger"], s["drawer_grasp"])
    opening = s["drawer_pos"]
    bonus = (
        np.where(opening > 0.01, 0.5, 0.0)
        + np.where(opening > 0.2, around, 0.0)
        + np.where(opening > 0.39, 2.0 * around, 0.0)
    )
    return {
        "reward_dist": scales.dist * dist_term(s["hand_grasp"], s["drawer_grasp"]),
        "reward_rot": scales.rot * rot_term(s["forward"], s["inward"], s["up"], s["drawer_up"]),
        "reward_around": scales.around * around,
        "reward_open": scales.open * (opening * around + opening),
        "reward_finger": scales.finger * finger_term(s["lfinger"], s["rfinger"], s["drawer_grasp"]),
        "reward_action": -scales.action * np.sum(action**2, axis=-1),
        "reward_bonus": bonus,
        "bad_style": bad_style(
            s["lfinger"], s["rfinger"], s["drawer_grasp"], scales.dist_x_offset
        ).astype(np.float64),
    }


def total_reward(terms: dict[str, np.ndarray]) -> np.ndarray:
    """Sum of the weighted terms, or -1 where ``bad_style`` is set."""
    total = sum(terms[k] for k in TERM_KEYS if k != "bad_style")
    return np.where(terms["bad_style"] > 0.5, -1.0, total)
