"""The ``gen2real`` command.

    gen2real run OBJECT [--instruction TEXT] [--profile P] [--seed N] [--set k=v ...] [--json]
    gen2real rollout OBJECT [--backend sim-twin|hardware] [--execute] [--object-source sim|tracker]
    gen2real stages [--profile P] [--json]
    gen2real inspect ID [--json]
    gen2real ls [--type T] [--json]
    gen2real objects
    gen2real config [--profile P] [--set k=v ...] [--json]
    gen2real bench [--profile P]
    gen2real piom dataset KIND | train [--variant V] [--ship] | evaluate [--profile P]
    gen2real ablate [--profile P] [--object ID ...]
    gen2real nightly [--object ID ...] [--profile P] [--set k=v ...]
    gen2real server start | stop | status
    gen2real serve | deploy [--pool P] | worker [--pool P] [-n N]
    gen2real du | gc [--keep-last N] [--older-than DAYS] [--delete]

Prefect's home defaults to ``$GEN2REAL_HOME/prefect`` and its embedded server is used
unless ``PREFECT_API_URL`` points at a started ``prefect server``.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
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
    # a started `gen2real server` serves every run while it is up (GEN2REAL_SERVER=embedded: not this one)
    if not os.environ.get("PREFECT_API_URL") and os.environ.get("GEN2REAL_SERVER") != "embedded":
        from flows.server import running_url

        url = running_url(home)
        if url:
            os.environ["PREFECT_API_URL"] = url
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    os.environ.setdefault("PREFECT_UI_ENABLED", "false")
    # the embedded server starts in a subprocess; on a loaded 2-core machine it can take longer
    # than Prefect's default 20 s
    os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")
    if quiet:
        os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
        os.environ.setdefault("PREFECT_LOGGING_TO_API_WHEN_MISSING_FLOW", "ignore")


def _fail(message: str, code: int = 2) -> None:
    err.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


_THREADS_HELP = "threads for this process and its workers (sets GEN2REAL_THREADS; default: the cores it may use)"


def _apply_threads(threads: int | None) -> None:
    """The one thread setting (gen2real.threads), applied before the libraries that read it load."""
    from gen2real import threads as thread_setting
    from gen2real.errors import Gen2RealError

    try:
        thread_setting.apply(threads)
    except Gen2RealError as exc:
        _fail(str(exc))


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
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Prefect's log and tracebacks shown")] = False,
    threads: Annotated[int | None, typer.Option(min=1, help=_THREADS_HELP)] = None,
) -> None:
    """Run the per-object flow; print each stage's state, artifact and seconds.

    Everything knowable up front is checked before the first stage (and before Prefect starts);
    the full log, tracebacks included, goes to a file under GEN2REAL_HOME/logs.
    """
    _apply_threads(threads)  # first: open3d and torch read it when they load
    _, code = _object_run(object_id, instruction, profile, seed, list(set_ or []), as_json, until, verbose)
    raise typer.Exit(code)


def _object_run(object_id: str, instruction: str | None, profile: str, seed: int, overrides: list[str], as_json: bool,
                until: str | None, verbose: bool) -> tuple[dict | None, int]:  # fmt: skip
    """The per-object flow, checked first, its summary printed: ``(summary, exit code)``."""
    from gen2real.errors import Gen2RealError

    _prepare_env(quiet=as_json)
    log_path = _log_to_file(verbose)
    from flows.validate import validate_run

    try:
        plan = validate_run(object_id, instruction, profile, seed, overrides, until)
    except Gen2RealError as exc:
        _print_check_failure(exc, profile, overrides, until, as_json)
        raise typer.Exit(2) from None
    from flows.lifetime import RunInterrupted, run_lifetime
    from flows.per_object import StageFailedError, object_flow

    try:
        with run_lifetime():  # Ctrl-C ends the run within seconds; after kill -9 no process it started runs on
            state = object_flow(object_id=object_id, instruction=instruction, profile=profile, seed=seed,
                                overrides=overrides, until=until, return_state=True)  # fmt: skip
            result = state.result(raise_on_failure=False)
    except RunInterrupted as exc:  # during a stage: its row says Interrupted
        result = exc
    except Exception as exc:  # Prefect itself failed (its server did not start, ...): one line, the rest logged
        import logging

        logging.getLogger("gen2real").exception("the flow could not run")
        _fail(f"the flow could not run: {type(exc).__name__}: {exc} (full log: {log_path})", 1)
    if isinstance(result, RunInterrupted):
        summary, code = result.summary, 130
    elif isinstance(result, StageFailedError):
        summary, code = result.summary, 1
    elif isinstance(result, BaseException):
        _fail(f"flow failed: {type(result).__name__}: {result} (full log: {log_path})", 1)
    else:
        summary, code = result, 0
    if as_json:
        keys = ("flow_run_id", "object", "instruction", "strategy", "demo_source", "stages", "seconds")
        doc = {k: summary.get(k) for k in keys}
        doc["stages"] = [{k: r.get(k) for k in ("name", "state", "artifact_id", "seconds", "error")}
                         for r in summary["stages"]]  # fmt: skip
        doc["log"] = str(log_path)
        sys.stdout.write(json.dumps(doc) + "\n")
    else:
        _print_summary(summary, plan, log_path)
        if isinstance(result, RunInterrupted):
            err.print(f"[bold yellow]interrupted:[/] {result}", highlight=False)
    return summary, code


@app.command()
def rollout(
    object_id: Annotated[str, typer.Argument(metavar="OBJECT", help="YCB id, e.g. 025_mug")],
    backend: Annotated[
        str, typer.Option(help="sim-twin (the UR5e twin in MuJoCo) | hardware (the real robot)")
    ] = "sim-twin",
    execute: Annotated[
        bool, typer.Option("--execute", help="hardware: send the commands, after a confirmation")
    ] = False,
    object_source: Annotated[str | None, typer.Option(help="sim | tracker: the policy's object pose")] = None,
    profile: Annotated[str, typer.Option(help="quick | default | paper")] = "default",
    seed: Annotated[int, typer.Option(help="run seed")] = 0,
    set_: Annotated[list[str] | None, typer.Option("--set", help="config override key.sub=value")] = None,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Prefect's log and tracebacks shown")] = False,
) -> None:
    """The per-object flow through stage 9: the trained policy on a UR5e with the hand on its flange.

    sim-twin: randomized trials in the twin beside evaluate's floating-wrist rates. hardware: a dry
    run by default (every command computed against the twin, checked by the safety layer and
    logged; nothing sent); --execute asks you to confirm with the arm's address, then moves it.
    """
    from gen2real.config import load_config
    from gen2real.errors import Gen2RealError

    overrides = [*(set_ or []), f"rollout.backend={backend}"]
    if object_source:
        overrides.append(f"rollout.object_source={object_source}")
    if execute and backend != "hardware":
        _fail("--execute sends commands to a real robot: it needs --backend hardware", 2)
    try:
        cfg = load_config(profile, overrides)
    except Gen2RealError as exc:
        _fail(str(exc), 2)
    if execute:
        _confirm_execute(object_id, cfg)
        import time as _time

        overrides += ["rollout.execute=true", f"rollout.execution_id={_time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}"]
    summary, code = _object_run(object_id, None, profile, seed, overrides, False, "rollout", verbose)
    if code == 0 and summary is not None:
        row = next((r for r in summary["stages"] if r["name"] == "rollout"), None)
        if row and row.get("artifact_id"):
            _print_rollout(row["artifact_id"], cfg, execute)
    raise typer.Exit(code)


def _confirm_execute(object_id: str, cfg) -> None:
    """Name what will move and ask for the arm's address; anything else aborts before anything connects."""
    from gen2real.rollout.hardware import addresses

    hw = cfg.rollout.hardware
    arm, hand = addresses(hw)
    sf = cfg.rollout.safety
    out.print("[bold red]--execute: this MOVES the robot.[/]")
    out.print(f"  arm:    UR5e at {arm}")
    out.print(f"  hand:   Inspire RH56 at {hand}")
    out.print(f"  policy: {cfg.rollout.variants[0]} of {object_id}, one trial, the object where the scene has it")
    out.print(f"  limits: TCP inside {list(sf.tcp_box_min)} .. {list(sf.tcp_box_max)} m (base frame), "
              f"{sf.tcp_speed} m/s, {sf.tcp_acceleration} m/s^2, joint step {sf.max_joint_step} rad per cycle, "
              f"hand force {sf.hand_force}, watchdog {sf.watchdog_s * 1000:.0f} ms")  # fmt: skip
    out.print("  Keep the emergency stop in reach and the workspace clear. Run the dry run first (without --execute).")
    try:
        answer = input(f"Type the arm's address ({hw.arm_host}) to move it, anything else to abort: ")
    except EOFError:
        answer = ""
    if answer.strip() != hw.arm_host:
        _fail(f"aborted: the answer was not {hw.arm_host}; nothing was sent", 1)


