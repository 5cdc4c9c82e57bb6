"""Selection rules (truth tables), the ensemble min, nearest demo states and the ActionSelector."""

import pickle

import pytest
import torch
from fixed_nets import CatLinear, const_policy
from tensordict import TensorDict
from torchrl.collectors import MultiSyncCollector
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ValueOperator

from drlr import DrlrError
from drlr.diagnostics import DemoGaussian
from drlr.envs import EnvFactory
from drlr.losses import DRLRLoss
from drlr.modules.nets import NetConfig, make_sac_actor
from drlr.selection import (
    ActionSelector,
    Selection,
    masked_mean,
    min_over_heads,
    nearest_demo_states,
    select_reference,
)

SPEC = Bounded(-torch.ones(1) * 2, torch.ones(1) * 2, (1,))


def test_drlr_rule_is_one_decision_on_the_two_means():
    q_rl = torch.tensor([5.0, -3.0, 0.0, 2.0])  # mean 1.0
    use, ref = select_reference("drlr", q_rl, torch.tensor([0.5, 2.0]))  # demo mean 1.25
    assert use.tolist() == [True] * 4 and torch.allclose(ref, torch.full((4,), 1.25))
    use, _ = select_reference("drlr", q_rl, torch.tensor([0.5, 1.0]))  # demo mean 0.75
    assert use.tolist() == [False] * 4


def test_drlr_rule_weights_exclude_rows():
    q_rl = torch.tensor([0.0, 0.0, 100.0])
    q_ref = torch.tensor([1.0, 1.0, -100.0])
    online = torch.tensor([1.0, 1.0, 0.0])
    use, _ = select_reference("drlr", q_rl, q_ref, rl_weight=online, ref_weight=1 - online)
    # online mean 0 vs demo mean -100: the RL policy wins
    assert use.tolist() == [False, False, False]
    use, _ = select_reference("drlr", q_rl, q_ref, rl_weight=online, ref_weight=online)
    assert use.tolist() == [True, True, True]  # demo mean 1 > online mean 0


def test_per_sample_nearest_ibrl_and_none_truth_tables():
    q_rl = torch.tensor([0.0, 2.0, 4.0])
    use, _ = select_reference("drlr_per_sample", q_rl, torch.tensor([1.0, 3.0]))  # demo mean 2
    assert use.tolist() == [True, False, False]
    use, ref = select_reference(
        "drlr_nearest", q_rl, torch.tensor([[1.0, 1.0], [3.0, 2.0], [4.0, 3.0]])
    )
    assert use.tolist() == [True, True, False] and ref.tolist() == [1.0, 2.5, 3.5]
    use, _ = select_reference("ibrl", q_rl, torch.tensor([1.0, 1.0, 5.0]))
    assert use.tolist() == [True, False, True]
    use, ref = select_reference("none", q_rl, None)
    assert use.tolist() == [False] * 3 and torch.isnan(ref).all()
    with pytest.raises(DrlrError, match="unknown selection rule"):
        select_reference("greedy", q_rl, q_rl)


def test_ibrl_soft_is_boltzmann_with_beta():
    torch.manual_seed(0)
    n = 20000
    q_rl, q_ref = torch.zeros(n), torch.full((n,), 0.1)
    frac = select_reference("ibrl_soft", q_rl, q_ref, beta=10.0)[0].float().mean()
    expected = torch.sigmoid(torch.tensor(1.0))  # softmax([0, 10 * 0.1])[1]
    assert abs(float(frac) - float(expected)) < 0.015
    frac0 = select_reference("ibrl_soft", q_rl, q_ref, beta=0.0)[0].float().mean()
    assert abs(float(frac0) - 0.5) < 0.015
    greedy = select_reference("ibrl_soft", q_rl, q_ref, greedy=True)[0]
    assert greedy.all()


def test_masked_mean_and_random_pair_min():
    assert float(masked_mean(torch.tensor([1.0, 3.0, 100.0]), torch.tensor([1.0, 1.0, 0.0]))) == 2.0
    q = torch.tensor([[3.0], [1.0], [2.0], [5.0], [4.0]])  # 5 heads, 1 sample
    assert float(min_over_heads(q, 2, torch.tensor([0, 3]))) == 3.0
    assert float(min_over_heads(q[:2], 2)) == 1.0  # twins: min over both
    torch.manual_seed(0)
    seen = {float(min_over_heads(q, 2)) for _ in range(300)}
    # min over a random pair of {3,1,2,5,4}: every value but the max occurs, and not only the min
    assert seen == {1.0, 2.0, 3.0, 4.0}


