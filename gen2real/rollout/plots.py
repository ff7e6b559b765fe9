"""The RolloutLog's figures: commanded vs reached wrist, and each hand actuator's command and
position, over one recorded trial."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def tracking_figure(path: Path, recorded: dict, title: str) -> None:
    """Top: the wrist's commanded and reached x, y, z (world, every servo cycle) and the distance
    between them; bottom: each hand actuator's command and joint angle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = recorded["cycles"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True, constrained_layout=True)
    if not c:
        axes[0].text(0.5, 0.5, "no servo cycle ran (stopped or out of reach before the first)", ha="center")
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return
    t = np.array([x["t"] for x in c])
    cmd = np.array([x["wrist_cmd"][:3, 3] for x in c])
    got = np.array([x["wrist"][:3, 3] for x in c])
    for k, (name, colour) in enumerate(zip("xyz", ("tab:red", "tab:green", "tab:blue"), strict=True)):
        axes[0].plot(t, cmd[:, k], "--", color=colour, lw=1.2, label=f"{name} commanded")
        axes[0].plot(t, got[:, k], "-", color=colour, lw=0.9, label=f"{name} reached")
    axes[0].set_ylabel("wrist position (m, world)")
    axes[0].legend(ncol=3, fontsize=7)
    err = np.linalg.norm(cmd - got, axis=1) * 1000
    axes[1].plot(t, err, color="k", lw=0.9)
    axes[1].set_ylabel("|commanded - reached| (mm)")
    axes[1].set_title(f"wrist tracking: p50 {np.median(err):.2f} mm, max {err.max():.2f} mm", fontsize=9)
    hc = np.array([x["hand_cmd"] for x in c])
    hq = np.array([x["hand"] for x in c])
    for k, name in enumerate(recorded["register_names"]):
        line = axes[2].plot(t, hc[:, k], "--", lw=1.0, label=f"{name} command")[0]
        axes[2].plot(t, hq[:, k], "-", lw=0.8, color=line.get_color())
    axes[2].set_ylabel("hand actuator (rad): -- command, - joint")
    axes[2].set_xlabel("s (simulated)")
    axes[2].legend(ncol=3, fontsize=7)
    for e in recorded["events"]:
        for ax in axes:
            ax.axvline(e["t"], color="tab:red", lw=1.5)
        axes[0].annotate(f"safety stop: {e['rule']}", (e["t"], axes[0].get_ylim()[1]), fontsize=8, color="tab:red",
                         va="top")  # fmt: skip
    fig.suptitle(title)
    fig.savefig(path, dpi=90)
    plt.close(fig)
