"""The batched-matmul critic ensemble gives vmap's values and gradients."""

import pytest
import torch
from tensordict import TensorDict

from drlr.modules.critic_ensemble import stacked_critic
from drlr.modules.nets import NetConfig, make_critic
from drlr.selection import critic_values


def _vmap_values(critic, params, obs, action):
    td = TensorDict({"observation": obs, "action": action}, obs.shape[:1])

    def one(td_, p):
        with p.to_module(critic):
            return critic(td_).get("state_action_value")

    return torch.vmap(one, (None, 0))(td, params).squeeze(-1)


@pytest.mark.parametrize("layer_norm", [False, True])
def test_values_and_gradients_match_vmap(layer_norm):
    torch.manual_seed(0)
    cfg = NetConfig(hidden=(8, 6), layer_norm=layer_norm)
    critics = [make_critic(3, 2, cfg) for _ in range(3)]
    params = TensorDict.from_modules(*critics, as_module=True)
    obs, action = torch.randn(5, 3), torch.randn(5, 2)
    stacked = stacked_critic(critics[0])
    assert stacked is not None
    fast = stacked(params, obs, action)
    slow = _vmap_values(critics[0], params, obs, action)
    assert fast.shape == (3, 5)
    torch.testing.assert_close(fast, slow, rtol=1e-5, atol=1e-6)
    g_fast = torch.autograd.grad(fast.square().sum(), list(params.values(True, True)))
    g_slow = torch.autograd.grad(slow.square().sum(), list(params.values(True, True)))
    for a, b in zip(g_fast, g_slow, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_per_member_inputs_and_nested_batches():
    torch.manual_seed(1)
    critics = [make_critic(3, 2, NetConfig(hidden=(4,))) for _ in range(2)]
    params = TensorDict.from_modules(*critics, as_module=True)
    stacked = stacked_critic(critics[0])
    obs, action = torch.randn(2, 5, 3), torch.randn(2, 5, 2)
    per_member = stacked(params, obs, action)
    for i, c in enumerate(critics):
        td = TensorDict({"observation": obs[i], "action": action[i]}, [5])
        torch.testing.assert_close(per_member[i], c(td)["state_action_value"].squeeze(-1))
    nested = critic_values(
        critics[0], params, TensorDict({"observation": obs}, [2, 5]), action
    )  # a [2, 5] batch of states, every member on every state
    assert nested.shape == (2, 2, 5)
    for i, c in enumerate(critics):
        td = TensorDict({"observation": obs[1], "action": action[1]}, [5])
        torch.testing.assert_close(nested[i, 1], c(td)["state_action_value"].squeeze(-1))


def test_unsupported_structure_falls_back():
    critic = make_critic(3, 2, NetConfig(hidden=(4,), dropout=0.1))
    assert stacked_critic(critic) is None


def _train_sac(monkeypatch, fast: bool, steps: int = 15):
    from importlib.resources import files

    import yaml
    from torchrl.data import Bounded

    import drlr.losses.bootstrap as bootstrap
    import drlr.selection.rules as selection
    from drlr.data import MixedSampler, as_transitions, make_online_replay, transitions
    from drlr.losses import make_algorithm
    from drlr.run.updates import AlgorithmStepper

    if not fast:  # the vmap path TorchRL uses, for comparison
        monkeypatch.setattr(bootstrap, "stacked_critic", lambda critic: None)
        monkeypatch.setattr(selection, "stacked_critic", lambda critic: None)
    spec = Bounded(-torch.ones(2), torch.ones(2), (2,))
    cfg = yaml.safe_load((files("drlr.configs") / "algo" / "sac.yaml").read_text())
    cfg.update(actor_net={"hidden": [16]}, critic_net={"hidden": [16, 16]})
    torch.manual_seed(0)
    algo = make_algorithm(cfg, 3, spec)
    done = torch.zeros(64, dtype=torch.bool)
    data = transitions(
        torch.randn(64, 3), spec.rand((64,)), torch.randn(64), torch.randn(64, 3), done, done, False
    )
    replay = make_online_replay(64, 0.0, 0.4, None, storage="memory")
    replay.extend(as_transitions(data))
    sampler = MixedSampler(replay, None, batch_size=32)
    stepper = AlgorithmStepper(algo, sampler, 1.0, False)
    for _ in range(steps):
        stepper.step(None, sampler.sample())
    monkeypatch.undo()
    return torch.cat([p.detach().reshape(-1) for p in algo.loss.parameters()])


def test_same_seed_same_training_with_the_batched_critic(monkeypatch):
    """The batched critic is an optimisation only: 15 SAC updates end at the same weights."""
    fast, slow = _train_sac(monkeypatch, True), _train_sac(monkeypatch, False)
    start = _train_sac(monkeypatch, True, steps=0)
    assert fast.shape == slow.shape and (fast - start).abs().max() > 1e-3  # training moved them
    torch.testing.assert_close(fast, slow, rtol=1e-4, atol=1e-5)


def test_target_value_evaluates_only_the_random_pair():
    """RLPD's target: Q' of the 2 drawn heads alone equals the min over those heads of all 10."""
    from torchrl.data import Bounded

    from drlr.losses import DRLRLoss
    from drlr.modules.nets import make_sac_actor
    from drlr.selection import min_over_heads

    spec = Bounded(-torch.ones(2), torch.ones(2), (2,))
    cfg = NetConfig(hidden=(64, 64), layer_norm=True)
    loss = DRLRLoss(
        make_sac_actor(4, spec), [make_critic(4, 2, cfg) for _ in range(10)], rule="none"
    )
    obs, action = torch.randn(32, 4), torch.rand(32, 2) * 2 - 1
    for seed in range(5):
        torch.manual_seed(seed)
        heads = torch.randperm(10)[:2]
        want = min_over_heads(loss._target_q_all(obs, action), 2, heads)
        assert torch.equal(loss._target_q(obs, action, heads), want)
    torch.manual_seed(0)
    drawn = loss._target_q(obs, action, None)  # heads drawn inside, as min_over_heads does
    torch.manual_seed(0)
    assert torch.equal(drawn, min_over_heads(loss._target_q_all(obs, action), 2))
