"""What each task shows in the Prefect UI: a link to its artifact and a table of metrics."""

from __future__ import annotations

import re
from typing import Any

from prefect.artifacts import create_link_artifact, create_markdown_artifact, create_table_artifact

from gen2real.store import StoredArtifact


def artifact_key(*parts: str) -> str:
    """A Prefect artifact key: lowercase letters, digits and dashes only."""
    return re.sub(r"[^a-z0-9-]+", "-", "-".join(parts).lower()).strip("-")


def _fmt(value: Any) -> Any:
    if isinstance(value, float):
        return float(f"{value:.6g}")
    return value


def _in_run() -> bool:
    from prefect.context import FlowRunContext, TaskRunContext

    return FlowRunContext.get() is not None or TaskRunContext.get() is not None


class Progress:
    """A Prefect progress artifact (0-100 %) for a long stage; silent outside a run."""

    def __init__(self, key: str, description: str):
        from prefect.artifacts import create_progress_artifact

        self._id = None
        if _in_run():
            self._id = create_progress_artifact(progress=0.0, key=key, description=description)

    def update(self, percent: float) -> None:
        from prefect.artifacts import update_progress_artifact

        if self._id is not None:
            update_progress_artifact(self._id, progress=float(min(max(percent, 0.0), 100.0)))


def publish(stage: str, subject: str, artifact: StoredArtifact, summary: str = "") -> None:
    """Link, metrics table and a short markdown summary for one stored artifact.

    Outside a flow or task run (a task's logic called through ``task.fn``) there is no run
    to attach them to, and nothing is published.
    """
    if not _in_run():
        return
    m = artifact.manifest
    key = artifact_key(stage, subject)
    create_link_artifact(
        key=key,
        link=artifact.uri,
        link_text=f"{m.type} {m.id[:12]}",
        description=f"{stage} artifact of {subject} (`gen2real inspect {m.id[:12]}`)",
    )
    rows = [{"metric": k, "value": _fmt(v)} for k, v in sorted(m.metrics.items())]
    rows += [{"metric": f"seconds.{k}", "value": _fmt(v)} for k, v in sorted(m.timings.items())]
    create_table_artifact(key=f"{key}-metrics", table=rows, description=f"{stage} metrics for {subject}")
    parents = "\n".join(f"- {role}: `{pid[:12]}`" for role, pid in m.parents.items()) or "- none"
    pictures = [n for n in m.files if n.endswith(".png")]
    for name in pictures:  # the plots and contact sheets a person wants to see
        create_link_artifact(
            key=artifact_key(stage, subject, name.rsplit(".", 1)[0]),
            link=f"{artifact.uri}/{name}",
            link_text=f"{name} ({m.type} {m.id[:12]})",
            description=f"{stage} picture of {subject}",
        )
    gallery = "\n".join(f"- [{n}]({artifact.uri}/{n})" for n in pictures)
    create_markdown_artifact(
        key=f"{key}-summary",
        markdown=(
            f"### {stage}: {subject}\n\n{summary}\n\n"
            f"**artifact** `{m.id}` ({m.type} v{m.schema_version}, backend `{m.backend}`)\n\n"
            f"**files**: {', '.join(f'`{n}`' for n in m.files)}\n\n**parents**\n{parents}\n"
            + (f"\n**pictures**\n{gallery}\n" if pictures else "")
        ),
        description=f"{stage} summary for {subject}",
    )


def publish_table(key: str, rows: list[dict[str, Any]], description: str) -> None:
    """A Prefect table artifact (silent outside a run)."""
    if _in_run():
        create_table_artifact(
            key=key, table=[{k: _fmt(v) for k, v in r.items()} for r in rows], description=description
        )
