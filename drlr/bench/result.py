"""The result line every bench program prints, and the parts its CPU time is split into.

A program (a floor or drlr's worker) ends by printing one line ``BENCH_RESULT {json}``
(:func:`report`); :func:`parse_result` reads it back in ``drlr bench``; :func:`window_result`
builds it from a timed window, so both kinds of program report the same fields.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Mapping
from typing import Any

from drlr import DrlrError

PARTS = (
    "acting",
    "env",
    "collector",
    "replay",
    "loss_forward",
    "backward",
    "optimiser",
    "target_update",
    "other",
)
# the parts a floor times itself (it has no collector; ``other`` is what no timer saw)
FLOOR_PARTS = tuple(p for p in PARTS if p not in ("collector", "other"))
RESULT_PREFIX = "BENCH_RESULT "


def window_result(
    frames: int, wall_s: float, cpu_s: float, parts_s: Mapping[str, float]
) -> dict[str, Any]:
    """The result of a timed window of ``frames`` env frames: ``parts_s`` are CPU seconds per
    part (``other`` excluded: it is the window's CPU time no part accounts for)."""
    parts = {k: 1e3 * v / frames for k, v in parts_s.items() if k != "other"}
    parts["other"] = max(0.0, 1e3 * cpu_s / frames - sum(parts.values()))
    return {
        "frames": frames,
        "wall_s": wall_s,
        "cpu_s": cpu_s,
        "steps_per_s": frames / wall_s,
        "cpu_ms_per_step": 1e3 * cpu_s / frames,
        "parts_ms": parts,
        "pid": os.getpid(),
    }


def report(result: Mapping[str, Any]) -> None:
    """The result as the last stdout line (``drlr bench`` parses it)."""
    sys.stdout.write(RESULT_PREFIX + json.dumps(result) + "\n")
    sys.stdout.flush()


def parse_result(program: str, env: str, returncode: int, stdout: str, stderr: str) -> dict:
    """The result line of a finished program, or one error line with the tail of its stderr."""
    for line in reversed(stdout.splitlines()):
        if line.startswith(RESULT_PREFIX):
            return json.loads(line[len(RESULT_PREFIX) :])
    tail = " | ".join(stderr.strip().splitlines()[-3:])
    raise DrlrError(f"bench program {program} on {env} failed (exit {returncode}): {tail}")
