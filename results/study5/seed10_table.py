"""Study 5's seed-10 cells beside study 4's seed-10 cells, from the three summary files (study 4's
option cells kept only their summaries: see ../study4/README.md). Writes ``seed10.md``; run from
the repository root after ``drlr report ... out=results/study5``:

    python results/study5/seed10_table.py

One seed per method: the table shows what each run ended at, not a comparison with intervals.
"""

from __future__ import annotations

import csv
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCES = (
    HERE.parent / "study4" / "summary.csv",
    HERE.parent / "study4" / "rlpd" / "summary.csv",
    HERE / "summary.csv",
)
COLUMNS = (
    ("eval/rl/return", "pi alone: return"),
    ("eval/rl/success", "pi alone: success"),
    ("eval/hybrid/return", "hybrid: return"),
    ("eval/hybrid/success", "hybrid: success"),
)


def seed_rows(seed: str = "10") -> list[dict[str, str]]:
    """Every summary row of ``seed``, each (task, method) once (study 4's own RLPD rows are the
    ones in ``rlpd/summary.csv``)."""
    rows: dict[tuple[str, str], dict[str, str]] = {}
    for path in SOURCES:
        with path.open() as f:
            for row in csv.DictReader(f):
                if row["seed"] == seed:
                    rows[row["task"], row["method"]] = row
    return [rows[k] for k in sorted(rows)]


def cell(value: str, key: str) -> str:
    if value == "":
        return "-"
    return f"{float(value):,.1f}" if key.endswith("return") else f"{float(value):.1f}"


def table(rows: list[dict[str, str]]) -> list[str]:
    head = "| task | method | frames | " + " | ".join(name for _, name in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (3 + len(COLUMNS))]
    for r in rows:
        values = " | ".join(cell(r.get(key, ""), key) for key, _ in COLUMNS)
        lines.append(f"| {r['task']} | {r['method']} | {int(r['frames']):,} | {values} |")
    return lines


def main() -> None:
    intro = (
        "# Seed 10 of every method (final evaluation, 5 episodes each)\n\n"
        "From `../study4/summary.csv`, `../study4/rlpd/summary.csv` and `summary.csv`, by "
        "`python results/study5/seed10_table.py`. One seed per method: what each run ended at."
    )
    text = "\n".join([intro, "", *table(seed_rows())]) + "\n"
    (HERE / "seed10.md").write_text(text)
    print(f"written {HERE / 'seed10.md'}")


if __name__ == "__main__":
    main()
