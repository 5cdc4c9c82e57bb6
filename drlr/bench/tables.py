"""The summary of a bench: medians over rounds, the ratio to each program's floor, the tables."""

from __future__ import annotations

import statistics

from drlr.bench.families import FLOORS, floor_of
from drlr.bench.result import PARTS


def summarise(results: list[dict]) -> list[dict]:
    """Medians over rounds per (env, program), with the ratio to the algo's floor."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in results:
        groups.setdefault((r["env"], r["program"]), []).append(r)
    rows = []
    for (env, program), rs in groups.items():
        parts = {p: statistics.median(r["parts_ms"].get(p, 0.0) for r in rs) for p in PARTS}
        rows.append(
            {
                "env": env,
                "program": program,
                "rounds": len(rs),
                "steps_per_s": statistics.median(r["steps_per_s"] for r in rs),
                "cpu_ms_per_step": statistics.median(r["cpu_ms_per_step"] for r in rs),
                "parts_ms": parts,
                "has": {p for r in rs for p in r["parts_ms"]},
            }
        )
    floors = {(r["env"], r["program"]): r for r in rows if r["program"] in FLOORS}
    for row in rows:
        program = row["program"]
        floor = floors.get((row["env"], program if program in FLOORS else floor_of(program)))
        row["vs_floor"] = row["steps_per_s"] / floor["steps_per_s"] if floor else None
        row["cpu_vs_floor"] = floor["cpu_ms_per_step"] / row["cpu_ms_per_step"] if floor else None
    return rows


def format_tables(rows: list[dict]) -> str:
    """The speed table (``vs floor``: steps/s ratio; ``(CPU)``: the floor's CPU ms over this one's)
    and the per-part table."""

    def ratio(x: float | None) -> str:
        return "-" if x is None else f"{x:.2f}"

    lines = [
        "| env | program | env steps/s | CPU ms per env step | vs floor | vs floor (CPU) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['env']} | {r['program']} | {r['steps_per_s']:.1f} | {r['cpu_ms_per_step']:.2f} "
            f"| {ratio(r['vs_floor'])} | {ratio(r['cpu_vs_floor'])} |"
        )
    lines += ["", "CPU ms per env step, by part:", ""]
    head = [f"{r['env']} {r['program']}" for r in rows]
    lines.append("| part | " + " | ".join(head) + " |")
    lines.append("|---" * (len(rows) + 1) + "|")
    for part in PARTS:
        cells = [f"{r['parts_ms'][part]:.2f}" if part in r["has"] else "-" for r in rows]
        lines.append(f"| {part} | " + " | ".join(cells) + " |")
    total = [f"{r['cpu_ms_per_step']:.2f}" for r in rows]
    lines.append("| total | " + " | ".join(total) + " |")
    return "\n".join(lines)
