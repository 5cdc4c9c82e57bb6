"""Which pairs of methods the report's probability-of-improvement table compares (``pairs=``).

- ``all`` (the default): every pair of methods of a task;
- ``one_change``: only pairs whose method labels differ in one key, the algo or one override
  (``drlr ref=bc demos.path=demos/expert`` against ``drlr ref=td3bc demos.path=demos/expert``,
  or against ``ibrl ref=bc demos.path=demos/expert``; not against ``ibrl ref=td3bc ...``). A
  study that crosses several factors compares each factor with the others held fixed, and its
  table stays readable: study 2's 12 methods give 24 pairs instead of 66.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence

from drlr import DrlrError

PAIRS = ("all", "one_change")


def label_keys(method: str) -> dict[str, str]:
    """A method label as keys: ``algo`` (its first word), then each ``key=value`` of the rest."""
    words = method.split()
    keys = {"algo": words[0] if words else ""}
    for word in words[1:]:
        key, _, value = word.partition("=")
        keys[key] = value
    return keys


def changed_keys(x: str, y: str) -> list[str]:
    """The keys whose values differ between two method labels (a key one lacks counts)."""
    a, b = label_keys(x), label_keys(y)
    return sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))


def method_pairs(methods: Iterable[str], pairs: str = "all") -> list[tuple[str, str]]:
    """The (X, Y) pairs to compare, in sorted order of the methods."""
    check_pairs(pairs)
    every = list(itertools.combinations(sorted(set(methods)), 2))
    if pairs == "all":
        return every
    return [(x, y) for x, y in every if len(changed_keys(x, y)) == 1]


def check_pairs(pairs: object) -> str:
    if pairs not in PAIRS:
        raise DrlrError(f"pairs={pairs!r}: choose {' or '.join(PAIRS)}")
    return str(pairs)


def describe(pairs: str, methods: Sequence[str]) -> str:
    """The table's first line: which pairs it holds."""
    if pairs == "all":
        return "Every pair of methods of a task (`pairs=one_change` keeps those that differ in one key)."
    return (
        "Only pairs of methods that differ in one key, the algo or one override (`pairs=one_change`; "
        f"`pairs=all` compares every pair): {len(method_pairs(methods, pairs))} of "
        f"{len(method_pairs(methods))} pairs."
    )
