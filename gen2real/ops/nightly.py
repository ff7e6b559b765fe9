"""The nightly evaluation's bookkeeping: one trend-table row per object and night, the regressions
against the last night, the report's plots and markdown (the flow is ``flows/nightly.py``).

The trend table is one parquet file, ``<GEN2REAL_HOME>/nightly/trend.parquet``, appended to under
a file lock; a row per (night, object):

====================  ==============================================================================
column                meaning
====================  ==============================================================================
night, date           the nightly flow run's id and its start (UTC, ISO 8601)
commit                the checkout's ``git`` commit (``-dirty`` with uncommitted changes)
config_digest         sha256 (16 hex) of the object run's resolved config (without server, nightly)
object, profile       the run
state, failed_stage   ``ok`` or ``failed`` (then the stage that failed, or ``run``), ``error``
success.<variant>     success rate of each evaluated variant (residual, replay, absolute), 0-1
mpjpe_mm, add_s_mm    perception errors of the PerceptionReport (hand MPJPE in the world, ADD-S)
retarget_tip_mm       mean fingertip error of the retargeting
seconds.<stage>       wall time of each stage (a cached stage takes about 0 s), ``seconds`` the run's
====================  ==============================================================================
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pandas as pd

VARIANTS = ("residual", "replay", "absolute")


def config_digest(cfg) -> str:
    """What the object's run computed with: its resolved config without the sections that only
    say where and when it runs."""
    doc = cfg.model_dump(mode="json", exclude={"server", "nightly", "store"})
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def trend_row(night: dict[str, Any], object_id: str, profile: str, digest: str, summary: dict[str, Any] | None,
              error: str | None, metrics: dict[str, dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
    """One object's row; ``summary`` the per-object run's (None when it did not run at all),
    ``metrics`` the manifests' metrics of its evaluate, perception_quality and retarget stages."""
    row: dict[str, Any] = {**night, "object": object_id, "profile": profile, "config_digest": digest}
    row.update(state="ok" if error is None else "failed", failed_stage=None, error=error)
    stages = (summary or {}).get("stages", [])
    for r in stages:
        row[f"seconds.{r['name']}"] = r.get("seconds")
        if r.get("state") == "Failed" and row["failed_stage"] is None:
            row["failed_stage"] = r["name"]
    if error is not None and row["failed_stage"] is None:
        row["failed_stage"] = "run"
    row["seconds"] = (summary or {}).get("seconds")
    ev = metrics.get("evaluate", {})
    for v in VARIANTS:
        row[f"success.{v}"] = ev.get(f"{v}.success_rate")
    pq = metrics.get("perception_quality", {})
    row["mpjpe_mm"] = pq.get("mpjpe_world_mm")
    row["add_s_mm"] = pq.get("add_s_mm")
    row["retarget_tip_mm"] = metrics.get("retarget", {}).get("tip_error_mm_mean")
    return row


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path.with_suffix(".lock"), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def read_trend(path: Path) -> pd.DataFrame:
    """The trend table (empty when there is none yet).

    Raises:
        ValueError: the file is not a readable parquet trend table (it is left as it is).
    """
    if not path.exists():
        return pd.DataFrame()
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # pyarrow's errors have no common base
        raise ValueError(f"the trend table {path} cannot be read ({type(exc).__name__}: {exc}); "
                         "move it away to start a new one") from exc  # fmt: skip