def _print_rollout(artifact_id: str, cfg, executed: bool) -> None:
    """The RolloutLog in a few lines: the dry run's report on hardware, the table on the twin."""
    from artifacts_schema.rollout import read_rollout_info

    store = _store()
    info = read_rollout_info(Path(store.get(artifact_id).path("rollout.mcap")))
    sf, s = cfg.rollout.safety, info["summary"]
    if info["backend"] == "hardware":
        head = "EXECUTED on the robot" if info["executed"] else "DRY RUN: nothing was sent, no driver connected"
        out.print(f"[bold]{head}[/] (RolloutLog {artifact_id[:12]})")
        out.print(f"  arm:   UR5e at {info['arm_address']}")
        out.print(f"  hand:  Inspire RH56 at {info['hand_address']}")
        out.print(f"  base:  {info['base_T_world']} (x y z m, roll pitch yaw deg, world); mount {info['mount']}")
        for ro in info["rollouts"]:
            v = ro["variant"]
            c = info.get("commands", {}).get(v, {})
            vs = s[v]
            out.print(f"  {v}: {c.get('servo', ro['cycles'])} servo commands at 500 Hz ({ro['cycles'] / 500:.2f} s), "
                      f"{c.get('hand', 0)} hand commands; twin outcome: "
                      f"{'success' if ro['success'] else 'failure'}")  # fmt: skip
            out.print(f"    peaks: TCP {vs['peak_tcp_speed_max']:.3f} m/s (limit {sf.tcp_speed}), "
                      f"{vs['peak_tcp_acceleration_max']:.2f} m/s^2 (limit {sf.tcp_acceleration}), joint step "
                      f"{vs['peak_joint_step_max']:.4f} rad (limit {sf.max_joint_step}), hand force "
                      f"{vs['peak_hand_force_max']:.0f} (limit {sf.hand_force})")  # fmt: skip
        events = info.get("events", [])
        out.print("  safety stops: " + ("none" if not events else ""))
        for e in events:
            out.print(f"    {e['rule']} at t={e['t']:.3f} s: {e['detail']}; commanded {e['commanded']}; {e['action']}")
        out.print(f"  checked every cycle: joint limits, joint step, TCP box, TCP speed and acceleration, the arm's "
                  f"protective / emergency stop and safety mode; every hand command: ERROR and FORCE_ACT; watchdog "
                  f"{sf.watchdog_s * 1000:.0f} ms")  # fmt: skip
        if not info["executed"]:
            out.print("  to execute: the same command with --execute (it asks for the arm's address)")
        return
    t = Table(title=f"rollout of {info['object_id']} on the UR5e sim twin (object from {info['object_source']})")
    for col in ("variant", "trials", "success (arm)", "success (floating)", "safety stops", "unreachable"):
        t.add_column(col)
    fl = info.get("floating_summary") or {}
    for v, vs in s.items():
        f = fl.get(v, {}).get("success_rate")
        t.add_row(v, str(vs["trials"]), f"{vs['success_rate']:.1%}", "-" if f is None else f"{f:.1%}",
                  str(vs["safety_stops"]), str(vs["unreachable"]))  # fmt: skip
    out.print(t)
    tm = info["timing"]
    out.print(f"servo cycle p50 {tm.get('cycle_p50_ms', 0):.3f} ms, p99 {tm.get('cycle_p99_ms', 0):.3f} ms; "
              f"IK + safety "
              f"p99 {tm.get('ik_safety_p99_ms', 0):.3f} ms (period 2 ms); observation to command p99 "
              f"{tm.get('obs_to_command_p99_ms', 0):.3f} ms")  # fmt: skip


