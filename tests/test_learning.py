"""Learning test: on MountainCarContinuous-v0 (sparse +100 at the flag) with 5 scripted-expert demos,
DRLR reaches the flag within a small seeded budget where plain SAC without demos does not.

Both runs use the trainer's public API (``drlr.config.compose`` + ``drlr.run.training.train``), the same
seed, the same env-frame budget and the same network sizes; success is the evaluation success rate
(reaching the flag terminates the episode). DRLR evaluates with the hybrid policy (the selector,
deterministic), SAC with its mean action. The long version is ``benchmarks/learning_mountain_car.py``.
"""

import pytest
from omegaconf import OmegaConf

from drlr.config import compose
from drlr.demos import record_demos
from drlr.run.training import train

BUDGET = [
    "env=mountain_car",
    "total_frames=1600",
    "init_random_frames=1000",
    "collector.frames_per_batch=200",
    "algo.utd=0.1",
    "algo.batch_size=64",
    "algo.actor_net.hidden=[32,32]",
    "algo.critic_net.hidden=[32,32]",
    "eval.interval=100000",
    "eval.episodes=2",
    "checkpoint.interval=100000",
    "logger=csv",
    "progress=false",
    "seed=0",
]


pytestmark = pytest.mark.usefixtures("one_thread")  # tiny networks (tests/conftest.py)


@pytest.fixture(scope="module")
def mountain_car_demos(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc") / "demos"
    env_cfg = OmegaConf.to_container(compose(["env=mountain_car"]).env, resolve=True)
    path, episodes = record_demos(env_cfg, 5, out, seed=0)
    assert all(bool(ep["next", "terminated"][-1]) for ep in episodes)  # the expert reaches the flag
    return path


def run(algo, tmp_path, *extra):
    return train(compose([*BUDGET, f"algo={algo}", f"run_dir={tmp_path / algo}", *extra]))


def test_drlr_reaches_the_flag_where_sac_does_not(mountain_car_demos, tmp_path):
    drlr = run(
        "drlr",
        tmp_path,
        f"demos.path={mountain_car_demos}",
        "demos.prefill_replay=128",
        "algo.demo_batch_size=64",
        "algo.compare_batch_size=32",
        "ref.steps=500",
        "ref.lr=3e-3",
        "ref.net.hidden=[32,32]",
    )
    sac = run("sac", tmp_path)
    d, s = drlr["eval"], sac["eval"]
    print(
        f"MountainCar, 1600 frames, seed 0: DRLR hybrid eval success {d['eval/hybrid/success']:.2f} return "
        f"{d['eval/hybrid/return']:.1f}, {drlr['train_successes']}/{drlr['train_episodes']} training episodes "
        f"at the flag; SAC eval success {s['eval/rl/success']:.2f} return {s['eval/rl/return']:.1f}, "
        f"{sac['train_successes']}/{sac['train_episodes']} training episodes at the flag"
    )
    assert d["eval/hybrid/success"] == 1.0 and d["eval/hybrid/return"] > 80
    assert s["eval/rl/success"] == 0.0 and s["eval/rl/return"] < 10
    # exploration: once updates start, DRLR's behaviour policy reaches the flag, SAC's never does
    assert drlr["train_successes"] >= 1 and sac["train_successes"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("seed", [10, 11, 12])
def test_long_run_the_rl_policy_alone_reaches_the_flag(mountain_car_demos, tmp_path, seed):
    """15k frames, 64x64 nets, UTD 1, the RL policy pi evaluated alone (deterministic)."""
    long = [
        "total_frames=15000",
        "init_random_frames=500",
        "collector.frames_per_batch=250",
        "algo.utd=1",
        "algo.batch_size=128",
        "algo.actor_net.hidden=[64,64]",
        "algo.critic_net.hidden=[64,64]",
        "eval.interval=15000",
        "eval.episodes=5",
        f"seed={seed}",
    ]
    drlr = run("drlr", tmp_path, *long, f"demos.path={mountain_car_demos}", "ref.steps=500")
    sac = run("sac", tmp_path, *long)
    for name, r in (("drlr", drlr), ("sac", sac)):
        print(
            f"{name} seed {seed}: {r['train_successes']}/{r['train_episodes']} training episodes at the flag, "
            f"eval success {r['eval']['eval/rl/success']}, eval return {r['eval']['eval/rl/return']:.1f}"
        )
    assert drlr["eval"]["eval/rl/success"] >= 0.8
    assert drlr["train_successes"] > sac["train_successes"]