def test_nearest_demo_states_euclidean_and_mahalanobis():
    demo = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 10.0], [5.0, 5.0]])
    near = nearest_demo_states(torch.tensor([[0.9, 0.1], [0.0, 8.0]]), demo, k=2)
    assert near[0].tolist() == [[1.0, 0.0], [0.0, 0.0]]
    assert near[1].tolist() == [[0.0, 10.0], [5.0, 5.0]]
    # Mahalanobis: the second coordinate varies 100x more in the demos, so a 1.0 step along it is
    # "nearer" than a 0.5 step along the first one.
    g = torch.Generator().manual_seed(0)
    demo = torch.randn(500, 2, generator=g) * torch.tensor([0.1, 10.0])
    gauss = DemoGaussian(demo)
    ref = torch.tensor([[0.5, 0.0], [0.0, 1.0]])
    x = torch.zeros(1, 2)
    assert nearest_demo_states(x, ref, 1)[0, 0].tolist() == [0.5, 0.0]
    assert nearest_demo_states(x, ref, 1, gauss.whitener)[0, 0].tolist() == [0.0, 1.0]


# -- ActionSelector ------------------------------------------------------------------------------


def linear_critic(w_obs: float, w_act: float) -> ValueOperator:
    """Q(s, a) = w_obs * s_0 + w_act * a (2-D obs, 1-D action)."""
    lin = CatLinear(3, 1)
    with torch.no_grad():
        lin.weight.copy_(torch.tensor([[w_obs, 0.0, w_act]]))
        lin.bias.zero_()
    return ValueOperator(lin, in_keys=["observation", "action"])


def make_loss(w_act=(1.0, 2.0)):
    spec = Bounded(-torch.ones(1) * 5, torch.ones(1) * 5, (1,))
    critics = [linear_critic(1.0, w) for w in w_act]
    return DRLRLoss(make_sac_actor(2, spec), critics, const_policy(0.0), rule="none")


def selector(rule, rl=1.0, ref=2.0, demo=None, loss=None, mode="hybrid", **kw):
    loss = loss or make_loss()
    demo = torch.zeros(4, 2) if demo is None else demo
    return ActionSelector(
        const_policy(rl),
        const_policy(ref),
        loss.qvalue_network,
        loss.target_qvalue_network_params,
        demo,
        selection=Selection(rule=rule, **kw),
        mode=mode,
    )


def test_selector_truth_table_and_out_keys():
    obs = torch.tensor([[0.0, 0.0], [1.0, 0.0], [-4.0, 0.0]])
    # Q'(s,a) = min(s0 + a, s0 + 2a): rl a=1 -> s0+1; ref a=2 -> s0+2 (ibrl: ref always wins)
    out = selector("ibrl")(TensorDict({"observation": obs}, [3]))
    assert set(selector("ibrl").out_keys) == {"action", "ref_selected", "q_ref", "q_rl"}
    assert out["ref_selected"].squeeze(-1).tolist() == [True, True, True]
    assert out["action"].squeeze(-1).tolist() == [2.0, 2.0, 2.0]
    assert out["q_rl"].squeeze(-1).tolist() == [1.0, 2.0, -3.0]
    assert out["q_ref"].squeeze(-1).tolist() == [2.0, 3.0, -2.0]
    # drlr: demo states s0 = 0 -> mean Q'(s', mu) = 2 > mean Q'(s, pi) = -1 + 1 = 0
    out = selector("drlr")(TensorDict({"observation": obs}, [3]))
    assert out["ref_selected"].all() and out["q_ref"].squeeze(-1).tolist() == [2.0] * 3
    # demo states far below: mean Q'(s', mu) = -8 < 0 -> the RL policy acts
    out = selector("drlr", demo=torch.full((4, 2), -10.0))(TensorDict({"observation": obs}, [3]))
    assert not out["ref_selected"].any() and out["action"].squeeze(-1).tolist() == [1.0] * 3
    # mode rl: never the reference
    out = selector("ibrl", mode="rl")(TensorDict({"observation": obs}, [3]))
    assert not out["ref_selected"].any() and out["action"].squeeze(-1).tolist() == [1.0] * 3