def _log_to_file(verbose: bool):
    """Send the run's whole log (Prefect's included, tracebacks too) to a new file under
    ``GEN2REAL_HOME/logs``; the terminal keeps it only with ``--verbose``. Returns the path."""
    import logging
    from datetime import datetime

    from gen2real.home import Home

    folder = Home.from_env().root / "logs"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"run-{datetime.now().strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
    import prefect  # noqa: F401  (configures its logging first, so that ours is not overwritten)

    handler = logging.FileHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s | %(levelname)-7s | %(name)s - %(message)s"))
    root = logging.getLogger()
    if not verbose:
        for h in list(root.handlers):
            root.removeHandler(h)
    root.addHandler(handler)
    for name in ("prefect", "prefect.flow_runs", "prefect.task_runs", "gen2real"):
        logging.getLogger(name).setLevel(logging.INFO)
    return path


def _stage_table(title: str, rows: list[dict[str, Any]]) -> Table:
    table = Table(title=title)
    for col in ("stage", "state", "artifact id", "seconds"):
        table.add_column(col, justify="right" if col == "seconds" else "left")
    colours = {"Completed": "green", "Cached": "cyan", "Failed": "red", "Interrupted": "yellow"}
    for r in rows:
        c = colours.get(r["state"], "bright_black")
        seconds = f"{r['seconds']:.2f}" if r.get("seconds") is not None else "-"
        table.add_row(r["name"], f"[{c}]{r['state']}[/]", (r.get("artifact_id") or "-")[:16], seconds)
    return table


def _print_check_failure(exc: Exception, profile: str, overrides: list[str], until: str | None, as_json: bool) -> None:
    """A run that fails its up-front check: the stages it would have run, then one line."""
    from flows.stages import STAGES, planned

    stage = getattr(exc, "stage", None)
    try:
        from gen2real.config import load_config

        names = [s.name for s in planned(load_config(profile, overrides), STAGES, until)]
    except Exception:  # the config itself is what failed: no plan to show
        names = []
    rows = [{"name": n, "state": "check failed" if n == stage else "not run"} for n in names]
    if rows and not as_json:  # --json: stdout stays empty, the one line goes to stderr
        out.print(_stage_table("nothing ran: the run failed its check before the first stage", rows))
    err.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)


def _print_summary(summary: dict[str, Any], plan, log_path) -> None:
    ran = {r["name"] for r in summary["stages"]}
    rows = [*summary["stages"], *({"name": s.name, "state": "not run"} for s in plan.stages if s.name not in ran)]
    out.print(_stage_table(f"{summary['object']} · profile {summary['profile']} · seed {summary['seed']}", rows))
    s = summary.get("strategy") or {}
    out.print(
        f"flow run {summary['flow_run_id']} · {summary['seconds']:.2f} s · demo_source {summary['demo_source']} · "
        f"strategy {s.get('name')} ({s.get('grasp_type')}, part {s.get('part')}) · store {summary['store']}",
        highlight=False,
    )
    for r in summary["stages"]:
        if r.get("error"):
            err.print(f"[bold red]error:[/] stage {r['name']} failed: {r['error']}", highlight=False, soft_wrap=True)
            err.print(f"full log, with the traceback: {log_path} (or run again with --verbose)", highlight=False,
                      soft_wrap=True)  # fmt: skip


