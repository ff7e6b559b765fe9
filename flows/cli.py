"""The ``gen2real`` command.

    gen2real run OBJECT [--instruction TEXT] [--profile P] [--seed N] [--set k=v ...] [--json]
    gen2real inspect ID [--json]
    gen2real ls [--type T] [--json]
    gen2real objects
    gen2real config [--profile P] [--set k=v ...] [--json]
    gen2real bench [--profile P]

Prefect's home defaults to ``$GEN2REAL_HOME/prefect`` and its embedded server is used
unless ``PREFECT_API_URL`` points at a started ``prefect server``.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table
from rich.tree import Tree

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Gen2Real: grasping from one generated video.")
out = Console()
err = Console(stderr=True)


def _prepare_env(quiet: bool = False) -> None:
    """Point Prefect at the Gen2Real home before Prefect is imported."""
    from gen2real.home import Home

    home = Home.from_env().ensure()
    os.environ.setdefault("PREFECT_HOME", str(home.prefect))
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    os.environ.setdefault("PREFECT_UI_ENABLED", "false")
    if quiet:
        os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
        os.environ.setdefault("PREFECT_LOGGING_TO_API_WHEN_MISSING_FLOW", "ignore")


def _fail(message: str, code: int = 2) -> None:
    err.print(f"[bold red]error:[/] {message}", highlight=False)
    raise typer.Exit(code)


def _store(profile: str = "default", overrides: list[str] | None = None):
    from gen2real.config import load_config
    from gen2real.home import Home
    from gen2real.store import ArtifactStore

    cfg = load_config(profile, overrides or [])
    home = Home.from_env().ensure()
    return ArtifactStore(home.store_url(cfg.store.root), cache_dir=home.root / "cache")


@app.command()
def run(
    object_id: Annotated[str, typer.Argument(metavar="OBJECT", help="YCB id, e.g. 025_mug")],
    instruction: Annotated[str | None, typer.Option(help="grasp instruction")] = None,
    profile: Annotated[str, typer.Option(help="quick | default | paper")] = "default",
    seed: Annotated[int, typer.Option(help="run seed")] = 0,
    set_: Annotated[list[str] | None, typer.Option("--set", help="config override key.sub=value")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print only one JSON object")] = False,
    until: Annotated[str | None, typer.Option(help="stop after this stage, e.g. perception_quality")] = None,
) -> None:
    """Run the per-object flow; print each stage's state, artifact and seconds."""
    from gen2real.config import load_config
    from gen2real.demo.language import StrategyBook
    from gen2real.errors import Gen2RealError
    from gen2real.objects import ObjectCatalog

    overrides = list(set_ or [])
    try:  # fail fast, before Prefect's server starts
        load_config(profile, overrides)
        info = ObjectCatalog().get(object_id)
        StrategyBook().choose(object_id, instruction, info.name)
    except Gen2RealError as exc:
        _fail(str(exc))
    _prepare_env(quiet=as_json)
    from flows.per_object import STAGES, StageFailedError, object_flow

    if until is not None and until not in STAGES:
        _fail(f"--until {until!r} is not a stage; stages: {', '.join(STAGES)}")

    state = object_flow(
        object_id=object_id,
        instruction=instruction,
        profile=profile,
        seed=seed,
        overrides=overrides,
        until=until,
        return_state=True,
    )
    result = state.result(raise_on_failure=False)
    if isinstance(result, StageFailedError):
        summary, code = result.summary, 1
    elif isinstance(result, BaseException):
        _fail(f"flow failed: {type(result).__name__}: {result}", 1)
    else:
        summary, code = result, 0
    if as_json:
        keys = ("flow_run_id", "object", "demo_source", "stages", "seconds")
        doc = {k: summary.get(k) for k in keys}
        doc["stages"] = [{k: r.get(k) for k in ("name", "state", "artifact_id", "seconds")} for r in summary["stages"]]
        sys.stdout.write(json.dumps(doc) + "\n")
    else:
        _print_summary(summary)
    raise typer.Exit(code)


def _print_summary(summary: dict[str, Any]) -> None:
    table = Table(title=f"{summary['object']} · profile {summary['profile']} · seed {summary['seed']}")
    for col in ("stage", "state", "artifact id", "seconds"):
        table.add_column(col, justify="right" if col == "seconds" else "left")
    colours = {"Completed": "green", "Cached": "cyan", "Failed": "red"}
    for r in summary["stages"]:
        c = colours.get(r["state"], "white")
        table.add_row(
            r["name"],
            f"[{c}]{r['state']}[/]",
            (r["artifact_id"] or "-")[:16],
            f"{r['seconds']:.2f}",
        )
    out.print(table)
    for r in summary["stages"]:
        if r.get("error"):
            err.print(f"[red]{r['name']}[/]: {r['error']}", highlight=False)
    out.print(
        f"flow run {summary['flow_run_id']} · {summary['seconds']:.2f} s · "
        f"demo_source {summary['demo_source']} · store {summary['store']}"
    )


