"""The ``drlr bench`` verb: plan, prepare, run the rounds, summarise."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from drlr.bench.plan import build_jobs, make_plan
from drlr.bench.schedule import run_rounds
from drlr.bench.tables import format_tables, summarise


def bench(opts: dict[str, Any], log: Callable[[str], None] = print) -> tuple[list[dict], str]:
    """Run ``drlr bench`` with ``opts`` (see :data:`drlr.bench.plan.DEFAULTS`); returns
    (summary rows, tables)."""
    import torch

    affinity, threads = os.sched_getaffinity(0), torch.get_num_threads()
    with tempfile.TemporaryDirectory(prefix="drlr-bench-") as tmp:
        plan = make_plan(opts, Path(tmp))
        log(
            f"drlr bench: {', '.join(plan.envs)}; floors + {', '.join(plan.algos)}; {plan.frames} timed "
            f"frames after {plan.batch} random and {plan.warmup} warm-up frames; {plan.rounds} rounds "
            f"on cores {plan.cores}; load average {os.getloadavg()[0]:.2f}"
        )
        if plan.device != "cpu":
            log(
                f"drlr bench: drlr's learner on {plan.device}, the floors on the CPU: the ratios "
                "compare the two devices, not the loops"
            )
        try:
            os.sched_setaffinity(0, set(plan.cores))  # the preparation stays on the bench's cores
            torch.set_num_threads(1)
            build_jobs(plan)
        finally:
            os.sched_setaffinity(0, affinity)
            torch.set_num_threads(threads)
        results = run_rounds(plan, log)
    rows = summarise(results)
    if opts.get("out"):
        Path(opts["out"]).write_text(
            json.dumps(
                {"results": results, "summary": [{**r, "has": sorted(r["has"])} for r in rows]},
                indent=1,
            )
        )
    log(f"drlr bench: load average after {os.getloadavg()[0]:.2f}")
    return rows, format_tables(rows)