@app.command()
def stages(
    profile: Annotated[str | None, typer.Option(help="mark the stages this profile's config runs")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="config override key.sub=value")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="one JSON array")] = False,
    markdown: Annotated[bool, typer.Option("--markdown", help="the README's stage table")] = False,
) -> None:
    """The per-object flow's stage graph: each stage's task, what it reads and writes, its config
    section and when it runs."""
    _prepare_env(quiet=True)
    from flows.stages import STAGES, describe, markdown_table, planned

    if markdown:
        sys.stdout.write(markdown_table(STAGES))
        return
    rows = describe(STAGES)
    runs = None
    if profile is not None or set_:
        from gen2real.config import load_config

        runs = {s.name for s in planned(load_config(profile or "default", list(set_ or [])), STAGES)}
        for r in rows:
            r["runs"] = r["stage"] in runs
    if as_json:
        sys.stdout.write(json.dumps(rows) + "\n")
        return
    table = Table(title=f"{len(rows)} stages of the per-object flow (flows/stages.py)")
    for col in ("#", "stage", "reads", "writes", "config", "runs when", *(["runs"] if runs is not None else [])):
        table.add_column(col, overflow="fold", no_wrap=col == "stage")
    for i, r in enumerate(rows):
        reads = ", ".join(f"{k} ← {v}" for k, v in r["reads"].items()) or "-"
        writes = ", ".join(f"{k}: {v}" for k, v in r["writes"].items())
        config = ", ".join([r["config"] or "-", *r["also reads config"].values()])
        extra = ["yes" if r["runs"] else "no"] if runs is not None else []
        table.add_row(str(i), r["stage"], reads, writes, config, r["runs when"], *extra)
    out.print(table)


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
        typer.Option(
            help="run only these sections (repeatable): flow, mcap, demo, perception, retarget, piom, control, fanout, "
            "rollout, parallel, server"
        ),
    ] = None,
    threads: Annotated[int | None, typer.Option(min=1, help=_THREADS_HELP)] = None,
) -> None:
    """Print benchmark figures: cached vs no-op flow, MCAP, demonstrator and depth, perception,
    retargeting vs dex-retargeting, the grasping environment and PPO; with --only parallel (minutes),
    two quick flows at once against one alone."""
    _apply_threads(threads)
    _prepare_env(quiet=True)
    from benchmarks.run import run_benchmarks

    try:
        run_benchmarks(profile=profile, object_id=object_id, repeats=repeats, console=out, only=tuple(only or ()))
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="--only") from e


piom_app = typer.Typer(
    add_completion=False, no_args_is_help=True, help="PIOM (stage 5): its datasets, training and Table III."
)
app.add_typer(piom_app, name="piom")


def _run_flow(label: str, fn, kwargs: dict[str, Any], as_json: bool, verbose: bool) -> dict[str, Any]:
    """Run a flow other than the per-object one inside the run lifetime (own Prefect server, Ctrl-C
    within seconds); its result, or one error line and exit 1 (130 after Ctrl-C). ``fn``: the flow,
    or ``"module:name"``, imported here after the environment is set (Prefect reads
    ``PREFECT_API_URL`` once, when it loads)."""
    import importlib

    from gen2real.errors import Gen2RealError

    _prepare_env(quiet=as_json)
    if isinstance(fn, str):
        module, _, name = fn.partition(":")
        fn = getattr(importlib.import_module(module), name)
    log_path = _log_to_file(verbose)
    from flows.lifetime import run_lifetime

    try:
        with run_lifetime():
            state = fn(**kwargs, return_state=True)
            result = state.result(raise_on_failure=False)
    except KeyboardInterrupt:
        err.print(f"[bold yellow]interrupted:[/] {label}; what was stored stays (full log: {log_path})")
        raise typer.Exit(130) from None
    if isinstance(result, BaseException):
        known = isinstance(result, Gen2RealError)
        _fail(f"{label} failed: {type(result).__name__}: {result}" + ("" if known else f" (full log: {log_path})"), 1)
    return result


def _show(doc: dict[str, Any], as_json: bool) -> None:
    if as_json:
        sys.stdout.write(json.dumps(doc, default=str) + "\n")
    else:
        out.print_json(json.dumps(doc, default=str))


_PROFILE = Annotated[str, typer.Option(help="quick | default | paper")]
_SET = Annotated[list[str] | None, typer.Option("--set", help="config override key.sub=value")]
_JSON = Annotated[bool, typer.Option("--json", help="print only one JSON object")]
_VERBOSE = Annotated[bool, typer.Option("--verbose", "-v", help="Prefect's log and tracebacks shown")]
_WORKERS = Annotated[int | None, typer.Option(min=1, help="worker processes (default piom.data.workers)")]


