"""The held-out sweep's bookkeeping (``gen2real sweep``, flows/sweep.py): one row per object run,
what failed where, the table, the plot.

A row says, for each evaluated variant, its success rate (at each randomization strength), the
share of fingertip contacts on the part the instruction asked for, and **why its trials
failed**: for each of the paper's four criteria, how many failed trials broke it (a trial can break
several), and the criterion broken most (``failed_by``). A run that did not reach its evaluation
says which stage failed instead (``failed_stage``, and the stage's error).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from gen2real.ops.nightly import VARIANTS, trend_row


def failure_causes(trials: pd.DataFrame, thresholds: dict[str, float], strength: str = "default") -> dict:
    """Per variant: its failed trials at ``strength`` and, per criterion, how many of them broke it
    (``diverged``: the simulation blew up)."""
    from gen2real.control.evaluate import CRITERIA  # criterion → (worst-step column, threshold's name)

    if "strength" in trials:
        trials = trials[trials["strength"] == strength]
    out = {}
    for variant, df in trials.groupby("variant", sort=False):
        failed = df[~df["success"].astype(bool)]
        causes = {
            name: int((failed[col] >= thresholds[thr]).sum()) for name, (col, thr) in CRITERIA.items() if col in failed
        }
        if "diverged" in failed:
            causes["diverged"] = int(failed["diverged"].astype(bool).sum())
        out[str(variant)] = {"trials": len(df), "failed": len(failed), "causes": causes}
    return out


def sweep_row(
    object_id: str,
    instruction: str | None,
    profile: str,
    summary: dict[str, Any] | None,
    error: str | None,
    metrics: dict[str, dict[str, Any]],
    causes: dict[str, dict],
    asked_part: str | None = None,
) -> dict[str, Any]:
    """One object's row (see the module docstring); ``causes``: :func:`failure_causes` of its
    evaluation (empty when it has none); ``asked_part``: the part its instruction asks for (a
    suite's run), and ``as_asked`` says whether the run's strategy grasps that part."""
    base = trend_row({}, object_id, profile, "", summary, error, metrics)
    strategy = (summary or {}).get("strategy") or {}
    row: dict[str, Any] = {
        "object": object_id,
        "instruction": instruction,
        "strategy": strategy.get("name"),
        "part": strategy.get("part"),
        "state": base["state"],
        "failed_stage": base["failed_stage"],
        "error": error,
        "seconds": base["seconds"],
    }
    if asked_part is not None:
        row["asked_part"] = asked_part
        row["as_asked"] = None if strategy.get("part") is None else strategy.get("part") == asked_part
    row.update({k: v for k, v in base.items() if k.startswith("seconds.")})
    ev = metrics.get("evaluate", {})
    for v in VARIANTS:
        row[f"success.{v}"] = ev.get(f"{v}.success_rate")
        for key, val in ev.items():
            if key.startswith(f"{v}.success_rate@"):
                row[f"success.{v}@{key.split('@', 1)[1]}"] = val
        row[f"contact_on_part.{v}"] = ev.get(f"{v}.contact_on_part")
        c = causes.get(v)
        if c:
            row[f"failed.{v}"] = c["failed"]
            for name, n in c["causes"].items():
                row[f"failed.{v}.{name}"] = n
            broken = {k: n for k, n in c["causes"].items() if n}
            row[f"failed_by.{v}"] = max(broken, key=broken.get) if broken else None
    return row


def _pct(v: Any) -> str:
    return "—" if v is None or pd.isna(v) else f"{100 * float(v):.1f} %"


def markdown_table(rows: list[dict[str, Any]], variants: tuple[str, ...] = ("residual", "replay")) -> str:
    """The sweep's table: per object its strategy, each variant's success and main failure cause,
    the fingertips' share on the part, the failing stage, the wall time; and the means. A suite's
    rows (with ``asked_part``) add the instruction, the part asked for, and the share on the part
    of every variant."""
    suite = any(r.get("asked_part") for r in rows)
    contacts = variants if suite else ("residual",)
    head = (
        ["object"]
        + (["instruction", "asked"] if suite else [])
        + ["strategy"]
        + [f"{v}" for v in variants]
        + [f"contacts on part ({v})" for v in contacts]
        + ["failed at / by", "minutes"]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        why = (
            r["failed_stage"]
            or ", ".join(f"{v}: {r.get(f'failed_by.{v}')}" for v in variants if r.get(f"failed_by.{v}"))
            or ""
        )
        cells = [r["object"]]
        if suite:
            mark = {True: "", False: " (read as another part)", None: ""}[r.get("as_asked")]
            cells += [r.get("instruction") or "—", f"{r.get('asked_part') or '—'}{mark}"]
        cells += [r.get("strategy") or "—"] + [_pct(r.get(f"success.{v}")) for v in variants]
        cells += [_pct(r.get(f"contact_on_part.{v}")) for v in contacts]
        cells += [why, "—" if r.get("seconds") is None else f"{r['seconds'] / 60:.1f}"]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    frame = pd.DataFrame(rows)
    means = ["**mean**"] + (["", ""] if suite else []) + [""]
    means += [
        _pct(pd.to_numeric(frame.get(f"success.{v}"), errors="coerce").fillna(0.0).mean())
        if f"success.{v}" in frame
        else "—"
        for v in variants
    ]
    means += [
        _pct(pd.to_numeric(frame[f"contact_on_part.{v}"], errors="coerce").mean())
        if suite and f"contact_on_part.{v}" in frame
        else ""
        for v in contacts
    ]
    lines.append("| " + " | ".join([*means, "", ""]) + " |")
    return (
        "\n".join(lines)
        + (
            "\n\nA failed run counts 0 in the mean. failed by: the criterion most failed trials "
            "broke (rotation, translation, joint_position, fingertip_position, diverged).\n"
        )
        + strength_table(rows, variants)
    )


def strength_table(rows: list[dict[str, Any]], variants: tuple[str, ...] = ("residual", "replay")) -> str:
    """Each object's success per variant at each randomization strength it was evaluated at
    (``evaluate.strengths``), and the means; empty when every run was evaluated at the default
    strength alone."""
    from gen2real.config.schema import RANDOMIZE_STRENGTHS

    cols = [(v, s) for v in variants for s in RANDOMIZE_STRENGTHS if any(f"success.{v}@{s}" in r for r in rows)]
    if all(s == "default" for _, s in cols):
        return ""
    head = ["object"] + [f"{v} @ {s}" for v, s in cols]
    lines = ["", "Success against randomization strength (control.randomize: none, default, strong = twice as wide):",
             "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]  # fmt: skip
    for r in rows:
        lines.append("| " + " | ".join([r["object"]] + [_pct(r.get(f"success.{v}@{s}")) for v, s in cols]) + " |")
    frame = pd.DataFrame(rows)
    means = [_pct(pd.to_numeric(frame.get(f"success.{v}@{s}"), errors="coerce").fillna(0.0).mean())
             if f"success.{v}@{s}" in frame else "—" for v, s in cols]  # fmt: skip
    lines.append("| " + " | ".join(["**mean**", *means]) + " |")
    return "\n".join(lines) + "\n"


def plot_success(rows: list[dict[str, Any]], path: Path, variants: tuple[str, ...] = ("residual", "replay")) -> Path:
    """Bars: each object's success per variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    objects = [r["object"] for r in rows]
    x = np.arange(len(objects))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(objects) + 2), 4.0))
    w = 0.8 / len(variants)
    for i, v in enumerate(variants):
        vals = [100.0 * float(r.get(f"success.{v}") or 0.0) for r in rows]
        ax.bar(x + (i - (len(variants) - 1) / 2) * w, vals, w, label=v)
    ax.set_xticks(x, objects, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.legend()
    ax.set_title("held-out sweep: success per object")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
