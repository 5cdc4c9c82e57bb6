"""``collector=ray``: TorchRL's RayCollector on a local Ray cluster of 2 CPUs started here.

A DRLR run on Pendulum (200 frames, 2 remote workers) checks after every weight update that each
worker's policy (actor, reference, target critic parameters, demo states and the selector's
cached demo-side value) hashes to the learner's, and that the hash changes between rounds (the
weights shipped are the updated ones). A worker whose weights were not shipped is detected.
"""

from __future__ import annotations

import pytest
import torch
from conftest import FAST
from pendulum_demos import write_pendulum_demos

from drlr.config import compose
from drlr.run.training import TrainingRun

ray = pytest.importorskip("ray", reason="pip install 'drlr[ray]'")

TRAIN = [
    *FAST,
    "env=pendulum",
    "algo=drlr",
    "logger=csv",
    "collector=ray",
    "collector.num_workers=2",
    "collector.verify_weights=true",
    "collector.frames_per_batch=50",
    "init_random_frames=50",
    "algo.demo_batch_size=8",
    "algo.compare_batch_size=8",
    "ref.steps=20",
    "eval.interval=0",
    "reference.eval_episodes=0",
    "checkpoint.interval=200",
    "log_interval=100",
    "total_frames=200",
]


@pytest.fixture(scope="module")
def local_cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_workers_act_with_the_updated_selector(local_cluster, tmp_path):
    from drlr.collectors.ray import policy_hash

    demos = write_pendulum_demos(tmp_path / "demos.npz")
    run = TrainingRun(compose([*TRAIN, f"demos.path={demos}", f"run_dir={tmp_path / 'run'}"]))
    result = run.train()
    assert result["frames"] == 200
    checks = run.collector.weight_checks
    # the first sync, then one per update round (rounds after the 50 random frames)
    assert len(checks) >= 4, checks
    for learner, workers in checks:
        assert workers == [learner, learner]
    learners = [learner for learner, _ in checks]
    assert len(set(learners[1:])) == len(learners) - 1  # every round shipped new weights
    assert learners[-1] == policy_hash(run.algorithm.exploration_policy)
    selector = run.algorithm.exploration_policy
    assert "demo_value" in dict(selector.named_buffers()) and not torch.isnan(selector.demo_value)


def test_stale_worker_weights_are_detected(local_cluster):
    from drlr.collectors import make_collector
    from drlr.collectors.ray import policy_hash
    from drlr.envs import EnvFactory
    from drlr.modules.nets import make_sac_actor

    env_fn = EnvFactory({"name": "Pendulum-v1", "max_episode_steps": 50})
    env = env_fn()
    actor = make_sac_actor(3, env.action_spec_unbatched)
    env.close()
    cfg = {"kind": "ray", "num_workers": 2, "frames_per_batch": 20, "verify_weights": True}
    collector = make_collector(cfg, env_fn, actor, total_frames=40)
    try:
        before = policy_hash(actor)
        assert collector.worker_policy_hashes() == [before, before]
        with torch.no_grad():
            next(actor.parameters()).add_(1.0)  # a learner update not shipped yet
        assert collector.worker_policy_hashes() == [before, before] != [policy_hash(actor)] * 2
        collector.update_policy_weights_()
        assert collector.worker_policy_hashes() == [policy_hash(actor)] * 2
    finally:
        collector.shutdown()


SWEEP_CELL = [
    "env=pendulum",
    "algo=sac",
    "total_frames=200",
    "checkpoint.interval=100",
    "eval.interval=200",
    "eval.episodes=1",
    "log_interval=100",
    "logger=csv",
    *FAST,
]


def test_a_sweep_through_the_ray_launcher_completes_and_reports(local_cluster, tmp_path, capsys):
    from drlr.cli import main
    from drlr.sweep.record import cell_state, checkpoint_frames

    sweep_dir = tmp_path / "sweep"
    args = ["train", "-m", "seed=1,2", *SWEEP_CELL, "hydra/launcher=ray", "sweep.jobs=2"]
    assert main([*args, f"sweep.dir={sweep_dir}"]) == 0, capsys.readouterr()
    out = capsys.readouterr().out
    assert "2 of 2 cells complete" in out and out.count("complete on ray") == 2, out
    for cell in ("1", "2"):
        assert cell_state(sweep_dir / cell) == "complete"
        assert checkpoint_frames(sweep_dir / cell) == 200
        assert " fresh on ray " in (sweep_dir / "logs" / f"{cell}.log").read_text()
    # run again: both cells are complete, nothing is redone
    assert main([*args, f"sweep.dir={sweep_dir}"]) == 0
    assert "2 complete, 0 to resume, 0 to start" in capsys.readouterr().out
    assert main(["report", str(sweep_dir), f"out={tmp_path / 'report'}"]) == 0
    report = capsys.readouterr().out
    assert "report written to" in report, report