@piom_app.command("dataset")
def piom_dataset(
    kind: Annotated[str, typer.Argument(help="pretrain | finetune | test")],
    profile: _PROFILE = "default", set_: _SET = None, workers: _WORKERS = None, as_json: _JSON = False,
    verbose: _VERBOSE = False, threads: Annotated[int | None, typer.Option(min=1, help=_THREADS_HELP)] = None,
) -> None:  # fmt: skip
    """Build one PIOM dataset (cached per sequence: a rerun or a run after a kill redoes only what is missing)."""
    _apply_threads(threads)

    doc = _run_flow(f"PIOM {kind} dataset", "flows.piom:piom_dataset_flow",
                    {"kind": kind, "profile": profile, "overrides": list(set_ or []), "workers": workers}, as_json,
                    verbose)  # fmt: skip
    _show(doc, as_json)


_DATASET = Annotated[
    str | None, typer.Option(help="a stored PIOMDataset (id or prefix) of that kind, used instead of building one")
]


@piom_app.command("train")
def piom_train(
    profile: _PROFILE = "default", set_: _SET = None,
    variant: Annotated[str, typer.Option(help="full | no_perturbation | no_cross_attention | no_pgca")] = "full",
    ship: Annotated[bool, typer.Option(help="copy the checkpoint to gen2real/piom/assets/piom.pt (the shipped one)")] = False,  # noqa: E501
    pretrain: _DATASET = None, finetune: _DATASET = None,
    workers: _WORKERS = None, as_json: _JSON = False, verbose: _VERBOSE = False,
    threads: Annotated[int | None, typer.Option(min=1, help=_THREADS_HELP)] = None,
) -> None:  # fmt: skip
    """Build the datasets and train PIOM: a PIOMWeights artifact (checkpoint, loss curve PNG and CSV)."""
    _apply_threads(threads)

    kwargs = {"profile": profile, "overrides": list(set_ or []), "variant": variant, "workers": workers,
              "pretrain": pretrain, "finetune": finetune}  # fmt: skip
    doc = _run_flow("PIOM training", "flows.piom:piom_train_flow", kwargs, as_json, verbose)
    if ship:
        import shutil

        from gen2real.piom.weights import SHIPPED_WEIGHTS

        store = _store(profile, list(set_ or []))
        SHIPPED_WEIGHTS.parent.mkdir(parents=True, exist_ok=True)
        tmp = SHIPPED_WEIGHTS.with_suffix(".tmp")
        shutil.copyfile(store.local_path(doc["weights"], "piom.pt"), tmp)
        os.replace(tmp, SHIPPED_WEIGHTS)
        doc["shipped"] = str(SHIPPED_WEIGHTS)
    _show(doc, as_json)


@piom_app.command("evaluate")
def piom_evaluate(
    profile: _PROFILE = "default", set_: _SET = None,
    variant: Annotated[list[str] | None, typer.Option(help="rows to train and score (repeatable; default: all four)")] = None,  # noqa: E501
    test: _DATASET = None, pretrain: _DATASET = None, finetune: _DATASET = None,
    weights: Annotated[list[str] | None, typer.Option(
        help="VARIANT=CHECKPOINT: score that checkpoint (shipped, a PIOMWeights id, a .pt path) as the row instead "
             "of training it (repeatable)")] = None,
    workers: _WORKERS = None, as_json: _JSON = False,
    verbose: _VERBOSE = False, threads: Annotated[int | None, typer.Option(min=1, help=_THREADS_HELP)] = None,
) -> None:  # fmt: skip
    """Table III: the held-out set, PIOM and its three ablations (trained as needed), the PIOMReport."""
    _apply_threads(threads)

    given = {}
    for item in weights or []:
        variant_name, sep, checkpoint = item.partition("=")
        if not sep or not checkpoint:
            raise typer.BadParameter(f"{item!r}: expected VARIANT=CHECKPOINT (full=shipped)", param_hint="--weights")
        given[variant_name] = checkpoint
    kwargs = {"profile": profile, "overrides": list(set_ or []), "workers": workers, "test": test,
              "pretrain": pretrain, "finetune": finetune, "weights": given}  # fmt: skip
    if variant:
        kwargs["variants"] = tuple(variant)
    doc = _run_flow("PIOM evaluation", "flows.piom:piom_evaluate_flow", kwargs, as_json, verbose)
    if not as_json:
        store = _store(profile, list(set_ or []))
        out.print(store.local_path(doc["report"], "table.md").read_text())
    _show(doc, as_json)


@piom_app.command("physics")
def piom_physics(
    artifact: Annotated[str, typer.Argument(help="a stage-5 (piom) InteractionTrajectory id or prefix")],
    profile: _PROFILE = "default", set_: _SET = None, as_json: _JSON = False,
    threads: Annotated[int | None, typer.Option(min=1, help=_THREADS_HELP)] = None,
) -> None:  # fmt: skip
    """The physics step's parts compared on one stored refinement: the network's output, then the
    translation, the contacts kept and the fingers opened, each scored against the run's GroundTruth."""
    _apply_threads(threads)
    from gen2real.config import load_config
    from gen2real.piom.physics_compare import compare_physics, markdown

    overrides = list(set_ or [])
    store = _store(profile, overrides)
    try:
        rows = compare_physics(store, artifact, load_config(profile, overrides).piom)
    except (KeyError, ValueError) as exc:
        raise typer.BadParameter(str(exc), param_hint="ARTIFACT") from None
    if as_json:
        sys.stdout.write(json.dumps(rows, default=float) + "\n")
    else:
        out.print(markdown(rows))


