"""What ``gen2real bench`` measures: figures timed side by side in one process, plus the
two-flows-at-once section (``parallel``), which times ``gen2real run`` subprocesses.

Modules: ``run`` (the sections and their tables), ``timing`` (shared helpers, imports none of
the others), ``perception``, ``retarget``, ``control`` and ``parallel`` (one section each).
Benchmarks use the library, the tasks and the flows; nothing there imports them. This file
imports nothing, so that importing a section module does not start Prefect.
"""