def append_trend(path: Path, rows: list[dict[str, Any]]) -> pd.DataFrame:
    """Append ``rows`` to the table at ``path`` (atomically, under a lock); the whole table."""
    with _locked(path):
        old = read_trend(path)
        new = pd.DataFrame(rows)
        table = new if old.empty else pd.concat([old, new], ignore_index=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        table.to_parquet(tmp, index=False)
        os.replace(tmp, path)
    return table


@dataclass(frozen=True)
class Regression:
    object: str
    kind: str  # "success" | "wall_time" | "failed"
    what: str  # the variant or stage
    before: float | None
    now: float | None
    message: str

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _num(v: Any) -> float | None:
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(f) else f


def _last_night(table: pd.DataFrame, row: pd.Series, idx) -> pd.Series | None:
    """The object's row of the night before ``row``'s (at index ``idx``): the last one appended
    before it. The table's index is its append order (the order the nights ran): two nights can
    share a timestamp's second, and a clock can step back."""
    earlier = table[(table["object"] == row["object"]) & (table["night"] != row["night"]) & (table.index < idx)]
    return None if earlier.empty else earlier.iloc[-1]


def regressions(table: pd.DataFrame, night: str, success_drop_points: float, wall_time_factor: float,
                min_stage_seconds: float) -> list[Regression]:  # fmt: skip
    """This night's regressions against each object's last earlier night: success of a variant
    down more than ``success_drop_points``, a stage's wall time up more than ``wall_time_factor``
    (stages under ``min_stage_seconds`` on both nights, cached ones among them, are not compared),
    or a run that failed where the last night's did not."""
    if table.empty:
        return []
    now = table[table["night"] == night]
    found: list[Regression] = []
    for idx, row in now.iterrows():
        prev = _last_night(table, row, idx)
        if prev is None:
            continue
        obj = row["object"]
        if row["state"] == "failed" and prev["state"] != "failed":
            found.append(Regression(obj, "failed", str(row["failed_stage"]), None, None,
                                    f"{obj}: the run failed at {row['failed_stage']}: {row['error']}"))  # fmt: skip
            continue
        for v in VARIANTS:
            a, b = _num(prev.get(f"success.{v}")), _num(row.get(f"success.{v}"))
            if a is not None and b is not None and (a - b) * 100.0 > success_drop_points:
                message = f"{obj}: {v} success {a:.1%} → {b:.1%} ({(b - a) * 100:+.1f} points)"
                found.append(Regression(obj, "success", v, a, b, message))
        for col in [c for c in row.index if c.startswith("seconds.")]:
            a, b = _num(prev.get(col)), _num(row.get(col))
            if a is None or b is None or max(a, b) < min_stage_seconds or a <= 0:
                continue
            if b / a > wall_time_factor and b >= min_stage_seconds:
                stage = col.split(".", 1)[1]
                message = f"{obj}: stage {stage} took {b:.1f} s, {b / a:.2f}× the last night's {a:.1f} s"
                found.append(Regression(obj, "wall_time", stage, a, b, message))
    return found


def plot_success(table: pd.DataFrame, path: Path) -> Path:
    """Residual success per object over the nights (one line per object)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.0), dpi=110)
    nights = table.drop_duplicates("night").sort_values("date")
    order = {n: i for i, n in enumerate(nights["night"])}
    labels = [f"{d[:10]} {d[11:16]}\n{c[:7]}" for d, c in zip(nights["date"], nights["commit"], strict=True)]
    markers = "osD^vP*Xh<>p"
    for k, (obj, g) in enumerate(table.groupby("object")):  # distinct markers: equal lines stay visible
        g = g.assign(x=g["night"].map(order)).sort_values("x")
        ax.plot(g["x"], 100.0 * g["success.residual"].astype(float), marker=markers[k % len(markers)],
                markersize=9 - 1.5 * (k % 4), label=obj)  # fmt: skip
    ax.set_xticks(range(len(labels)), labels, fontsize=7)
    ax.set_ylim(-5, 105)
    ax.set_ylabel("residual PPO success (%)")
    ax.set_title("success per object, night by night")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_wall_time(table: pd.DataFrame, night: str, path: Path) -> Path:
    """Wall time per stage of this night's runs, stacked per object."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = table[table["night"] == night]
    cols = [c for c in table.columns if c.startswith("seconds.") and rows[c].notna().any()]
    fig, ax = plt.subplots(figsize=(9.0, 4.0), dpi=110)
    bottom = np.zeros(len(rows))
    colours = plt.get_cmap("tab20")(np.arange(len(cols)) % 20)  # one colour per stage
    for c, colour in zip(cols, colours, strict=True):
        v = rows[c].astype(float).fillna(0.0).to_numpy()
        ax.bar(rows["object"], v, bottom=bottom, label=c.split(".", 1)[1], color=colour)
        bottom += v
    ax.set_ylabel("seconds")
    ax.set_title(f"wall time per stage, night {str(rows['date'].iloc[0])[:16] if len(rows) else ''}")
    ax.tick_params(axis="x", labelrotation=20, labelsize=7)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _pct(v: Any) -> str:
    f = _num(v)
    return "-" if f is None else f"{100 * f:.1f}"


def markdown_report(table: pd.DataFrame, night: str, found: list[Regression], plots: dict[str, Path]) -> str:
    """The night's report: each object's row against its last night, the regressions, the plots."""
    now = table[table["night"] == night]
    head = now.iloc[0]
    lines = [f"# Nightly evaluation {str(head['date'])[:19]} · commit `{head['commit']}`", "",
             f"{len(now)} objects, profile `{head['profile']}`, night `{night}`", ""]  # fmt: skip
    lines += ["| object | state | residual | replay | absolute | Δ residual | MPJPE mm | ADD-S mm | seconds |",
              "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for idx, r in now.iterrows():
        prev = _last_night(table, r, idx)
        delta = "-"
        if prev is not None:
            a, b = _num(prev["success.residual"]), _num(r["success.residual"])
            if a is not None and b is not None:
                delta = f"{(b - a) * 100:+.1f}"
        state = r["state"] if r["state"] == "ok" else f"failed at {r['failed_stage']}"
        mp, ad, sec = _num(r.get("mpjpe_mm")), _num(r.get("add_s_mm")), _num(r.get("seconds"))
        lines.append(f"| {r['object']} | {state} | {_pct(r['success.residual'])} | {_pct(r['success.replay'])} | "
                     f"{_pct(r['success.absolute'])} | {delta} | {'-' if mp is None else f'{mp:.1f}'} | "
                     f"{'-' if ad is None else f'{ad:.1f}'} | {'-' if sec is None else f'{sec:.0f}'} |")  # fmt: skip
    lines += ["", f"## Regressions: {len(found)}", ""]
    lines += [f"- **{g.kind}** {g.message}" for g in found] or ["- none against the last night"]
    lines += ["", "## Plots", ""] + [f"![{k}]({p.name}) `{p}`" for k, p in plots.items()]
    return "\n".join(lines) + "\n"