@app.command()
def ablate(
    profile: _PROFILE = "default", set_: _SET = None,
    object_ids: Annotated[list[str] | None, typer.Option("--object", help="objects (default the paper's six)")] = None,
    seed: Annotated[int, typer.Option(help="run seed")] = 0,
    workers: Annotated[int, typer.Option(min=1, help="per-object runs at once")] = 1,
    setting: Annotated[list[str] | None, typer.Option(
        help="lift_test_off | default: that setting only (default both; each is one per-object run per row "
             "and object: about 20 min each in the default profile on a 2-core CPU)")] = None,
    as_json: _JSON = False, verbose: _VERBOSE = False,
    threads: Annotated[int | None, typer.Option(min=1, help=_THREADS_HELP)] = None,
) -> None:  # fmt: skip
    """Table II: the full pipeline, No PIOM, No PIOM (+Offset), No Residual and No Retargeting on the
    paper's objects, with the anchor's lift test off and on (every stage cached and reused)."""
    _apply_threads(threads)
    _prepare_env(quiet=as_json)  # before Prefect loads (flows.ablate imports it): it reads PREFECT_API_URL once
    from flows.ablate import ablate_flow, check_settings

    try:
        check_settings(setting)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--setting") from None
    kwargs = {"profile": profile, "overrides": list(set_ or []), "objects": list(object_ids or []) or None,
              "seed": seed, "workers": workers, "settings": list(setting or []) or None}  # fmt: skip
    doc = _run_flow("Table II", ablate_flow, kwargs, as_json, verbose)
    if not as_json:
        out.print(_store(profile, list(set_ or [])).local_path(doc["report"], "table.md").read_text())
    _show(doc, as_json)


@app.command()
def nightly(
    profile: Annotated[str | None, typer.Option(help="profile of every object's run (default nightly.profile)")] = None,
    set_: _SET = None,
    object_ids: Annotated[list[str] | None, typer.Option("--object", help="objects (default nightly.objects)")] = None,
    as_json: _JSON = False, verbose: _VERBOSE = False,
    threads: Annotated[int | None, typer.Option(min=1, help=_THREADS_HELP)] = None,
) -> None:  # fmt: skip
    """The nightly evaluation, now: every object's run, the trend table, the report; exit 1 on a regression."""
    _apply_threads(threads)

    kwargs = {"objects": list(object_ids or []) or None, "profile": profile, "overrides": list(set_ or [])}
    doc = _run_flow("the nightly evaluation", "flows.nightly:nightly_flow", kwargs, as_json, verbose)
    if not as_json:
        out.print(Path(doc["report"]).read_text(), highlight=False, markup=False, soft_wrap=True)  # markdown as written
    _show(doc, as_json)


@app.command()
def sweep(
    object_ids: Annotated[list[str] | None, typer.Argument(metavar="OBJECT...", help="YCB ids")] = None,
    objects_set: Annotated[str | None, typer.Option("--objects", help="a named set of objects: non-paper-10, "
                                                     "paper-6 (configs/objects.yaml `sets`)")] = None,
    instruction: Annotated[str | None, typer.Option(help="the grasp instruction of every run (default: each "
                                                         "object's default strategy)")] = None,
    suite: Annotated[str | None, typer.Option(help="a named suite of (object, instruction, part) runs instead: "
                                                   "language-12 (configs/objects.yaml `suites`)")] = None,
    profile: _PROFILE = "default", set_: _SET = None,
    seed: Annotated[int, typer.Option(help="run seed")] = 0,
    work_pool: Annotated[str | None, typer.Option(help="run the objects on this work pool, all at once")] = None,
    until: Annotated[str, typer.Option(help="each run's last stage; `rollout`: the sim twin too")] = "evaluate",
    as_json: _JSON = False, verbose: _VERBOSE = False,
    threads: Annotated[int | None, typer.Option(min=1, help=_THREADS_HELP)] = None,
) -> None:  # fmt: skip
    """One per-object run per object (cached: a rerun recomputes only what changed) and the table of
    success per object and variant, the failing stage or criterion of each failure, and wall time.
    Every object's run is checked before the first starts."""
    _apply_threads(threads)
    _prepare_env(quiet=as_json)  # before Prefect loads (flows.validate imports it): it reads PREFECT_API_URL once
    from gen2real.errors import Gen2RealError
    from gen2real.objects import ObjectCatalog

    instructions = asked = None
    try:
        objects = list(object_ids or [])
        if suite:
            if objects or objects_set or instruction:
                raise typer.BadParameter("a suite names its own objects and instructions", param_hint="--suite")
            runs = ObjectCatalog().suite(suite)
            objects, instructions, asked = ([r[k] for r in runs] for k in range(3))
        if objects_set:
            objects += [o for o in ObjectCatalog().object_set(objects_set) if o not in objects]
        if not objects:
            raise typer.BadParameter("name objects, a set with --objects or a suite with --suite",
                                     param_hint="OBJECT...")  # fmt: skip
        from flows.validate import validate_run

        for k, object_id in enumerate(objects):  # an unknown object or an unreadable instruction: before any run
            validate_run(object_id, instructions[k] if instructions else instruction, profile, seed,
                         list(set_ or []), until)  # fmt: skip
    except Gen2RealError as exc:
        _fail(str(exc))
    kwargs = {"objects": objects, "instruction": instruction, "profile": profile, "overrides": list(set_ or []),
              "seed": seed, "work_pool": work_pool, "until": until, "instructions": instructions,
              "asked_parts": asked}  # fmt: skip
    doc = _run_flow("the sweep", "flows.sweep:sweep_flow", kwargs, as_json, verbose)
    if not as_json:
        out.print(Path(doc["report"]).read_text(), highlight=False, markup=False, soft_wrap=True)  # markdown as written
    _show(doc, as_json)
    raise typer.Exit(1 if doc["failed"] else 0)


