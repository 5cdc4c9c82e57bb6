"""``drlr report``'s P(X > Y), timed side by side: rliable's metric against drlr's count.

The report's probability-of-improvement table runs rliable's stratified bootstrap (2,000
resamples) once per pair of methods, policy and score, and the bootstrap calls the metric once
per resample. This times one such call both ways, on the same scores, in one run:

- ``rliable``: ``rliable.metrics.probability_of_improvement`` (a ``scipy.stats.mannwhitneyu``
  per resample; drlr before :func:`drlr.report.stats.improvement`);
- ``count``: :func:`drlr.report.stats.improvement` (the pairs counted with NumPy).

It checks that both give the same P(X > Y) and the same 95 % interval to the last bit (the same
resamples, the same value on each), and prints what a study's table costs each way. Run::

    python benchmarks/bench_report_stats.py                      # 3 seeds a method
    python benchmarks/bench_report_stats.py --runs 5 --methods 13
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from drlr.report.stats import REPS, _numpy_seeded, _rliable, improvement


def _bootstrap(metric, a: np.ndarray, b: np.ndarray, reps: int) -> tuple[float, np.ndarray]:
    library, _ = _rliable()
    with warnings.catch_warnings(), _numpy_seeded(0):
        warnings.simplefilter("ignore")  # arch's notice that random_state is deprecated
        point, ci = library.get_interval_estimates(
            {"p": [a, b]}, metric, reps=reps, random_state=np.random.RandomState(0)
        )
    return float(np.asarray(point["p"]).reshape(-1)[0]), np.asarray(ci["p"]).reshape(-1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="seeds per method")
    parser.add_argument("--methods", type=int, default=13, help="methods in the study's table")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    # overlapping scores, rounded so that some pairs tie
    a = np.round(rng.normal(0.3, 1.0, size=(args.runs, 1)), 1)
    b = np.round(rng.normal(0.0, 1.0, size=(args.runs, 1)), 1)
    _, metrics = _rliable()
    seconds, results = {}, {}
    for name, metric in (("rliable", metrics.probability_of_improvement), ("count", improvement)):
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            results[name] = _bootstrap(metric, a, b, REPS)
            times.append(time.perf_counter() - start)
        seconds[name] = float(np.median(times))
    same = results["rliable"][0] == results["count"][0] and np.array_equal(
        results["rliable"][1], results["count"][1]
    )
    calls = args.methods * (args.methods - 1) // 2 * 2 * 2  # pairs x (pi, hybrid) x (final, last 3)
    print(
        f"P(X > Y) with its CI, {args.runs} runs each, {REPS} resamples; median of {args.repeats}"
    )
    for name in seconds:
        print(
            f"  {name:8s} {seconds[name] * 1e3:8.1f} ms a call; a table of {args.methods} methods "
            f"({calls} calls): {seconds[name] * calls / 60:.1f} min"
        )
    print(f"  ratio rliable / count: {seconds['rliable'] / seconds['count']:.1f}x")
    print(f"  same P and interval: {same} (P {results['count'][0]:.3f}, CI {results['count'][1]})")


if __name__ == "__main__":
    main()
