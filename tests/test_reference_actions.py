"""mu(s') stored with the transitions: the losses read it where a batch holds it, the trainer
writes it into the replay buffer and the demo storage, and a run without a rule has none."""

from __future__ import annotations

import pytest
import torch
from conftest import FAST
from fixed_nets import HEADS, Const, batch, critic
from pendulum_demos import write_pendulum_demos
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded

from drlr.config import compose
from drlr.data import DemoStorage, make_online_replay
from drlr.data.reference_actions import (
    NEXT_REF_ACTION,
    StoreReferenceActions,
    holds_reference_actions,
    reference_actions,
)
from drlr.losses import DRLRLoss, IBRLLoss
from drlr.modules.nets import NetConfig, make_deterministic_actor, make_sac_actor
from drlr.run.training import TrainingRun
from drlr.selection import reference_action

SPEC = Bounded(-torch.ones(1), torch.ones(1), (1,))
MU = 0.25


def const(value: float) -> TensorDictModule:
    return TensorDictModule(Const(value), in_keys=["observation"], out_keys=["action"])


def drlr_loss(rule: str, mu: float) -> DRLRLoss:
    torch.manual_seed(0)
    actor = make_sac_actor(2, SPEC, NetConfig(hidden=(8,)))
    kw = {"alpha_init": 0.5, "fixed_alpha": True}
    loss = DRLRLoss(actor, [critic(*h) for h in HEADS], const(mu), rule=rule, **kw)
    loss.make_value_estimator(gamma=0.9)
    return loss


def ibrl_loss(mu: float) -> IBRLLoss:
    torch.manual_seed(0)
    actor = make_deterministic_actor(2, SPEC, NetConfig(hidden=(8,)))
    kw = {"policy_noise": 0.0, "noise_clip": 0.5, "action_spec": SPEC}
    loss = IBRLLoss(actor, [critic(*h) for h in HEADS], const(mu), rule="ibrl", **kw)
    loss.make_value_estimator(gamma=0.9)
    return loss


def target(make, mu: float, stored: float | None) -> torch.Tensor:
    loss, td = make(mu), batch()
    if stored is not None:
        td.set(NEXT_REF_ACTION, torch.full((6, 1), stored))
    torch.manual_seed(3)
    loss(td)
    return loss._last_target


MAKERS = {
    "drlr": lambda mu: drlr_loss("drlr", mu),
    "drlr_per_sample": lambda mu: drlr_loss("drlr_per_sample", mu),
    "ibrl": ibrl_loss,
}


@pytest.mark.parametrize("rule", sorted(MAKERS))
def test_losses_read_the_stored_reference_action(rule):
    make = MAKERS[rule]
    computed = target(make, MU, None)
    # the stored mu(s') gives the same target as mu computed in the loss ...
    assert torch.equal(target(make, MU, MU), computed)
    # ... and it is what the loss uses: a stored -0.75 acts as a reference that outputs -0.75
    torch.testing.assert_close(target(make, MU, -0.75), target(make, -0.75, None))
    assert not torch.equal(target(make, MU, -0.75), computed)


def test_demo_side_reads_the_demo_rows_stored_action():
    # only the demo rows' stored action changes: the drlr batch decision (and so the target) moves
    loss, td = drlr_loss("drlr", MU), batch()
    stored = torch.full((6, 1), MU)
    stored[4:] = 1.0  # Q' of these heads rises with a on head 0 and falls on head 1
    td.set(NEXT_REF_ACTION, stored)
    torch.manual_seed(3)
    loss(td)
    got = float(loss._last_bootstrap["bootstrap_q_ref"])
    plain = drlr_loss("drlr", 1.0)  # a reference that outputs 1.0 everywhere
    torch.manual_seed(3)
    plain(batch())
    assert got == pytest.approx(float(plain._last_bootstrap["bootstrap_q_ref"]))


def test_store_hook_and_replay_detection(tmp_path):
    ref = make_deterministic_actor(2, Bounded(-2 * torch.ones(1), 2 * torch.ones(1), (1,)))
    obs = torch.randn(300, 2)
    torch.testing.assert_close(reference_actions(ref, obs, rows=128), reference_action(ref, obs))
    replay = make_online_replay(100, 0.0, 0.4, tmp_path / "scratch")
    assert not holds_reference_actions(replay)  # empty
    store = StoreReferenceActions(ref)
    rows = batch()
    replay.extend(store(rows.clone()))
    assert holds_reference_actions(replay)
    stored = replay._storage._storage[:6]
    torch.testing.assert_close(
        stored[NEXT_REF_ACTION], reference_action(ref, rows["next", "observation"])
    )
    store.enabled = False
    assert NEXT_REF_ACTION not in store(rows.clone()).keys(True, True)
    plain = make_online_replay(100, 0.0, 0.4, tmp_path / "scratch2")
    plain.extend(rows)
    assert not holds_reference_actions(plain)
    demos = DemoStorage(rows, {NEXT_REF_ACTION: torch.ones(6, 1)})
    assert torch.equal(demos.demos[NEXT_REF_ACTION], torch.ones(6, 1))


def _run(tmp_path, algo: str) -> TrainingRun:
    write_pendulum_demos(tmp_path / "demos.npz")
    overrides = [
        *FAST,
        "env=pendulum",
        f"algo={algo}",
        "logger=csv",
        "collector.frames_per_batch=50",
        "init_random_frames=50",
        "total_frames=100",
        "ref.steps=5",
        "reference.eval_episodes=0",
        "eval.interval=0",
        "checkpoint.interval=0",
        "log_interval=100",
        "algo.demo_batch_size=8",
        *(["algo.compare_batch_size=8"] if algo != "rlpd" else []),
        f"demos.path={tmp_path / 'demos.npz'}",
        f"run_dir={tmp_path / algo}",
    ]
    run = TrainingRun(compose(overrides))
    run.train()
    return run


@pytest.mark.parametrize("algo", ["drlr", "ibrl"])
def test_trainer_stores_mu_of_the_next_states(tmp_path, algo):
    run = _run(tmp_path, algo)
    ref = run.algorithm.loss.reference
    rows = run.replay._storage._storage[: len(run.replay)]
    assert len(run.replay) >= 100 and holds_reference_actions(run.replay)  # + prefilled demos
    torch.testing.assert_close(
        rows[NEXT_REF_ACTION], reference_action(ref, rows["next", "observation"])
    )
    demos = run.demo_storage.demos
    torch.testing.assert_close(
        demos[NEXT_REF_ACTION], reference_action(ref, demos["next", "observation"])
    )


def test_runs_without_a_selection_rule_store_nothing(tmp_path):
    run = _run(tmp_path, "rlpd")
    assert len(run.replay) and not holds_reference_actions(run.replay)
    assert NEXT_REF_ACTION not in run.demo_storage.demos.keys(True, True)