def _deploy_config(profile: str | None, set_: list[str] | None):
    from gen2real.config import load_config
    from gen2real.errors import ConfigError

    try:
        return load_config(profile or "default", list(set_ or []))
    except ConfigError as exc:
        _fail(str(exc))


@app.command()
def serve(
    profile: Annotated[str | None, typer.Option(help="the deployments' default profile")] = None, set_: _SET = None,
) -> None:  # fmt: skip
    """Register the gen2real-object and gen2real-nightly deployments (nightly.cron) on the running
    server and run their flow runs in this process until Ctrl-C."""
    _prepare_env()
    from flows import deploy
    from gen2real.errors import Gen2RealError

    cfg = _deploy_config(profile, set_)
    out.print(f"serving gen2real-object and gen2real-nightly (cron {cfg.nightly.cron!r} {cfg.nightly.timezone}); "
              "Ctrl-C stops", highlight=False)  # fmt: skip
    try:
        deploy.serve(cfg, profile)
    except Gen2RealError as exc:
        _fail(str(exc), 1)
    except KeyboardInterrupt:
        raise typer.Exit(130) from None


@app.command("deploy")
def deploy_(
    pool: Annotated[str, typer.Option(help="the process work pool (created if missing)")] = "gen2real",
    profile: Annotated[str | None, typer.Option(help="the deployments' default profile")] = None, set_: _SET = None,
) -> None:  # fmt: skip
    """Register both deployments on a process work pool from this checkout (workers: gen2real worker)."""
    _prepare_env()
    from flows import deploy
    from gen2real.errors import Gen2RealError

    try:
        ids = deploy.deploy(_deploy_config(profile, set_), pool, profile)
    except Gen2RealError as exc:
        _fail(str(exc), 1)
    out.print(f"deployed gen2real-object ({ids[0]}) and gen2real-nightly ({ids[1]}) on work pool {pool!r}",
              highlight=False)  # fmt: skip


@app.command()
def worker(
    pool: Annotated[str, typer.Option(help="the process work pool")] = "gen2real",
    n: Annotated[int, typer.Option("-n", "--workers", min=1, help="workers to start")] = 1,
) -> None:  # fmt: skip
    """Start N Prefect process workers on the pool; they run its flow runs until Ctrl-C."""
    _prepare_env()
    import time

    from flows import deploy
    from gen2real.errors import Gen2RealError
    from gen2real.home import Home

    logs = Home.from_env().root / "logs"
    try:
        procs = deploy.start_workers(pool, n, logs)
    except Gen2RealError as exc:
        _fail(str(exc), 1)
    out.print(f"{n} worker(s) on pool {pool!r}: pids {[p.pid for p in procs]}, logs {logs}/worker-{pool}-*.log; "
              "Ctrl-C stops", highlight=False)  # fmt: skip
    try:
        while all(p.poll() is None for p in procs):
            time.sleep(1.0)
        bad = [p.pid for p in procs if p.poll() is not None]
        _fail(f"worker(s) {bad} exited; see {logs}", 1)
    except KeyboardInterrupt:
        pass
    finally:
        deploy.stop_workers(procs)


def _scan_store():
    from gen2real.ops import gc
    from tasks.registry import stage_codes

    store = _store()
    items, damaged = gc.scan(store, stage_codes())
    return store, items, damaged


@app.command()
def du(as_json: _JSON = False) -> None:
    """The store's size per artifact type and per object."""
    from gen2real.ops import gc

    _, items, damaged = _scan_store()
    doc = {**gc.usage(items), "total_bytes": sum(i.bytes for i in items), "artifacts": len(items),
           "damaged": [d[0] for d in damaged]}  # fmt: skip
    if as_json:
        _show(doc, True)
        return
    for what in ("type", "object"):
        table = Table(title=f"store by {what}")
        for col in (what, "artifacts", "size"):
            table.add_column(col, justify="left" if col == what else "right")
        for r in doc[what]:
            table.add_row(r["name"], str(r["artifacts"]), f"{r['bytes'] / 2**20:.1f} MiB")
        out.print(table)
    out.print(f"{doc['artifacts']} artifacts, {doc['total_bytes'] / 2**20:.1f} MiB"
              + (f", {len(damaged)} damaged" if damaged else ""), highlight=False)  # fmt: skip


