"""Every algorithm config builds, takes a gradient step on a mixed batch, and names its eval policies."""

import pytest
import torch
from small_algos import OBS, SPEC, random_transitions, small_algo_cfg
from tensordict import TensorDict

from drlr.data import DemoStorage, MixedSampler, as_transitions, make_online_replay
from drlr.losses import ALGORITHMS, BuildContext, make_algorithm
from drlr.modules.nets import make_deterministic_actor
from drlr.run.updates import AlgorithmStepper


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_builds_steps_and_names_eval_policies(name, tmp_path):
    torch.manual_seed(0)
    demos = DemoStorage(random_transitions(40, True))
    cfg = small_algo_cfg(name)
    reference = (
        make_deterministic_actor(OBS, SPEC).requires_grad_(False)
        if cfg.get("uses_reference")
        else None
    )
    algo = make_algorithm(
        cfg, OBS, SPEC, BuildContext(demo_states=demos.states, reference=reference)
    )
    online = make_online_replay(100, alpha=0.6, beta=0.4, scratch_dir=tmp_path / "mm")
    online.extend(
        as_transitions(TensorDict(random_transitions(60, False).exclude("is_demo"), [60]))
    )
    sampler = MixedSampler(online, demos, cfg["batch_size"], cfg["demo_batch_size"])
    stepper = AlgorithmStepper(algo, sampler, cfg.get("grad_clip"), bool(cfg.get("demos_in_loss")))
    before = [p.detach().clone() for p in algo.loss.parameters()]
    out = stepper.step(None, sampler.sample())
    assert all(torch.isfinite(v).all() for v in out.values())
    assert any(not torch.equal(a, p) for a, p in zip(before, algo.loss.parameters(), strict=True))
    acted = algo.exploration_policy(TensorDict({"observation": torch.randn(5, OBS)}, [5]))
    assert acted["action"].shape == (5, 2) and (acted["action"].abs() <= 1).all()
    policies = algo.extras.get("eval_policies", {"rl": algo.eval_policy})
    expected = {"rl", "hybrid"} if cfg.get("rule", "none") != "none" else {"rl"}
    assert set(policies) == expected
    if "hybrid" in policies:
        assert "ref_selected" in acted.keys()
