"""drlr_nearest's demo search (:mod:`drlr.selection.nearest`): the neighbours of a brute-force search
in double precision, mu run once per demo set, the caches rebuilt when the demos or mu change."""

import pickle

import pytest
import torch
from torch import nn

from drlr.diagnostics import DemoGaussian
from drlr.selection import NearestDemos, nearest_demo_states


def brute_force(states, demo, k, whitener=None):
    """Every distance in float64: the ground truth."""
    w = (torch.eye(demo.shape[1]) if whitener is None else whitener).double()
    dist = torch.cdist(states.double() @ w, demo.double() @ w)
    return dist.topk(k, dim=-1, largest=False).indices


@pytest.mark.parametrize("metric", ["euclidean", "mahalanobis"])
def test_the_neighbours_are_those_of_a_brute_force_search(metric):
    g = torch.Generator().manual_seed(0)
    # demo states far from the origin and of unequal scales, as a robot's joint and object states
    demo = torch.randn(3000, 23, generator=g) * torch.linspace(0.01, 3.0, 23) + 40.0
    states = demo[torch.randint(3000, (64,), generator=g)] + 0.05 * torch.randn(64, 23, generator=g)
    whitener = DemoGaussian(demo).whitener if metric == "mahalanobis" else None
    expected = demo[brute_force(states, demo, 5, whitener)]
    if metric == "mahalanobis":
        # the former search, float32 cdist of the whitened uncentred states, gets some rows wrong:
        # coordinates of about 4,000 leave too few digits for the small distances
        w = whitener
        plain = demo[torch.cdist(states @ w, demo @ w).topk(5, dim=-1, largest=False).indices]
        assert not torch.equal(plain, expected)
    assert torch.equal(nearest_demo_states(states, demo, 5, whitener), expected)
    near, _ = NearestDemos()(states, demo, 5, whitener, nn.Linear(23, 2), lambda s: s[..., :2])
    assert torch.equal(near, expected)
    # a batch of [T, B] states and one unbatched state keep their leading shape
    near, actions = NearestDemos()(
        states.reshape(8, 8, 23), demo, 5, whitener, nn.Linear(23, 2), lambda s: s[..., :2]
    )
    assert near.shape == (8, 8, 5, 23) and actions.shape == (8, 8, 5, 2)
    assert torch.equal(near.reshape(64, 5, 23), expected)
    assert nearest_demo_states(states[0], demo, 3, whitener).shape == (3, 23)


def test_mu_runs_once_per_demo_set_and_again_when_its_weights_change():
    demo = torch.arange(12.0).reshape(6, 2)
    mu = nn.Linear(2, 1)
    calls = []

    def act(s):
        calls.append(s.shape)
        return mu(s)

    nearest = NearestDemos()
    states = torch.tensor([[0.1, 1.1], [9.9, 11.2]])
    for _ in range(3):
        near, actions = nearest(states, demo, 2, None, mu, act)
    assert calls == [torch.Size([6, 2])]  # all demo states once, not B x k states per call
    assert near[:, 0].tolist() == [[0.0, 1.0], [10.0, 11.0]]
    assert torch.allclose(actions, mu(near))
    with torch.no_grad():
        mu.load_state_dict({"weight": torch.ones(1, 2), "bias": torch.zeros(1)})  # a resume
    _, actions = nearest(states, demo, 2, None, mu, act)
    assert len(calls) == 2 and actions[:, 0, 0].tolist() == [1.0, 21.0]
    with torch.no_grad():
        demo.add_(100.0)  # the demo states changed in place (a loaded state dict)
    near, actions = nearest(states, demo, 1, None, mu, act)
    assert len(calls) == 3 and near[0, 0].tolist() == [100.0, 101.0]
    assert actions[0, 0, 0].item() == 201.0
    # a worker gets it without the caches, and rebuilds them there
    copy = pickle.loads(pickle.dumps(nearest))
    near_copy, actions_copy = copy(states, demo, 1, None, mu, act)
    assert len(calls) == 4 and torch.equal(near_copy, near) and torch.equal(actions_copy, actions)
