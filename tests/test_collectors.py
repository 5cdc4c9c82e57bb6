"""Collectors from config: shapes, random warm-up, and weight sync into worker processes."""

import pytest
import torch
from tensordict.nn import TensorDictModule
from torch import nn

from drlr import DrlrError
from drlr.collectors import make_collector
from drlr.envs import EnvFactory

ENV = {"name": "Pendulum-v1", "max_episode_steps": 50}


def _policy():
    net = nn.Linear(3, 1)
    nn.init.zeros_(net.weight)
    nn.init.constant_(net.bias, 0.5)
    return TensorDictModule(net, in_keys=["observation"], out_keys=["action"])


def test_single_collector_with_random_warmup():
    policy = _policy()
    c = make_collector(
        {"kind": "single", "frames_per_batch": 40},
        EnvFactory(ENV),
        policy,
        total_frames=120,
        init_random_frames=40,
    )
    batches = [b["action"].clone() for b in c]
    c.shutdown()
    assert [b.shape for b in batches] == [(40, 1)] * 3
    assert not torch.allclose(
        batches[0], torch.full_like(batches[0], 0.5)
    )  # warm-up: random actions
    assert torch.allclose(batches[2], torch.full_like(batches[2], 0.5))  # then the policy's


@pytest.mark.parametrize("kind", ["multisync", "multiasync"])
def test_multiprocess_collectors_follow_weight_updates(kind):
    policy = _policy()
    c = make_collector(
        {"kind": kind, "num_workers": 2, "frames_per_batch": 40},
        EnvFactory(ENV),
        policy,
        total_frames=400,
    )
    seen = []
    for i, batch in enumerate(c):
        seen.append(batch["action"].reshape(-1).mean().item())
        if i == 1:
            with torch.no_grad():
                policy.module.bias.fill_(-0.25)
            c.update_policy_weights_()
    c.shutdown()
    assert seen[0] == pytest.approx(0.5)
    assert seen[-1] == pytest.approx(-0.25)


def test_unknown_kind_is_a_clear_error():
    with pytest.raises(DrlrError, match="unknown collector.kind 'ray2'"):
        make_collector(
            {"kind": "ray2", "frames_per_batch": 10}, EnvFactory(ENV), _policy(), total_frames=10
        )


def test_one_frame_batches_are_refused_with_a_line():
    from drlr import DrlrError
    from drlr.collectors import make_collector

    with pytest.raises(DrlrError, match="frames_per_batch must be >= 2"):
        make_collector({"kind": "single", "frames_per_batch": 1}, None, None, total_frames=10)