@pytest.mark.parametrize(("demo_s0", "mu_calls_at_the_states"), [(0.0, 1), (-10.0, 0)])
def test_drlr_selector_runs_mu_at_the_states_only_when_it_acts(demo_s0, mu_calls_at_the_states):
    obs = torch.tensor([[0.0, 0.0], [1.0, 0.0], [-4.0, 0.0]])
    sel = selector("drlr", demo=torch.full((4, 2), demo_s0))
    sel.refresh_demo_value()  # the demo side, once per update round
    rows = []
    sel.reference.module.register_forward_hook(lambda m, args, out: rows.append(args[0].shape[0]))
    out = sel(TensorDict({"observation": obs}, [3]))
    assert rows.count(3) == mu_calls_at_the_states
    assert out["ref_selected"].all() == bool(mu_calls_at_the_states)


def test_selector_unbatched_and_nearest():
    demo = torch.tensor([[0.0, 0.0], [10.0, 0.0], [-10.0, 0.0]])
    sel = selector("drlr_nearest", rl=1.0, ref=2.0, demo=demo, k=1)
    out = sel(TensorDict({"observation": torch.tensor([9.0, 0.0])}, []))
    # nearest demo state s0=10: Q'(s', mu) = 12 > Q'(s, pi) = 10
    assert out["action"].shape == (1,) and out["ref_selected"].shape == (1,)
    assert bool(out["ref_selected"]) and float(out["q_ref"]) == 12.0
    out = sel(TensorDict({"observation": torch.tensor([[-9.0, 0.0]])}, [1]))
    assert (
        float(out["q_ref"]) == -8.0 and float(out["q_rl"]) == -8.0 and not out["ref_selected"].any()
    )


def test_selector_scores_with_the_loss_target_params_not_the_module():
    loss = make_loss()
    sel = selector("ibrl", loss=loss)
    obs = TensorDict({"observation": torch.zeros(2, 2)}, [2])
    with torch.no_grad():
        for p in loss.qvalue_network.parameters():  # the module's own (stale) weights
            p.add_(100.0)
    assert sel(obs.clone())["q_rl"].squeeze(-1).tolist() == [1.0, 1.0]
    with torch.no_grad():  # a soft update of the loss's target params reaches the selector
        loss.target_qvalue_network_params["module", "bias"].add_(-3.0)
    assert sel(obs.clone())["q_rl"].squeeze(-1).tolist() == [-2.0, -2.0]


def test_selector_pickles_and_validates():
    sel = selector("drlr")
    clone = pickle.loads(pickle.dumps(sel))
    obs = TensorDict({"observation": torch.ones(3, 2)}, [3])
    assert torch.equal(clone(obs.clone())["action"], sel(obs.clone())["action"])
    with pytest.raises(DrlrError, match="needs demo states"):
        loss = make_loss()
        ActionSelector(
            const_policy(0),
            const_policy(0),
            loss.qvalue_network,
            loss.target_qvalue_network_params,
            rule="drlr",
        )
    with pytest.raises(DrlrError, match="mode"):
        selector("drlr", mode="both")


def test_selector_ibrl_soft_is_greedy_when_deterministic():
    sel = selector("ibrl_soft", rl=1.0, ref=1.05, beta=1.0)
    obs = TensorDict({"observation": torch.zeros(4000, 2)}, [4000])
    torch.manual_seed(0)
    with set_exploration_type(ExplorationType.RANDOM):
        frac = float(sel(obs.clone())["ref_selected"].float().mean())
    assert 0.45 < frac < 0.58  # sigmoid(0.05) = 0.5125
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert sel(obs.clone())["ref_selected"].all()


# -- inside a spawned multi-process collector -----------------------------------------------------


def action_critic(w_act: float) -> ValueOperator:
    """Q(s, a) = w_act * a on Pendulum (3-D obs, 1-D action)."""
    lin = CatLinear(4, 1)
    with torch.no_grad():
        lin.weight.copy_(torch.tensor([[0.0, 0.0, 0.0, w_act]]))
        lin.bias.zero_()
    return ValueOperator(lin, in_keys=["observation", "action"])


