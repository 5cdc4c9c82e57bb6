"""Learning test: DRLR reaches the MountainCar flag within a small seeded budget, plain SAC does not.

MountainCarContinuous-v0 pays +100 only at the flag (and -0.1 a^2 per step): SAC's exploration
rarely gets there, while DRLR, acting with a BC reference policy trained on five scripted-expert
demos whenever its target critic rates the reference higher on demo states (eq. action_seclect),
collects successful episodes from the start. Both runs use the same seed, budget, networks and
update ratio. The short version runs in CI; ``-m slow`` runs the long one (three seeds, more
frames, and the RL policy's own evaluation success).
"""

import pytest

from drlr.config import compose
from drlr.demos import record_demos
from drlr.trainer import TrainingRun

ENV = {
    "name": "MountainCarContinuous-v0",
    "max_episode_steps": 999,
    "num_envs": 1,
    "success_on_termination": True,
    "task_defaults": {},
}


@pytest.fixture(scope="module")
def expert_demos(tmp_path_factory):
    path = tmp_path_factory.mktemp("demos") / "mountain_car"
    record_demos(ENV, 5, path, seed=0)
    return path


def _run(algo, frames, seed, run_dir, demos, eval_episodes=0):
    overrides = [
        f"algo={algo}",
        "env=mountain_car",
        f"total_frames={frames}",
        f"seed={seed}",
        f"run_dir={run_dir}",
        "init_random_frames=500",
        "logger=csv",
        "progress=false",
        "checkpoint.interval=0",
        f"eval.interval={frames if eval_episodes else 0}",
        f"eval.episodes={max(eval_episodes, 1)}",
        "collector.frames_per_batch=250",
        "algo.actor_net.hidden=[64,64]",
        "algo.critic_net.hidden=[64,64]",
    ]
    if algo == "drlr":
        overrides += [f"demos.path={demos}", "ref.steps=500", "demos.prefill_replay=128"]
    return TrainingRun(compose(overrides)).train()


def _report(name, result):
    line = f"{name}: {result['train_successes']}/{result['train_episodes']} training episodes reached the flag"
    if result["eval"]:
        line += f", eval success {result['eval'].get('eval/success')}, eval return {result['eval'].get('eval/return'):.1f}"
    print(line)


def test_drlr_reaches_the_goal_where_sac_does_not(tmp_path, expert_demos):
    drlr = _run("drlr", 3000, 0, tmp_path / "drlr", expert_demos)
    sac = _run("sac", 3000, 0, tmp_path / "sac", expert_demos)
    _report("drlr", drlr)
    _report("sac", sac)
    assert drlr["train_successes"] >= 10 and drlr["train_successes"] >= 0.8 * drlr["train_episodes"]
    assert sac["train_successes"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("seed", [10, 11, 12])
def test_drlr_long_run_rl_policy_succeeds_alone(tmp_path, expert_demos, seed):
    drlr = _run("drlr", 15000, seed, tmp_path / "drlr", expert_demos, eval_episodes=5)
    sac = _run("sac", 15000, seed, tmp_path / "sac", expert_demos, eval_episodes=5)
    _report(f"drlr seed {seed}", drlr)
    _report(f"sac seed {seed}", sac)
    assert drlr["eval"]["eval/success"] >= 0.8  # the RL policy pi alone, deterministic
    assert drlr["train_successes"] > sac["train_successes"]
