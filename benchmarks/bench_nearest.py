"""drlr_nearest's demo side, timed side by side: the former search against :class:`NearestDemos`.

``drlr_nearest`` needs, for every state of a batch, its k nearest demo states and mu's action at
each of them, at every acting step and in every update's bootstrap target. This times both ways
on a task's shipped demos and its reference network (untrained: its weights do not change the
cost), on one thread, in one run:

- ``cdist``: ``torch.cdist`` of the whitened states against the whitened demo states, ``topk``,
  then mu on the ``B x k`` states found (drlr before :mod:`drlr.selection.nearest`);
- ``cached``: :class:`~drlr.selection.nearest.NearestDemos` (one ``addmm`` against the cached
  centred, whitened demo states, ``topk``, mu's cached actions gathered).

It also prints the share of rows whose neighbour set equals that of a float64 brute-force search.
Run::

    python benchmarks/bench_nearest.py                       # both tasks, both metrics, B = 256
    python benchmarks/bench_nearest.py --env open_drawer_sparse --batch 256 --repeats 50
"""

from __future__ import annotations

import argparse
import time

import torch

from drlr.config import compose, plain
from drlr.diagnostics import DemoGaussian
from drlr.envs import make_env
from drlr.reference.policy import build_reference, freeze, task_ref_config
from drlr.run.assembly import load_run_demos
from drlr.selection import NearestDemos, reference_action


def _timed(fn, repeats: int) -> float:
    """Median wall milliseconds of ``fn`` over ``repeats`` calls, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * sorted(times)[len(times) // 2]


def _neighbour_sets(idx: torch.Tensor) -> list[frozenset]:
    return [frozenset(row.tolist()) for row in idx]


def measure(env_name: str, batch: int, k: int, repeats: int) -> list[str]:
    cfg = compose([f"env={env_name}"])
    env = make_env(plain(cfg.env), seed=0)
    obs_spec, action_spec = env.observation_spec["observation"], env.action_spec_unbatched
    env.close()
    demos = load_run_demos(cfg, obs_spec.shape[-1], action_spec)
    ref_cfg = task_ref_config(plain(cfg.ref), plain(cfg.env))
    mu = freeze(build_reference(ref_cfg, obs_spec.shape[-1], action_spec))
    demo = demos["observation"].float()
    gen = torch.Generator().manual_seed(0)
    pick = torch.randint(demo.shape[0], (batch,), generator=gen)
    states = demos["next", "observation"].float()[pick]
    states = states + 0.02 * demo.std(0) * torch.randn(states.shape, generator=gen)
    lines = []
    for metric in ("euclidean", "mahalanobis"):
        w = DemoGaussian(demo).whitener if metric == "mahalanobis" else None
        old_ms, new_ms, same_old, same_new = compare(demo, states, mu, w, k, repeats)
        lines.append(
            f"| {env_name} | {metric} | {demo.shape[0]:,} | {old_ms:.2f} | {new_ms:.2f} "
            f"| {old_ms / new_ms:.2f} | {same_old:.3f} | {same_new:.3f} |"
        )
    return lines


@torch.no_grad()
def compare(demo, states, mu, w, k: int, repeats: int) -> tuple[float, float, float, float]:
    """(cdist ms, cached ms, share of rows exact with cdist, share exact with the cache)."""
    whitened = w if w is not None else torch.eye(demo.shape[1])
    nearest = NearestDemos()

    def act(s):
        return reference_action(mu, s)

    def cdist_search():
        return torch.cdist(states @ whitened, demo @ whitened).topk(k, largest=False).indices

    def cdist_side():
        near = demo[cdist_search()]
        return near, act(near)

    old_ms = _timed(cdist_side, repeats)
    new_ms = _timed(lambda: nearest(states, demo, k, w, mu, act), repeats)
    truth = torch.cdist(states.double() @ whitened.double(), demo.double() @ whitened.double())
    exact = _neighbour_sets(truth.topk(k, largest=False).indices)
    found = nearest(states, demo, k, w, mu, act)[0].reshape(-1, demo.shape[1])
    cached = torch.cdist(found, demo).argmin(-1).reshape(states.shape[0], k)
    rows = states.shape[0]
    same_old = sum(a == b for a, b in zip(_neighbour_sets(cdist_search()), exact, strict=True))
    same_new = sum(a == b for a, b in zip(_neighbour_sets(cached), exact, strict=True))
    return old_ms, new_ms, same_old / rows, same_new / rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", nargs="*", default=["open_drawer_sparse", "bucket_loading"])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("-k", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(
        f"B = {args.batch} states, k = {args.k}, median of {args.repeats} calls, one thread\n\n"
        "| task | metric | demo states | cdist ms | cached ms | speed-up | rows exact, cdist "
        "| rows exact, cached |\n|---|---|---|---|---|---|---|---|"
    )
    for env_name in args.env:
        print("\n".join(measure(env_name, args.batch, args.k, args.repeats)))


if __name__ == "__main__":
    main()
