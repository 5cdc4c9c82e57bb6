"""Reference policies: BC and TD3+BC learn the demos; checkpoint round trip and mismatch errors."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from drlr import DrlrError
from drlr.data import fingerprint, transitions
from drlr.reference import load_reference, save_reference, train_reference

SPEC = Bounded(-torch.ones(2), torch.ones(2), (2,))
FAST = {"steps": 300, "lr": 3e-3, "batch_size": 128, "gamma": 0.5, "net": {"hidden": [32, 32]}}
FAST["critic_net"] = FAST["net"]


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny networks: intra-op threads only contend on a shared CPU (30x slower measured here)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def linear_expert_demos(n=256, seed=0):
    """a = clip(W s) on random states, rewarded by -||a - W s||^2: the expert is optimal."""
    g = torch.Generator().manual_seed(seed)
    s = torch.randn(n, 3, generator=g)
    w = torch.tensor([[0.5, -0.3, 0.2], [0.1, 0.4, -0.6]])
    a = (s @ w.T).clamp(-1, 1)
    done = torch.zeros(n, dtype=torch.bool)
    return transitions(
        s, a, -((a - s @ w.T) ** 2).sum(-1), s + 0.1 * a.sum(-1, keepdim=True), done, done
    )


def mse(module, demos):
    return float(
        (
            module(TensorDict({"observation": demos["observation"]}, [demos.shape[0]]))["action"]
            - demos["action"]
        )
        .pow(2)
        .mean()
    )


@pytest.mark.parametrize("kind", ["bc", "td3bc"])
def test_reference_learns_the_demos(kind):
    demos = linear_expert_demos()
    untrained = train_reference({**FAST, "kind": kind, "steps": 0}, demos, 3, SPEC, seed=0)
    mu = train_reference({**FAST, "kind": kind}, demos, 3, SPEC, seed=0)
    ratio, bound = (0.3, 0.03) if kind == "bc" else (0.7, 0.3)  # TD3+BC also maximises Q
    assert mse(mu, demos) < ratio * mse(untrained, demos) and mse(mu, demos) < bound
    assert not any(p.requires_grad for p in mu.parameters()) and not mu.training


def test_td3bc_uses_alpha_2_5_not_plain_bc():
    demos = linear_expert_demos()
    cfg = {**FAST, "kind": "td3bc", "steps": 60}
    bc_like = train_reference({**cfg, "alpha": 0.0}, demos, 3, SPEC, seed=0)
    td3bc = train_reference(cfg, demos, 3, SPEC, seed=0)
    obs = TensorDict({"observation": demos["observation"]}, [demos.shape[0]])
    assert not torch.allclose(bc_like(obs.clone())["action"], td3bc(obs.clone())["action"])


def test_checkpoint_round_trip_and_mismatches(tmp_path):
    demos = linear_expert_demos()
    cfg = {**FAST, "kind": "bc", "steps": 50}
    mu = train_reference(cfg, demos, 3, SPEC, seed=0)
    fp = fingerprint(demos)
    path = save_reference(tmp_path / "ref" / "mu.pt", mu, cfg, fp, 3, SPEC)
    assert sorted(p.name for p in path.parent.iterdir()) == ["mu.pt"]  # no temp file left
    loaded = load_reference(path, 3, SPEC, fingerprint=fp)
    obs = TensorDict({"observation": torch.randn(7, 3)}, [7])
    assert torch.equal(loaded(obs.clone())["action"], mu(obs.clone())["action"])
    with pytest.raises(DrlrError, match="observations of size 3, the env has 4"):
        load_reference(path, 4, SPEC)
    with pytest.raises(DrlrError, match="box differs"):
        load_reference(path, 3, Bounded(-2 * torch.ones(2), 2 * torch.ones(2), (2,)))
    with pytest.raises(DrlrError, match="box differs"):
        load_reference(path, 3, Bounded(-torch.ones(3), torch.ones(3), (3,)))
    other = fingerprint(linear_expert_demos(seed=1))
    with pytest.raises(DrlrError, match=f"trained on demos {fp}, these are {other}"):
        load_reference(path, 3, SPEC, fingerprint=other)
    with pytest.raises(DrlrError, match="not found"):
        load_reference(tmp_path / "missing.pt", 3, SPEC)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(DrlrError, match="not a drlr reference checkpoint"):
        load_reference(tmp_path / "junk.pt", 3, SPEC)


def test_bad_inputs_are_one_line_errors():
    demos = linear_expert_demos()
    with pytest.raises(DrlrError, match="unknown reference kind"):
        train_reference({"kind": "gail"}, demos, 3, SPEC)
    with pytest.raises(DrlrError, match="use demos recorded on this task"):
        train_reference({"kind": "bc"}, demos, 5, SPEC)
