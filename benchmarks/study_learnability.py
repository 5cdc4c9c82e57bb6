"""Does the RL policy alone learn the task? DRLR on a project task, several seeds, one budget.

Trains ``algo`` (default ``drlr``) on ``task`` for each seed with the same budget and protocol,
then writes into ``--out``:

- ``<task>-<algo>-s<seed>/eval.csv``: every evaluation (frames, policy rl|hybrid, return, success,
  the task metric), ``ref.csv`` (the reference policy alone at step 0) and ``selection.csv``
  (fraction of acting and bootstrap choices that took the reference, per log step);
- ``<task>-<algo>.md``: the table of the final evaluations per seed, and the first frames at which
  ``eval/rl/success`` > 0 and >= 0.8;
- ``<task>-<algo>.png``: eval success of the RL policy and of the hybrid over frames, per seed.

One process trains the seeds one after another (pin it to a core with ``taskset -c N``)::

    taskset -c 0 python benchmarks/study_learnability.py --task bucket_loading --frames 30000 \\
        --seeds 10 11 12 --out results/learnability
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

from drlr.config import compose
from drlr.run.training import train

TASK_METRIC = {"bucket_loading": "fill_rate", "open_drawer": "drawer_opening"}


def read_scalar(run_dir: Path, name: str) -> list[tuple[int, float]]:
    path = run_dir / "metrics" / "scalars" / f"{name}.csv"
    if not path.exists():
        return []
    with open(path) as f:
        return [(int(float(r[0])), float(r[1])) for r in csv.reader(f) if r]


def export_run(run_dir: Path, out: Path, metric: str) -> list[dict]:
    """Small CSVs of one run (no checkpoints or replay); returns the evaluation rows."""
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for policy in ("rl", "hybrid"):
        series = {
            k: dict(read_scalar(run_dir, f"eval/{policy}/{k}"))
            for k in ("return", "success", metric)
        }
        for frames in sorted(series["return"]):
            rows.append(
                {"frames": frames, "policy": policy, **{k: series[k].get(frames) for k in series}}
            )
    _write(out / "eval.csv", rows)
    ref = {k: dict(read_scalar(run_dir, f"ref/{k}")).get(0) for k in ("return", "success", metric)}
    _write(out / "ref.csv", [ref])
    acting = dict(read_scalar(run_dir, "acting/ref_selected"))
    boot = dict(read_scalar(run_dir, "bootstrap_ref_selected"))
    _write(
        out / "selection.csv",
        [
            {
                "frames": f,
                "acting_ref_selected": acting.get(f),
                "bootstrap_ref_selected": boot.get(f),
            }
            for f in sorted(set(acting) | set(boot))
        ],
    )
    return rows


def _write(path: Path, rows: list[dict]) -> None:
    if not rows:
        return
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def first_frames(rows: list[dict], policy: str, threshold: float, strict: bool) -> int | None:
    for r in rows:
        ok = r["success"] is not None and (
            r["success"] > threshold if strict else r["success"] >= threshold
        )
        if r["policy"] == policy and ok:
            return r["frames"]
    return None


def summarise(task: str, algo: str, frames: int, runs: dict[int, dict], out: Path) -> None:
    metric = TASK_METRIC.get(task, "return")
    lines = [
        f"# {algo} on {task}: {frames} frames, seeds {', '.join(map(str, runs))}",
        "",
        "Final evaluation (the RL policy alone, `rl`, and the action selector, `hybrid`), the",
        "reference policy alone at the start, and the first evaluation where pi's success was > 0",
        "and >= 0.8 (`-`: never within the budget). Produced by `benchmarks/study_learnability.py`.",
        "",
        f"| seed | ref success | rl success | rl return | rl {metric} | hybrid success | hybrid return "
        f"| hybrid {metric} | rl > 0 at | rl >= 0.8 at | minutes |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for seed, run in runs.items():
        rows = run["rows"]
        last = {r["policy"]: r for r in rows if r["frames"] == max(x["frames"] for x in rows)}
        rl, hy = last.get("rl", {}), last.get("hybrid", {})

        def fmt(v, d=2):
            return "-" if v is None else f"{v:.{d}f}"

        lines.append(
            f"| {seed} | {fmt(run['ref'].get('success'))} | {fmt(rl.get('success'))} | {fmt(rl.get('return'), 1)} "
            f"| {fmt(rl.get(metric), 3)} | {fmt(hy.get('success'))} | {fmt(hy.get('return'), 1)} "
            f"| {fmt(hy.get(metric), 3)} | {first_frames(rows, 'rl', 0.0, True) or '-'} "
            f"| {first_frames(rows, 'rl', 0.8, False) or '-'} | {fmt(run['minutes'], 1)} |"
        )
    (out / f"{task}-{algo}.md").write_text("\n".join(lines) + "\n")
    plot(task, algo, runs, out / f"{task}-{algo}.png")


def plot(task: str, algo: str, runs: dict[int, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, (seed, run) in enumerate(runs.items()):
        for policy, style in (("rl", "-"), ("hybrid", "--")):
            pts = [(r["frames"], r["success"]) for r in run["rows"] if r["policy"] == policy]
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.plot(xs, ys, style, color=f"C{i}", label=f"seed {seed} {policy}")
    ax.set_xlabel("env frames")
    ax.set_ylabel("eval success")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(f"{algo} on {task}: RL policy alone (solid) and hybrid (dashed)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _read_rows(path: Path) -> list[dict]:
    def num(v):
        return None if v in ("", None) else float(v)

    with open(path) as f:
        return [
            {k: (v if k == "policy" else num(v)) for k, v in r.items()} for r in csv.DictReader(f)
        ]


def summarise_existing(task: str, algo: str, frames: int, out: Path) -> None:
    """The table and figure of every exported ``<task>-<algo>-s<seed>`` run in ``out``."""
    runs = {}
    for run in sorted(out.glob(f"{task}-{algo}-s*")):
        seed = int(run.name.rsplit("-s", 1)[1])
        rows = _read_rows(run / "eval.csv")
        for r in rows:
            r["frames"] = int(r["frames"])
        ref = (_read_rows(run / "ref.csv") or [{}])[0] if (run / "ref.csv").exists() else {}
        minutes = (
            _read_rows(run / "time.csv")[0]["minutes"] if (run / "time.csv").exists() else None
        )
        runs[seed] = {"rows": rows, "ref": ref, "minutes": minutes}
    summarise(task, algo, frames, runs, out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--algo", default="drlr")
    parser.add_argument("--frames", type=int, required=True)
    parser.add_argument("--seeds", type=int, nargs="+", default=[10, 11, 12])
    parser.add_argument("--eval-interval", type=int, default=5000)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--runs", default="runs/study", help="where the full run dirs go")
    parser.add_argument("--out", default="results/learnability")
    parser.add_argument(
        "--summarise", action="store_true", help="only rebuild the table and figure from --out"
    )
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides for every run")
    args = parser.parse_args()
    out, runs = Path(args.out), {}
    if args.summarise:
        summarise_existing(args.task, args.algo, args.frames, out)
        return
    metric = TASK_METRIC.get(args.task, "return")
    for seed in args.seeds:
        name = f"{args.task}-{args.algo}-s{seed}"
        run_dir = Path(args.runs) / name
        t0 = time.perf_counter()
        train(
            compose(
                [
                    f"env={args.task}",
                    f"algo={args.algo}",
                    f"seed={seed}",
                    f"total_frames={args.frames}",
                    f"eval.interval={args.eval_interval}",
                    f"eval.episodes={args.eval_episodes}",
                    f"checkpoint.interval={args.frames}",
                    "logger=csv",
                    "progress=false",
                    f"run_dir={run_dir}",
                    *args.overrides,
                ]
            )
        )
        minutes = (time.perf_counter() - t0) / 60
        rows = export_run(run_dir, out / name, metric)
        _write(out / name / "time.csv", [{"minutes": round(minutes, 2)}])
        ref = next(iter(csv.DictReader(open(out / name / "ref.csv"))), {})
        ref = {k: float(v) if v not in ("", None) else None for k, v in ref.items()}
        runs[seed] = {"rows": rows, "ref": ref, "minutes": minutes}
        summarise(args.task, args.algo, args.frames, runs, out)
        print(f"{name}: done in {minutes:.1f} min -> {out}", flush=True)


if __name__ == "__main__":
    main()
