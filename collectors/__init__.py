"""Collectors for a behaviour policy: single-process, multi-process sync and async."""

from drlr.collectors.factory import COLLECTOR_KINDS, make_collector

__all__ = ["COLLECTOR_KINDS", "make_collector"]
