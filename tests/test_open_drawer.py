"""Open-drawer env: specs, the joint-convention derivation, reset, dynamics and the reward terms
against hand-set MuJoCo states (REFERENCE.md section 2)."""

# ruff: noqa: E402  (MUJOCO_GL must be set before mujoco is imported)
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest
import torch
import yaml
from torchrl.envs.utils import check_env_specs

from drlr import DrlrError
from drlr.envs import make_env
from drlr.envs import open_drawer_model as om
from drlr.envs.open_drawer import OpenDrawerEnv, make_open_drawer_env

CONFIG = os.path.join(os.path.dirname(__file__), "..", "configs", "env", "open_drawer.yaml")
BASE = np.array([[-1.0, 0, 0, 1.0], [0, -1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
# Closed drawer grasp point: cabinet (0, 0, 0.4) + drawer joint (0.0515, 0, 0.3172) + (0.3, 0.01, 0).
DRAWER_GRASP_CLOSED = np.array([0.3515, 0.01, 0.7172])
FACING = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # forward -x, up +z


@pytest.fixture(scope="module")
def env():
    e = OpenDrawerEnv(num_envs=1, seed=0)
    yield e
    e.close()


def solve_ik(env, site, pos, rot, fingers=0.04, drawer=0.0, iters=200):
    """Joint angles putting ``site`` at (pos, rot), by Gauss-Newton on MuJoCo's Jacobians."""
    m, d = env.model, mujoco.MjData(env.model)
    qadr, dadr, sid = env._qadr, env._dadr, m.site(site).id
    q = om.DEFAULT_QPOS.copy()
    for _ in range(iters):
        d.qpos[qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jp, jr, sid)
        quat, err_r = np.zeros(4), np.zeros(3)
        mujoco.mju_mat2Quat(quat, (rot @ d.site_xmat[sid].reshape(3, 3).T).ravel())
        mujoco.mju_quat2Vel(err_r, quat, 1.0)
        err = np.r_[pos - d.site_xpos[sid], err_r]
        jac = np.vstack([jp[:, dadr[:7]], jr[:, dadr[:7]]])
        q[:7] += jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(6), err)
    assert np.linalg.norm(err) < 1e-6
    q[7:] = fingers
    return q


def hand_set(env, q, drawer=0.0, action=None):
    env.reset()
    env.set_state(q, drawer_pos=drawer)
    return env.state_tensordict(action)


def test_check_env_specs_single_and_batched():
    for n in (1, 3):
        e = OpenDrawerEnv(num_envs=n, seed=1)
        check_env_specs(e)
        assert e.observation_spec["observation"].shape[-1] == 23
        assert e.action_spec.shape[-1] == 9 and float(e.action_spec.space.low.min()) == -1.0
        e.close()


def test_factory_with_the_shipped_config():
    cfg = yaml.safe_load(open(CONFIG))
    assert cfg["task_defaults"] == {
        "replay_capacity": 300000,
        "alpha_init": 0.1,
        "fixed_alpha": False,
        "ref": {"input_noise": 0.03, "ensemble": 5},
    }
    e = make_env(cfg, seed=3)
    check_env_specs(e)
    td = e.rollout(4)
    assert td["next", "observation"].dtype == torch.float32
    assert td["next", "step_count"].view(-1).tolist() == [1, 2, 3, 4]
    assert OpenDrawerEnv.task_metrics == ("drawer_opening",)
    e.close()


def test_bad_options_raise_one_line_errors():
    with pytest.raises(DrlrError, match="'colour'"):
        make_open_drawer_env(colour="red")
    with pytest.raises(DrlrError, match="dense"):
        make_open_drawer_env(reward="shaped")
    with pytest.raises(DrlrError, match="render_geoms"):
        make_open_drawer_env(render_geoms="wire")


def test_joint_offset_reproduces_the_urdf_link_poses(env):
    """q_mujoco = q_urdf + JOINT_OFFSET puts link7 where the IsaacGym URDF puts it."""
    rng = np.random.default_rng(0)
    d = mujoco.MjData(env.model)
    link7 = env.model.body(om.LINK7).id
    samples = [om.URDF_DEFAULT_QPOS] + [rng.uniform(om.URDF_LOWER, om.URDF_UPPER) for _ in range(5)]
    for q_urdf in samples:
        d.qpos[env._qadr] = q_urdf + om.JOINT_OFFSET
        mujoco.mj_kinematics(env.model, d)
        expected = BASE @ om.urdf_link7_pose(q_urdf)
        np.testing.assert_allclose(d.xpos[link7], expected[:3, 3], atol=2e-3)
        np.testing.assert_allclose(d.xmat[link7].reshape(3, 3), expected[:3, :3], atol=3e-3)
    np.testing.assert_allclose(om.JOINT_LOWER[5:7], [-1.5875, -3.6827], atol=1e-4)


def test_reset_noise_clamp_targets_and_seeds():
    e = OpenDrawerEnv(num_envs=4, seed=7)
    first = [e.reset() for _ in range(5)]
    for td in first:
        q = td["joint_pos"].double().numpy()
        assert np.all(np.abs(q - om.DEFAULT_QPOS) <= 0.125 + 1e-6)
        assert np.all(q >= om.JOINT_LOWER - 1e-6) and np.all(q <= om.JOINT_UPPER + 1e-6)
        torch.testing.assert_close(td["joint_target"], td["joint_pos"])
        assert torch.all(td["drawer_opening"] == 0) and torch.all(td["observation"][:, 9:18] == 0)
        assert all(d.ncon == 0 for d in e.datas)  # nothing starts in penetration
    e.set_seed(7)
    again = [e.reset() for _ in range(5)]
    for a, b in zip(first, again, strict=True):
        torch.testing.assert_close(a["observation"], b["observation"])
    assert not torch.equal(first[0]["observation"][0], first[0]["observation"][1])
    e.close()


def test_partial_reset_leaves_other_envs_alone():
    e = OpenDrawerEnv(num_envs=2, seed=0)
    td = e.reset()
    td = e.rand_step(td)["next"]
    before = td["joint_pos"].clone()
    td["_reset"] = torch.tensor([[False], [True]])
    out = e.reset(td)
    torch.testing.assert_close(out["joint_pos"][0], before[0])
    assert out["episode_step"].view(-1).tolist() == [1, 0]
    e.close()


def test_observation_of_a_hand_set_state(env):
    """Joint scaling, velocity scaling, grasp-point difference and drawer entries."""
    q = om.JOINT_LOWER.copy()
    q[0], q[3], q[7] = om.JOINT_UPPER[0], 0.5 * (om.JOINT_LOWER[3] + om.JOINT_UPPER[3]), 0.04
    q[[1, 2, 4, 5, 6]] = om.DEFAULT_QPOS[[1, 2, 4, 5, 6]]
    env.reset()
    qvel = np.arange(9) * 0.1
    env.set_state(q, drawer_pos=0.2, qvel=qvel)
    env.datas[0].qvel[env._drawer_dadr] = 0.3
    obs = env.state_tensordict()["observation"].double().numpy()
    np.testing.assert_allclose(obs[[0, 3, 7, 8]], [1.0, 0.0, 1.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(obs[9:18], 0.1 * qvel, atol=1e-6)
    np.testing.assert_allclose(obs[21:23], [0.2, 0.3], atol=1e-6)
    # hand grasp point from the URDF chain: link7 frame + (0, 0.04, 0.1654)
    link7 = BASE @ om.urdf_link7_pose(q - om.JOINT_OFFSET)
    hand = link7[:3, :3] @ np.array([0.0, 0.04, 0.1654]) + link7[:3, 3]
    drawer = DRAWER_GRASP_CLOSED + np.array([0.2, 0.0, 0.0])
    np.testing.assert_allclose(obs[18:21], drawer - hand, atol=3e-3)


def test_reward_with_the_hand_at_a_known_offset(env):
    offset = np.array([0.1, 0.0, 0.0])
    q = solve_ik(env, om.HAND_GRASP_SITE, DRAWER_GRASP_CLOSED + offset, FACING)
    action = np.full(9, 0.5)
    td = hand_set(env, q, action=action)
    np.testing.assert_allclose(td["observation"][18:21].numpy(), -offset, atol=1e-5)
    assert td["reward_dist"].item() == pytest.approx(2.0 / (1.0 + 0.01) ** 2, abs=1e-4)
    assert td["reward_rot"].item() == pytest.approx(0.5, abs=1e-4)  # both axes aligned
    assert td["reward_action"].item() == pytest.approx(-0.01 * 9 * 0.25, abs=1e-6)
    assert td["reward_open"].item() == 0 and td["reward_bonus"].item() == 0
    terms = sum(td[k].item() for k in ("reward_dist", "reward_rot", "reward_around"))
    terms += td["reward_finger"].item() + td["reward_action"].item()
    assert td["reward"].item() == pytest.approx(terms, abs=1e-5)
    close = hand_set(env, solve_ik(env, om.HAND_GRASP_SITE, DRAWER_GRASP_CLOSED, FACING))
    assert close["reward_dist"].item() == pytest.approx(4.0, abs=1e-3)  # doubled at d <= 0.02


def test_reward_with_fingers_around_the_handle_and_drawer_open(env):
    """TCP on the grasp height, fingers 0.01 m open: left finger above, right below."""
    for drawer in (0.2, 0.3):
        target = DRAWER_GRASP_CLOSED + np.array([drawer + 0.005, 0.0, 0.0])
        td = hand_set(env, solve_ik(env, om.TCP_SITE, target, FACING, 0.01), drawer=drawer)
        assert td["reward_around"].item() == pytest.approx(0.25 * 0.5)
        assert td["reward_finger"].item() == pytest.approx(5.0 * (0.03 + 0.03), abs=1e-4)
        assert td["reward_open"].item() == pytest.approx(7.5 * drawer * 1.5, abs=1e-6)
        bonus = 0.5 + (0.5 if drawer > 0.2 else 0.0)
        assert td["reward_bonus"].item() == pytest.approx(bonus)
        assert td["drawer_opening"].item() == pytest.approx(drawer)
        assert td["bad_style"].item() == 0 and not td["success"].item()
    flipped = FACING @ np.diag([-1.0, -1.0, 1.0])  # rolled by pi: left finger below
    td = hand_set(env, solve_ik(env, om.TCP_SITE, DRAWER_GRASP_CLOSED, flipped, 0.01))
    assert td["reward_around"].item() == 0 and td["reward_finger"].item() == 0
    assert td["reward_rot"].item() == pytest.approx(0.0, abs=1e-4)  # c1 = 1, c2 = -1


def test_bad_style_pose_gets_minus_one(env):
    """Fingers more than 0.04 m behind the grasp point along x: reward = -1."""
    tcp = DRAWER_GRASP_CLOSED + np.array([0.2 - 0.13, 0.0, 0.1])
    td = hand_set(env, solve_ik(env, om.TCP_SITE, tcp, FACING), drawer=0.2)
    lf = env.datas[0].xpos[env._lfinger]
    assert lf[0] < DRAWER_GRASP_CLOSED[0] + 0.2 - 0.04
    assert td["bad_style"].item() == 1 and td["reward"].item() == -1.0


def test_sparse_reward_drops_only_the_distance_term(env):
    q = solve_ik(env, om.HAND_GRASP_SITE, DRAWER_GRASP_CLOSED + [0.15, 0.05, 0.05], FACING)
    sparse = OpenDrawerEnv(seed=0, reward="sparse")
    dense_td, sparse_td = hand_set(env, q, drawer=0.1), hand_set(sparse, q, drawer=0.1)
    assert dense_td["reward_dist"].item() > 1.9 and sparse_td["reward_dist"].item() == 0
    diff = dense_td["reward"].item() - sparse_td["reward"].item()
    assert diff == pytest.approx(dense_td["reward_dist"].item(), abs=1e-5)
    sparse.close()


def test_actions_accumulate_into_clamped_targets(env):
    td = env.reset()
    start = td["joint_target"].double().numpy()
    td["action"] = torch.ones(9)
    td = env.step(td)["next"]
    expected = np.clip(start + np.r_[[0.125] * 7, [0.0125] * 2], om.JOINT_LOWER, om.JOINT_UPPER)
    np.testing.assert_allclose(td["joint_target"].double().numpy(), expected, atol=1e-6)
    td["action"] = torch.zeros(9)
    td2 = env.step(td)["next"]
    torch.testing.assert_close(td2["joint_target"], td["joint_target"])
    assert not torch.allclose(td2["joint_pos"], td["joint_pos"])  # the drives move towards them


def test_success_is_sticky_and_absorbing_by_default(env):
    """Drawer past 0.39 m: success, the episode goes on; success stays set until the next reset."""
    env.reset()
    env.set_state(om.DEFAULT_QPOS, drawer_pos=0.395)
    td = env.step(env.state_tensordict().set("action", torch.zeros(9)))["next"]
    assert td["success"].item() and not td["terminated"].item() and not td["done"].item()
    env.set_state(om.DEFAULT_QPOS, drawer_pos=0.1)  # closed again within the same episode
    td = env.step(td.set("action", torch.zeros(9)))["next"]
    assert td["success"].item() and td["drawer_opening"].item() < 0.2
    assert not env.reset()["success"].item()
    traj = env.rollout(600, break_when_any_done=True)  # random actions, drawer closed
    assert traj.shape[-1] == 500
    assert traj["next", "truncated"][-1].item() and not traj["next", "terminated"].any()
    assert not traj["next", "done"][:-1].any() and not traj["next", "success"].any()


def test_terminate_rule_ends_the_episode_at_success():
    e = OpenDrawerEnv(seed=0, success_rule="terminate")
    e.reset()
    e.set_state(om.DEFAULT_QPOS, drawer_pos=0.395)
    td = e.step(e.state_tensordict().set("action", torch.zeros(9)))["next"]
    assert td["success"].item() and td["terminated"].item() and not td["truncated"].item()
    e.set_state(om.DEFAULT_QPOS, drawer_pos=0.38)
    assert not e.state_tensordict()["terminated"].item()
    e.close()
    with pytest.raises(DrlrError, match="success_rule"):
        make_open_drawer_env(success_rule="bonus")


def test_render_frames(env):
    env.reset()
    frame = env.render()
    assert frame.shape == (84, 84, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # a scene, not a blank buffer
    big = OpenDrawerEnv(num_envs=2, render_width=160, render_height=120, render_geoms="collision")
    big.reset()
    assert big.render(index=1).shape == (120, 160, 3)
    with pytest.raises(DrlrError, match="render index"):
        big.render(index=2)
    big.close()
    assert big._renderer is None