def test_weights_reach_the_workers():
    spec = Bounded(-2 * torch.ones(1), 2 * torch.ones(1), (1,))
    actor = make_sac_actor(3, spec, NetConfig(hidden=(16,)))
    reference = const_policy(2.0)  # mu(s) = +2, the top of Pendulum's action box
    loss = DRLRLoss(actor, [action_critic(1.0), action_critic(1.0)], reference, rule="ibrl")
    sel = ActionSelector(
        actor, reference, loss.qvalue_network, loss.target_qvalue_network_params, rule="ibrl"
    )
    env_fn = EnvFactory({"name": "Pendulum-v1", "max_episode_steps": 200})
    collector = MultiSyncCollector(
        [env_fn, env_fn],
        sel,
        frames_per_batch=200,
        total_frames=600,
        auto_register_policy_transforms=False,
    )
    fractions = []
    try:
        for i, batch in enumerate(collector):
            assert batch.batch_size == (2, 100)
            fractions.append(float(batch["ref_selected"].float().mean()))
            with torch.no_grad():
                if i == 0:  # target critic now prefers low actions: +2 is the worst one
                    loss.target_qvalue_network_params["module", "weight"][..., 3] = -1.0
                if i == 1:  # reference moves to -2: the best action under the new critic
                    reference.module.value.fill_(-2.0)
            collector.update_policy_weights_()
    finally:
        collector.shutdown()
    assert fractions[0] > 0.95 and fractions[1] < 0.05 and fractions[2] > 0.95, fractions


def test_selector_state_dict_round_trip():
    a, b = selector("drlr_nearest", k=2), selector("drlr_nearest", k=2)
    with torch.no_grad():
        a.critic_params["module", "bias"].add_(1.0)
        a.demo_states.add_(0.5)
    b.load_state_dict(a.state_dict())
    obs = TensorDict({"observation": torch.randn(5, 2)}, [5])
    out_a, out_b = a(obs.clone()), b(obs.clone())
    assert torch.equal(out_a["q_ref"], out_b["q_ref"]) and torch.equal(out_a["q_rl"], out_b["q_rl"])


def test_cached_demo_value_follows_the_target_critic_after_a_refresh():
    from drlr.selection import refresh_selector

    loss = make_loss()
    sel = selector("drlr", loss=loss)  # demo states s0 = 0, mu = 2: demo value 2
    obs = TensorDict({"observation": torch.zeros(1, 2)}, [1])
    assert torch.isnan(sel.demo_value)  # not computed yet: evaluated at this step
    assert float(sel(obs.clone())["q_ref"]) == 2.0
    refresh_selector(torch.nn.ModuleList([sel]))
    assert float(sel.demo_value) == 2.0
    with torch.no_grad():  # new target weights (a soft update, a loaded checkpoint)
        loss.target_qvalue_network_params["module", "bias"].add_(-3.0)
    assert float(sel(obs.clone())["q_ref"]) == 2.0  # the cached value until the next refresh
    refresh_selector(sel)
    assert float(sel(obs.clone())["q_ref"]) == -1.0
    assert "demo_value" not in sel.state_dict()  # derived from the weights, not saved


def test_selection_reads_the_algo_config_and_keeps_its_defaults_in_one_place():
    sel = Selection.from_config({"rule": "ibrl_soft", "beta": 3.0, "k": None})
    assert (sel.rule, sel.beta, sel.k, sel.compare_batch_size, sel.num_min) == (
        "ibrl_soft",
        3.0,
        5,
        128,
        2,
    )
    assert Selection.of(None, None, default_rule="ibrl").rule == "ibrl"
    assert Selection.of(sel, "drlr", default_rule="ibrl").replace(k=2).k == 2
    assert Selection.of(sel, "drlr", default_rule="ibrl").beta == 3.0
    # the losses and the selector hold the selection they were given
    loss = make_loss()
    assert loss.selection.rule == "none" and loss.k == 5
    chosen = selector("drlr_nearest", k=2)
    assert (chosen.rule, chosen.k, chosen.selection.k) == ("drlr_nearest", 2, 2)
