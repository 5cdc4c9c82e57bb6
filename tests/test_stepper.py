"""One gradient step: optimiser intervals, target soft-update, priorities, non-finite losses."""

from importlib.resources import files

import pytest
import torch
import yaml
from torchrl.data import Bounded

from drlr import DrlrError
from drlr.data import MixedSampler, as_transitions, make_online_replay
from drlr.losses import make_algorithm
from drlr.run.updates import AlgorithmStepper

SPEC = Bounded(-torch.ones(2), torch.ones(2), (2,))


def _algo(name, **over):
    cfg = yaml.safe_load((files("drlr.configs") / "algo" / f"{name}.yaml").read_text())
    cfg.update(over, actor_net={"hidden": [16]}, critic_net={"hidden": [16]})
    torch.manual_seed(0)
    return make_algorithm(cfg, 3, SPEC)


def _sampler(tmp_path, n=64):
    from tensordict import TensorDict

    td = TensorDict(
        {
            "observation": torch.randn(n, 3),
            "action": SPEC.rand((n,)),
            "next": {
                "observation": torch.randn(n, 3),
                "reward": torch.randn(n, 1),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
                "truncated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )
    rb = make_online_replay(n, alpha=0.6, beta=0.4, scratch_dir=tmp_path / "mm")
    rb.extend(as_transitions(td))
    return rb, MixedSampler(rb, None, batch_size=16)


def _flat(params):
    return torch.cat([p.detach().reshape(-1).clone() for p in params.flatten_keys().values()])


def test_td3_actor_steps_every_other_step_and_targets_every_step(tmp_path):
    algo = _algo("td3", actor_update_interval=2)
    _, sampler = _sampler(tmp_path)
    stepper = AlgorithmStepper(algo, sampler, grad_clip=1.0, demos_in_loss=False)
    loss = algo.loss
    actor_changes, target_changes = [], []
    for _ in range(4):
        a0, t0 = _flat(loss.actor_network_params), _flat(loss.target_qvalue_network_params)
        stepper.step(None, sampler.sample())
        actor_changes.append(not torch.equal(a0, _flat(loss.actor_network_params)))
        target_changes.append(not torch.equal(t0, _flat(loss.target_qvalue_network_params)))
    assert actor_changes == [True, False, True, False]
    assert target_changes == [True] * 4


def test_sac_step_writes_priorities_and_logs_scalars(tmp_path):
    algo = _algo("sac")
    rb, sampler = _sampler(tmp_path)
    stepper = AlgorithmStepper(algo, sampler, grad_clip=1.0, demos_in_loss=False)
    batch = sampler.sample()
    out = stepper.step(None, batch)
    assert {
        "loss_actor",
        "loss_qvalue",
        "loss_alpha",
        "grad_norm_critic",
        "grad_norm_actor",
    } <= set(out.keys())
    idx = batch["index"][0].item()
    expected = (batch["td_error"][batch["index"] == idx][-1].item() + 1e-8) ** 0.6
    assert rb.sampler._sum_tree[idx] == pytest.approx(expected, rel=1e-4)


def test_non_finite_loss_is_reported(tmp_path):
    algo = _algo("sac")
    _, sampler = _sampler(tmp_path)
    stepper = AlgorithmStepper(algo, sampler, grad_clip=1.0, demos_in_loss=False)
    batch = sampler.sample()
    batch["next", "reward"][0] = float("nan")
    stepper.step(None, batch)
    with pytest.raises(DrlrError, match="non-finite loss"):
        stepper.check_finite(123)


def test_fused_soft_update_matches_torchrl_and_survives_a_state_load():
    from torchrl.objectives import SoftUpdate

    from drlr.losses.target_update import FusedSoftUpdate

    def moved(updater_cls, load=False):
        algo = _algo("sac")
        loss = algo.loss
        updater = updater_cls(loss, tau=0.1)
        with torch.no_grad():  # sources away from their targets
            for p in loss.qvalue_network_params.flatten_keys().values():
                p.add_(1.0)
        updater.step()
        if load:  # a state load (resume) copies into the tensors the updater holds
            other = _algo("sac").loss
            with torch.no_grad():
                for p in other.target_qvalue_network_params.flatten_keys().values():
                    p.add_(2.0)
            loss.load_state_dict(other.state_dict())
            updater.step()
        return _flat(loss.target_qvalue_network_params)

    torch.testing.assert_close(moved(FusedSoftUpdate), moved(SoftUpdate))
    torch.testing.assert_close(moved(FusedSoftUpdate, True), moved(SoftUpdate, True))
    assert not torch.equal(moved(FusedSoftUpdate), moved(FusedSoftUpdate, True))


def test_delayed_actor_steps_skip_the_actor_terms_and_report_their_last_values(tmp_path):
    algo = _algo("td3", actor_update_interval=3)
    _, sampler = _sampler(tmp_path)
    stepper = AlgorithmStepper(algo, sampler, grad_clip=1.0, demos_in_loss=False)
    calls = []
    original = algo.loss.actor_loss

    def counted(td):
        calls.append(algo.loss.skip_actor_terms)
        return original(td)

    algo.loss.actor_loss = counted
    reported = [float(stepper.step(None, sampler.sample())["loss_actor"]) for _ in range(4)]
    assert calls == [False, True, True, False]  # computed only when the actor steps
    assert reported[1] == reported[2] == reported[0] and reported[3] != reported[0]
    assert not algo.loss.skip_actor_terms