@app.command()
def inspect(
    artifact_id: Annotated[str, typer.Argument(metavar="ID", help="artifact id or unique prefix")],
    as_json: Annotated[bool, typer.Option("--json", help="print the manifest as one JSON object")] = False,
) -> None:
    """An artifact's manifest (verified against its payload) and its lineage."""
    from gen2real.errors import Gen2RealError

    try:
        store = _store()
        art = store.get(artifact_id)
        lineage = store.lineage(art.id)
    except Gen2RealError as exc:
        _fail(str(exc))
    m = art.manifest
    if as_json:
        sys.stdout.write(m.model_dump_json() + "\n")
        return
    table = Table(title=f"{m.type} {m.id}", show_header=False)
    table.add_column("field")
    table.add_column("value", overflow="fold")
    for field in (
        "type",
        "schema_version",
        "stage",
        "stage_version",
        "backend",
        "seed",
        "created_at",
    ):
        table.add_row(field, str(getattr(m, field)))
    table.add_row("uri", art.uri)
    for name, entry in m.files.items():
        table.add_row(f"file {name}", f"{entry.size} B  sha256 {entry.sha256[:16]}")
    for k, v in sorted(m.metrics.items()):
        table.add_row(f"metric {k}", f"{v:.6g}" if isinstance(v, float) else str(v))
    for k, v in sorted(m.timings.items()):
        table.add_row(f"seconds {k}", f"{v:.3f}")
    out.print(table)
    tree = Tree(f"[bold]{m.type}[/] {m.id[:12]} ({m.stage})")

    def grow(node: Tree, lin: dict[str, Any]) -> None:
        for role, parent in lin["parents"].items():
            if parent.get("missing"):
                node.add(f"{role}: [red]{parent['id'][:12]} missing[/]")
            else:
                grow(
                    node.add(f"{role}: [bold]{parent['type']}[/] {parent['id'][:12]} ({parent['stage']})"),
                    parent,
                )

    grow(tree, lineage)
    out.print(tree)


@app.command("ls")
def ls_(
    type_: Annotated[str | None, typer.Option("--type", help="only this artifact type")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="one JSON array")] = False,
) -> None:
    """List the artifacts in the store, newest first."""
    rows, damaged = [], []
    for m in _store().iter_manifests():
        if isinstance(m, tuple):
            damaged.append(m)
            continue
        if type_ and m.type != type_:
            continue
        rows.append(
            {
                "id": m.id,
                "type": m.type,
                "stage": m.stage,
                "object": m.provenance.get("object_id"),
                "seed": m.seed,
                "created_at": m.created_at,
                "bytes": sum(f.size for f in m.files.values()),
            }
        )
    rows.sort(key=lambda r: r["created_at"], reverse=True)
    if as_json:
        sys.stdout.write(json.dumps(rows) + "\n")
        return
    table = Table(title=f"{len(rows)} artifacts")
    for col in ("id", "type", "stage", "object", "seed", "created", "size"):
        table.add_column(col)
    for r in rows:
        table.add_row(
            r["id"][:12],
            r["type"],
            r["stage"],
            str(r["object"]),
            str(r["seed"]),
            r["created_at"][:19],
            f"{r['bytes'] / 1024:.0f} KiB",
        )
    out.print(table)
    for artifact_id, exc in damaged:
        err.print(f"[red]damaged[/] {artifact_id[:12]}: {exc}", highlight=False)


@app.command()
def objects() -> None:
    """The YCB object ids available (paper objects marked)."""
    from gen2real.objects import ObjectCatalog

    cat = ObjectCatalog()
    for object_id in cat.ids:
        info = cat.get(object_id)
        mark = "*" if object_id in cat.paper_objects else " "
        mass = f"{info.mass * 1000:.0f} g" if info.mass else "-"
        out.print(f"{mark} {object_id:28s} {info.name:28s} {mass}", highlight=False)


@app.command("config")
def config_(
    profile: Annotated[str, typer.Option(help="quick | default | paper")] = "default",
    set_: Annotated[list[str] | None, typer.Option("--set", help="config override key.sub=value")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print only the resolved config as one JSON object")] = False,
) -> None:
    """The resolved config: each dotted key, its value and its description."""
    from gen2real.config import load_config, render_config
    from gen2real.errors import ConfigError

    try:
        cfg = load_config(profile, list(set_ or []))
    except ConfigError as exc:
        _fail(str(exc))
    sys.stdout.write(json.dumps(cfg.model_dump(mode="json")) + "\n" if as_json else render_config(cfg))


@app.command()
def bench(
    profile: Annotated[str, typer.Option(help="profile of the flow being re-run")] = "quick",
    object_id: Annotated[str, typer.Option("--object", help="object of the cached flow")] = "025_mug",
    repeats: Annotated[int, typer.Option(help="timed repetitions per figure")] = 9,
    only: Annotated[
        list[str] | None,
        typer.Option(help="run only these sections (repeatable): flow, mcap, demo, perception, retarget, control"),
    ] = None,
) -> None:
    """Print benchmark figures: cached vs no-op flow, MCAP, demonstrator and depth, perception,
    retargeting vs dex-retargeting, the grasping environment and PPO."""
    _prepare_env(quiet=True)
    from flows.bench import run_benchmarks

    try:
        run_benchmarks(profile=profile, object_id=object_id, repeats=repeats, console=out, only=tuple(only or ()))
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="--only") from e


def main() -> None:
    app()


if __name__ == "__main__":
    main()
