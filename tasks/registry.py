"""Every stage task of :mod:`tasks`, found by import (no stage task imports this module, so it is
in no stage's code digest)."""

from __future__ import annotations

from prefect import Task

from tasks.caching import StageCachePolicy, code_digest


def stage_codes() -> dict[str, tuple[str, str]]:
    """Stage name → (version, code digest) of every stage task in :mod:`tasks` today: what an
    artifact's manifest must say to be one today's code would make (``gen2real gc``)."""
    import importlib
    import pkgutil

    import tasks

    out: dict[str, tuple[str, str]] = {}
    for info in pkgutil.iter_modules(tasks.__path__):
        module = importlib.import_module(f"tasks.{info.name}")
        for value in vars(module).values():
            policy = getattr(value, "cache_policy", None) if isinstance(value, Task) else None
            if isinstance(policy, StageCachePolicy) and value.fn.__module__ == module.__name__:
                out[policy.stage] = (str(policy.version), code_digest(policy.module))
    return out
