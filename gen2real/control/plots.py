"""Figures of the control stages: success per criterion and variant."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: the summary columns the success figure and table show, with their labels
CRITERIA = {
    "success_rate": "success",
    "pass_rotation": "rotation < 30°",
    "pass_translation": "translation < 3 cm",
    "pass_joint_position": "joints < 8 cm",
    "pass_fingertip_position": "fingertips < 6 cm",
}


def success_figure(path: Path, summary: dict, title: str) -> None:
    """Bars of the fraction of trials passing each criterion, one colour per variant.

    Args:
        summary: variant → its summary row (``success_rate``, ``pass_*``, ``trials``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = list(CRITERIA)
    fig, ax = plt.subplots(figsize=(9, 3.4), constrained_layout=True)
    width = 0.8 / max(len(summary), 1)
    for i, (v, s) in enumerate(summary.items()):
        x = np.arange(len(cols)) + i * width
        bars = ax.bar(x, [s[c] for c in cols], width, label=v)
        ax.bar_label(bars, fmt="%.2f", fontsize=7)
    ax.set_xticks(np.arange(len(cols)) + width * (len(summary) - 1) / 2, list(CRITERIA.values()))
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("fraction of trials")
    ax.set_title(title)
    ax.legend()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def success_rows(summary: dict) -> list[dict]:
    """One table row per variant: its trials and the fraction passing each criterion."""
    return [{"variant": v, "trials": s["trials"], **{k: s[k] for k in CRITERIA}} for v, s in summary.items()]


def strength_figure(path: Path, summary: dict, strengths: tuple[str, ...], title: str) -> None:
    """Success against ``control.randomize``'s strength: one line per variant (its
    ``success_rate@<strength>``), the trials per point in the legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.4), constrained_layout=True)
    x = np.arange(len(strengths))
    for v, s in summary.items():
        y = [s[f"success_rate@{k}"] for k in strengths]
        ax.plot(x, y, marker="o", label=f"{v} ({s[f'trials@{strengths[0]}']} trials each)")
        for xi, yi in zip(x, y, strict=True):
            ax.annotate(f"{yi:.0%}", (xi, yi), textcoords="offset points", xytext=(0, 5), ha="center", fontsize=7)
    ax.set_xticks(x, list(strengths))
    ax.set_xlabel("randomization strength (control.randomize)")
    ax.set_ylim(-0.05, 1.1)
    ax.set_ylabel("success rate")
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def strength_rows(summary: dict, strengths: tuple[str, ...]) -> list[dict]:
    """One table row per variant: its success rate at each randomization strength."""
    return [{"variant": v, **{k: s[f"success_rate@{k}"] for k in strengths}} for v, s in summary.items()]