@app.command("gc")
def gc_(
    keep_last: Annotated[int, typer.Option(min=0, help="also keep the N newest superseded artifacts of each kind")] = 1,
    older_than: Annotated[float | None, typer.Option(min=0, help="delete only what is older than DAYS")] = None,
    delete: Annotated[bool, typer.Option("--delete", help="delete (default: a dry run that only lists)")] = False,
    as_json: _JSON = False,
) -> None:  # fmt: skip
    """Artifacts today's code would not make (superseded stage versions or code), unless a kept one
    descends from them; their cache records go with them. A dry run unless --delete."""
    from gen2real.home import Home
    from gen2real.ops import gc

    store, items, damaged = _scan_store()
    p = gc.plan(items, gc.cache_records(Home.from_env().results), keep_last, older_than)
    p.damaged = damaged
    kept_why: dict[str, int] = {}
    for reason in p.why_kept.values():
        kept_why[reason] = kept_why.get(reason, 0) + 1
    doc = {"dry_run": not delete, "delete": [{"id": i.id, "type": i.type, "stage": i.stage, "object": i.object,
                                               "created": i.created.isoformat(), "bytes": i.bytes,
                                               "cache_records": len(p.records.get(i.id, []))} for i in p.delete],
           "keep": len(p.keep), "kept_because": kept_why, "freed_bytes": p.freed_bytes,
           "dangling_records": [str(x) for x in p.dangling], "damaged": [d[0] for d in damaged]}  # fmt: skip
    if delete:
        doc["deleted"] = gc.apply(store, p)
    if as_json:
        _show(doc, True)
        return
    table = Table(title=("deleted" if delete else "would delete (dry run: --delete deletes)"))
    for col in ("id", "type", "stage", "object", "created", "size", "records"):
        table.add_column(col)
    for r in doc["delete"]:
        table.add_row(r["id"][:12], r["type"], r["stage"], str(r["object"]), r["created"][:19],
                      f"{r['bytes'] / 1024:.0f} KiB", str(r["cache_records"]))  # fmt: skip
    out.print(table)
    out.print(f"{len(p.delete)} to delete ({p.freed_bytes / 2**20:.1f} MiB), {len(p.keep)} kept: "
              + ", ".join(f"{n} {why}" for why, n in sorted(kept_why.items())) + f"; {len(p.dangling)} dangling "
              "cache records" + (f"; {len(damaged)} damaged artifacts left alone" if damaged else ""),
              highlight=False)  # fmt: skip


server_app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="A persistent local Prefect server (and its UI): every run uses it while it is up.",
)
app.add_typer(server_app, name="server")


@server_app.command("start")
def server_start(
    profile: _PROFILE = "default", set_: _SET = None,
    database_url: Annotated[str | None, typer.Option(help="its database (default server.database_url, else SQLite)")] = None,  # noqa: E501
    port: Annotated[int | None, typer.Option(help="its port (default server.port)")] = None,
    as_json: _JSON = False,
) -> None:  # fmt: skip
    """Start the server in the background (its home and database under GEN2REAL_HOME); returns once it answers."""
    from flows import server
    from gen2real.config import load_config
    from gen2real.errors import Gen2RealError
    from gen2real.home import Home

    try:
        cfg = load_config(profile, list(set_ or [])).server
        info = server.start(Home.from_env(), cfg.host, port or cfg.port, database_url or cfg.database_url, cfg.ui)
    except Gen2RealError as exc:
        _fail(str(exc), 1)
    doc = server.status(Home.from_env())
    if as_json:
        _show(doc, True)
    else:
        out.print(f"server up: API {info.url} · UI {info.ui_url} · database {info.database} · pid {info.pid} · "
                  f"log {info.log}", highlight=False)  # fmt: skip


@server_app.command("stop")
def server_stop(as_json: _JSON = False) -> None:
    """Stop the server started by `gen2real server start` (its whole process group)."""
    from flows import server
    from gen2real.home import Home

    info = server.stop(Home.from_env())
    if as_json:
        _show({"stopped": info is not None, "pid": info.pid if info else None}, True)
    else:
        out.print(f"stopped the server (pid {info.pid})" if info else "no server was running", highlight=False)


@server_app.command("status")
def server_status(as_json: _JSON = False) -> None:
    """Whether the server runs and answers; its URLs, database and log. Exit code 1 when it is not up."""
    from flows import server
    from gen2real.home import Home

    doc = server.status(Home.from_env())
    if as_json:
        _show(doc, True)
    elif not doc["running"]:
        out.print("no server is running (gen2real server start)")
    else:
        state = "answers" if doc["healthy"] else "does NOT answer"
        out.print(f"server {state}: API {doc['url']} · UI {doc['ui']} · database {doc['database']} · pid {doc['pid']} "
                  f"· up {doc['uptime_s']:.0f} s · log {doc['log']}", highlight=False)  # fmt: skip
    if not (doc["running"] and doc.get("healthy")):
        raise typer.Exit(1)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
