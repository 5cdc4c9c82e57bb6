"""``algo.bootstrap_rule``: the critic's target with its own rule while the selector acts with
``algo.rule`` (default: the same rule, the paper's method)."""

from __future__ import annotations

import pytest
import torch
from small_algos import OBS, SPEC, random_transitions, small_algo_cfg
from tensordict import TensorDict

from drlr import DrlrError
from drlr.config.schema import config_errors
from drlr.data import DemoStorage, MixedSampler, as_transitions, make_online_replay
from drlr.losses import BuildContext, make_algorithm
from drlr.modules.nets import make_deterministic_actor
from drlr.run.updates import AlgorithmStepper
from drlr.selection import ActionSelector


def _build(name: str, **overrides):
    torch.manual_seed(0)
    demos = DemoStorage(random_transitions(40, True))
    cfg = {**small_algo_cfg(name), **overrides}
    reference = make_deterministic_actor(OBS, SPEC).requires_grad_(False)
    algo = make_algorithm(
        cfg, OBS, SPEC, BuildContext(demo_states=demos.states, reference=reference)
    )
    return algo, demos, cfg


def _selector(algo) -> ActionSelector:
    (selector,) = [m for m in algo.exploration_policy.modules() if isinstance(m, ActionSelector)]
    return selector


@pytest.mark.parametrize("name", ["drlr", "drlr_td3"])
def test_the_critic_bootstraps_with_pi_while_the_selector_still_acts(name, tmp_path):
    algo, demos, cfg = _build(name, bootstrap_rule="none")
    assert algo.loss.rule == "none" and _selector(algo).rule == "drlr"
    online = make_online_replay(100, alpha=0.6, beta=0.4, scratch_dir=tmp_path / "mm")
    online.extend(
        as_transitions(TensorDict(random_transitions(60, False).exclude("is_demo"), [60]))
    )
    sampler = MixedSampler(online, demos, cfg["batch_size"], cfg["demo_batch_size"])
    stepper = AlgorithmStepper(algo, sampler, cfg.get("grad_clip"), bool(cfg.get("demos_in_loss")))
    out = stepper.step(None, sampler.sample())
    assert float(out["bootstrap_ref_selected"]) == 0.0  # SAC's / TD3's target: pi at s'
    td = TensorDict({"observation": torch.randn(8, OBS)}, [8])
    _selector(algo).demo_value.fill_(1e6)  # mu's demo-side value wins: the selector takes mu
    assert bool(_selector(algo)(td)["ref_selected"].all())


def test_null_is_the_acting_rule_and_another_rule_is_taken_as_given():
    assert _build("drlr")[0].loss.rule == "drlr"
    algo = _build("drlr", bootstrap_rule="ibrl")[0]
    assert algo.loss.rule == "ibrl" and _selector(algo).rule == "drlr"


def test_a_bootstrap_rule_needs_what_its_rule_needs():
    assert config_errors({"algo": {"bootstrap_rule": "ibrl", "uses_reference": False}})[
        0
    ].startswith("algo.bootstrap_rule=ibrl selects between pi and a reference policy")
    assert "algo.bootstrap_rule='best'" in config_errors({"algo": {"bootstrap_rule": "best"}})[0]
    with pytest.raises(DrlrError, match="needs demonstrations"):
        make_algorithm(
            {**small_algo_cfg("ibrl_sac"), "bootstrap_rule": "drlr"},
            OBS,
            SPEC,
            BuildContext(demo_states=None, reference=make_deterministic_actor(OBS, SPEC)),
        )
