"""Timing helpers shared by every benchmark module (this module imports none of the others)."""

from __future__ import annotations

import time
from collections.abc import Callable


def repeat_seconds(fn: Callable[[], object], repeats: int) -> list[float]:
    """Wall seconds of ``repeats`` calls of ``fn``, one entry per call (``time.perf_counter``)."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out
