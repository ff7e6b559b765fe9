"""``gen2real bench``: figures measured side by side in one process.

* A fully cached rerun of the per-object flow against an empty flow with the same number
  of no-op tasks (the ratio is the price of content-keyed caching and artifact checks).
* MCAP write and read throughput (MB/s of payload) for RGB + depth frames and JSON arrays.
* The demonstrator and depth stages, seconds per frame.
* Perception: object tracking, hand fitting and alignment, seconds per frame; camera motion by
  KISS-ICP alone beside KISS-ICP + GICP, with errors (``benchmarks/perception.py``).
* Retargeting, ms per frame, beside dex-retargeting when installed (``benchmarks/retarget.py``).
* PIOM, ms per 120-frame trajectory against the 50 ms target, beside its ablations and the
  offset backend, at 1 thread and at the process's share (``benchmarks/piom.py``).
* The grasping environment against bare ``mj_step``, and PPO with 1 and 2 workers (``benchmarks/control.py``).
* The evaluation's trial chunks serially, in a process pool and on a local Dask cluster
  (``benchmarks/fanout.py``).
* The UR5e's servo step (differential IK) against the 2 ms period of 500 Hz, and the sim twin's
  closed loop (IK + safety, the whole cycle, observation to command) beside it (``benchmarks/rollout.py``).
* Only when asked for (``--only parallel``, minutes): two quick flows at once against one alone,
  as ``gen2real run`` subprocesses (``benchmarks/parallel.py``).
* Only when asked for (``--only server``): the cached quick-flow rerun through a persistent
  server against the embedded one (``benchmarks/server.py``).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from prefect import flow, task
from prefect.cache_policies import NO_CACHE
from rich.console import Console
from rich.table import Table

from artifacts_schema import McapReader, McapWriter
from artifacts_schema import foxglove as fx
from artifacts_schema.mcap_io import encode_ndarray
from benchmarks.timing import repeat_seconds


@task(cache_policy=NO_CACHE, persist_result=False)
def _noop(i: int) -> int:
    return i


@flow(name="gen2real-bench-noop")
def _noop_flow(n: int) -> int:
    return sum(_noop(i) for i in range(n))


def bench_flow(profile: str, object_id: str, repeats: int) -> dict[str, float]:
    from flows.per_object import object_flow

    first = object_flow(object_id=object_id, profile=profile)  # computes or hits the cache
    n_tasks = len(first["stages"])

    body: list[float] = []

    def cached() -> None:
        summary = object_flow(object_id=object_id, profile=profile)
        body.append(summary["seconds"])
        states = {s["state"] for s in summary["stages"]}
        if states != {"Cached"}:
            raise RuntimeError(f"benchmark rerun was not fully cached: {summary['stages']}")

    for _ in range(2):  # warm both paths, then alternate so background server work hits both alike
        cached()
        _noop_flow(n_tasks)
    t_c, t_n = [], []
    for _ in range(repeats):
        t_c += repeat_seconds(cached, 1)
        t_n += repeat_seconds(lambda: _noop_flow(n_tasks), 1)
    t_cached, t_noop = statistics.median(t_c), statistics.median(t_n)
    return {
        "tasks": n_tasks,
        "cached_s": t_cached,
        "noop_s": t_noop,
        "ratio": t_cached / t_noop,
        "cached_min_s": min(t_c),
        "noop_min_s": min(t_n),
        "ratio_min": min(t_c) / min(t_n),
        "cached_body_s": statistics.median(body),
    }


def bench_mcap(frames: int = 60, width: int = 320, height: int = 240, repeats: int = 3) -> dict[str, float]:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(frames, height, width, 3), dtype=np.uint8)
    rgb[:, : height // 2] //= 16  # partly compressible, like a real image
    depth = rng.uniform(0.3, 1.5, size=(frames, height, width)).astype(np.float32)
    arrays = rng.standard_normal((frames, 21, 3))
    payload = rgb.nbytes + depth.nbytes + arrays.nbytes
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"

        def write() -> None:
            with McapWriter(path) as w:
                for i in range(frames):
                    t = i * 33_333_333
                    w.add_protobuf("/camera/rgb", fx.raw_image(rgb[i], "camera", t, "rgb8"), t)
                    w.add_protobuf("/camera/depth", fx.raw_image(depth[i], "camera", t, "32FC1"), t)
                    w.add_json(
                        "/hand/keypoints",
                        "gen2real.NDArray",
                        encode_ndarray("keypoints", arrays[i]),
                        t,
                    )

        def read() -> None:
            with McapReader(path) as r:
                for m in r.messages():
                    if m.schema == "foxglove.RawImage":
                        fx.decode_raw_image(m.value)

        t_w = statistics.median(repeat_seconds(write, repeats))
        size = path.stat().st_size
        t_r = statistics.median(repeat_seconds(read, repeats))
    mb = payload / 1e6
    return {"payload_mb": mb, "file_mb": size / 1e6, "write_mbps": mb / t_w, "read_mbps": mb / t_r}


def bench_demo(profile: str, object_id: str) -> dict[str, float]:
    """Seconds per frame of the synthetic demonstrator (grasp synthesis + render + defects) and
    of the depth stage (mono-sim emulation + robust alignment), on one object."""
    from gen2real.config import load_config
    from gen2real.demo.language import StrategyBook
    from gen2real.demo.synthetic import make_demonstration
    from gen2real.depth.align import align_depth
    from gen2real.depth.mono_sim import emulate_network_depth
    from gen2real.objects import ObjectCatalog
    from gen2real.objects.collision import build_collision_asset
    from gen2real.scene import make_scene
    from gen2real.sim import ObjectBody

    cfg = load_config(profile)
    info = ObjectCatalog().get(object_id)
    mesh = info.load_mesh()
    record, _ = build_collision_asset(info, cfg.collision)
    scene = make_scene(ObjectBody((mesh.vertices, mesh.faces), record.parts, record.mass), cfg.scene, 0,
                       object_id=object_id, object_name=info.name, collision_asset_id="0" * 64,
                       source_mesh_sha256=info.mesh_sha256).record  # fmt: skip
    strategy = StrategyBook().choose(object_id, None, info.name)
    t0 = time.perf_counter()
    demo = make_demonstration(strategy, (mesh.vertices, mesh.faces), record.parts, scene.T_world_object,
                              scene.T_world_camera, cfg.scene, cfg.video, 0)  # fmt: skip
    t_demo = time.perf_counter() - t0
    n = len(demo.rgb)
    t0 = time.perf_counter()
    rel, _ = emulate_network_depth(demo.depth, cfg.depth.mono_sim, 0)
    align_depth(rel, scene.depth, cfg.depth.align, 0, K=scene.camera.K)
    t_depth = time.perf_counter() - t0
    h, w = demo.rgb.shape[1:3]
    return {"frames": n, "size": f"{w}x{h}", "demo_s": t_demo, "demo_s_per_frame": t_demo / n,
            "depth_s": t_depth, "depth_s_per_frame": t_depth / n, "_demo": (demo, scene)}  # fmt: skip


SECTIONS = (
    "flow",
    "mcap",
    "demo",
    "perception",
    "retarget",
    "piom",
    "control",
    "fanout",
    "rollout",
    "parallel",
    "server",
)
#: sections run only when named in ``only``
OPT_IN = ("parallel", "server")


def selected_sections(only: tuple[str, ...] = ()) -> tuple[str, ...]:
    """The sections a run with ``only`` runs, in order: all but :data:`OPT_IN` when ``only`` is
    empty; ``demo`` with ``perception`` (which runs on the demo's clip).

    Raises:
        ValueError: a name in ``only`` is no section (the message lists them).
    """
    unknown = set(only) - set(SECTIONS)
    if unknown:
        raise ValueError(f"unknown bench section(s) {sorted(unknown)}; sections: {', '.join(SECTIONS)}")
    wanted = set(only) or set(SECTIONS) - set(OPT_IN)
    if "perception" in wanted:
        wanted.add("demo")
    return tuple(name for name in SECTIONS if name in wanted)


def run_benchmarks(profile: str, object_id: str, repeats: int, console: Console | None = None,
                   only: tuple[str, ...] = ()) -> dict:  # fmt: skip
    """Run and print the sections :func:`selected_sections` picks for ``only``."""
    sections = selected_sections(only)
    console = console or Console()
    console.print(f"[bold]gen2real bench[/] · flow profile {profile} · object {object_id} · {repeats} repeats (median)")
    results: dict = {}
    for name in sections:
        results.update(_SECTION_RUNNERS[name](profile, object_id, repeats, console, results))
    results.pop("_demo_scene", None)  # the demo's clip, handed to the perception section only
    return results


def _section_flow(profile, object_id, repeats, console, results) -> dict:
    f = bench_flow(profile, object_id, repeats)
    t = Table(title="fully cached flow rerun vs an empty flow with as many no-op tasks")
    for c in ("statistic", "tasks", "cached rerun s", "no-op flow s", "ratio"):
        t.add_column(c, justify="right")
    t.add_row("median", str(f["tasks"]), f"{f['cached_s']:.3f}", f"{f['noop_s']:.3f}", f"{f['ratio']:.2f}x")
    t.add_row(
        "best",
        str(f["tasks"]),
        f"{f['cached_min_s']:.3f}",
        f"{f['noop_min_s']:.3f}",
        f"{f['ratio_min']:.2f}x",
    )
    console.print(t)
    console.print(
        f"inside the cached flow (config, catalogue, {f['tasks']} cache checks with hash verification): "
        f"{f['cached_body_s']:.3f} s median; the rest of a run is Prefect's own start/finish, which "
        "sometimes stalls ~2 s on the embedded server (hence median vs best)."
    )
    return {"flow": f}


def _section_mcap(profile, object_id, repeats, console, results) -> dict:
    m = bench_mcap(repeats=repeats)
    t = Table(title="MCAP throughput (zstd chunks, CRCs on)")
    for c in ("payload MB", "file MB", "write MB/s", "read MB/s", "read/write"):
        t.add_column(c, justify="right")
    t.add_row(
        f"{m['payload_mb']:.1f}",
        f"{m['file_mb']:.1f}",
        f"{m['write_mbps']:.0f}",
        f"{m['read_mbps']:.0f}",
        f"{m['read_mbps'] / m['write_mbps']:.2f}x",
    )
    console.print(t)
    return {"mcap": m}


def _section_demo(profile, object_id, repeats, console, results) -> dict:
    d = bench_demo(profile, object_id)
    demo_scene = d.pop("_demo")
    t = Table(title=f"demonstrator and depth ({d['frames']} frames, {d['size']})")
    for c in ("stage", "total s", "s / frame"):
        t.add_column(c, justify="right")
    t.add_row("video: synthetic demonstrator", f"{d['demo_s']:.2f}", f"{d['demo_s_per_frame']:.3f}")
    t.add_row("depth: mono-sim + alignment", f"{d['depth_s']:.2f}", f"{d['depth_s_per_frame']:.4f}")
    console.print(t)
    return {"demo": d, "_demo_scene": demo_scene}


def _section_perception(profile, object_id, repeats, console, results) -> dict:
    from benchmarks.perception import bench_perception

    p = bench_perception(profile, object_id, *results["_demo_scene"])
    t = Table(title=f"perception on the demonstrator's clip ({p['frames']} frames, depth via mono-sim + alignment)")
    for c in ("step", "s / frame", "camera error vs truth mm", "ratio"):
        t.add_column(c, justify="right")
    t.add_row("parse: object registration + tracking", f"{p['object_s_per_frame']:.3f}", "", "")
    flips = f"{p['hand_flips']} flip(s)"
    t.add_row(f"parse: hand-model fitting (default, {flips})", f"{p['hand_s_per_frame']:.3f}", "",
              f"{p['hand_s_per_frame'] / p['hand_noflip_s_per_frame']:.2f}x")  # fmt: skip
    t.add_row("parse: hand-model fitting, no flip check", f"{p['hand_noflip_s_per_frame']:.3f}", "", "1.00x")
    for refine, label in (("none", "KISS-ICP alone"), ("gicp", "KISS-ICP + GICP refinement (default)")):
        x = p[refine]
        ratio = x["s_per_frame"] / p["none"]["s_per_frame"]
        t.add_row(f"align ({label})", f"{x['s_per_frame']:.3f}", f"{x['camera_error_mm']:.2f}", f"{ratio:.2f}x")
    console.print(t)
    return {"perception": p}


def _section_retarget(profile, object_id, repeats, console, results) -> dict:
    from benchmarks.retarget import bench_retarget

    r = bench_retarget(profile, object_id, repeats=max(3, repeats // 2))
    t = Table(title=f"retargeting a {r['frames']}-frame human trajectory ({r['object']}, defects on) to the Inspire")
    for c in ("solver", "task", "ms / frame (median)", "ms / frame (best)", "fingertip error mm"):
        t.add_column(c, justify="right")
    t.add_row("gen2real, the stage", "free wrist + smoothness", f"{r['stage_ms_per_frame']:.3f}",
              f"{r['stage_ms_per_frame_best']:.3f}", f"{r['stage_tip_error_mm']:.2f}")  # fmt: skip
    t.add_row("gen2real, batched", "hand only, URDF", f"{r['ours_ms_per_frame']:.4f}",
              f"{r['ours_ms_per_frame_best']:.4f}", f"{r['ours_tip_error_mm']:.2f}")  # fmt: skip
    if r["dex"] is None:
        t.add_row("dex-retargeting", "not installed (pip install -e .[dex])", "-", "-", "-")
    else:
        x = r["dex"]
        t.add_row("dex-retargeting 0.5 (SLSQP)", "hand only, URDF", f"{x['ms_per_frame']:.4f}",
                  f"{x['ms_per_frame_best']:.4f}", f"{x['tip_error_mm']:.2f}")  # fmt: skip
    console.print(t)
    if r["dex"] is not None:
        gap = r["ours_tip_error_mm"] - r["dex"]["tip_error_mm"]
        console.print(f"gen2real is {r['speedup']:.1f}x faster per frame than dex-retargeting "
                      f"(best {r['speedup_best']:.1f}x), at {gap:+.2f} mm fingertip error")  # fmt: skip
    fk = r["fk_pk_ms"] / r["fk_compiled_ms"]
    console.print(f"fingertip FK + Jacobian, {r['frames']} frames: compiled chain {r['fk_compiled_ms']:.3f} ms vs "
                  f"pytorch-kinematics FK alone {r['fk_pk_ms']:.3f} ms ({fk:.1f}x)")  # fmt: skip
    return {"retarget": r}


def _section_control(profile, object_id, repeats, console, results) -> dict:
    from benchmarks.control import bench_control

    c = bench_control()
    t = Table(title=f"grasping environment ({c['substeps']} physics steps per control step)")
    for col in ("what", "control steps / s", "ratio"):
        t.add_column(col, justify="right")
    for world, label in (("hover", "hand over a box, no contact"), ("grasp", "closed anchor lifting a can")):
        x = c[world]
        t.add_row(f"bare mj_step, {label}", f"{x['bare_steps_per_s']:.0f}", "1.00x")
        t.add_row(f"GraspEnv.step (obs, contacts, reward, criteria), {label}", f"{x['env_steps_per_s']:.0f}",
                  f"{1 / x['overhead_ratio']:.2f}x")  # fmt: skip
    t.add_row("PPO training, 1 worker", f"{c['ppo_1_workers_steps_per_s']:.0f}", "")
    t.add_row(
        "PPO training, 2 worker processes", f"{c['ppo_2_workers_steps_per_s']:.0f}", f"{c['ppo_2_vs_1']:.2f}x vs 1"
    )
    console.print(t)
    return {"control": c}


def _section_parallel(profile, object_id, repeats, console, results) -> dict:
    from benchmarks.parallel import bench_parallel

    console.print(f"two quick flows of {object_id} at once vs one alone (fresh homes; a few minutes) ...")
    p = bench_parallel(object_id)
    t = Table(title=f"quick flow through {p['until']}: one alone, then two started together "
                    f"({p['threads']} threads each, {p['cores']} cores)")  # fmt: skip
    for c in ("run", "wall s", *p["stages"]["alone"]):
        t.add_column(c, justify="right")
    walls = [p["alone_s"], *p["together_s"]]
    for (label, stages), wall in zip(p["stages"].items(), walls, strict=True):
        t.add_row(label, f"{wall:.1f}", *(f"{s:.1f}" if s is not None else "-" for s in stages.values()))
    console.print(t)
    verdict = "[green]within[/]" if p["ratio"] <= p["target"] else "[red]over[/]"
    console.print(f"two together / one alone: {p['ratio']:.2f}x (the slower of the two), {verdict} the "
                  f"{p['target']}x target; 1-min load average {p['load_before']:.1f} before, "
                  f"{p['load_after']:.1f} after (what else ran)")  # fmt: skip
    return {"parallel": p}


def _section_fanout(profile, object_id, repeats, console, results) -> dict:
    from benchmarks.fanout import bench_fanout

    f = bench_fanout(repeats=min(repeats, 2))
    t = Table(title=f"evaluation trials: {f['trials']} anchor replays of a can lift ({f['control_steps']} control "
              f"steps each) in {f['chunks']} chunks, the workers' start included")  # fmt: skip
    for c in ("runner", "s", "vs serial"):
        t.add_column(c, justify="right")
    t.add_row("serial, this process", f"{f['serial_s']:.2f}", "1.00x")
    t.add_row("multiprocessing pool (fanout.runner=pool)", f"{f['pool_s']:.2f}", f"{f['speedup_pool']:.2f}x")
    t.add_row("Dask local cluster, task runs (fanout.runner=dask)", f"{f['dask_s']:.2f}", f"{f['speedup_dask']:.2f}x")
    console.print(t)
    console.print(f"dask / pool: {f['dask_vs_pool']:.2f}x the time; the rows of all three are equal")
    return {"fanout": f}


def _section_rollout(profile, object_id, repeats, console, results) -> dict:
    from benchmarks.rollout import bench_rollout

    r = bench_rollout()
    t = Table(title=f"UR5e servo step: mink differential IK, {r['steps']} periods along a 10 cm circle")
    for c in ("p50 ms", "p99 ms", "max ms", "period ms", "p99 / period", "max error mm"):
        t.add_column(c, justify="right")
    t.add_row(f"{r['p50_ms']:.3f}", f"{r['p99_ms']:.3f}", f"{r['max_ms']:.3f}", f"{r['period_ms']:.1f}",
              f"{r['p99_vs_period']:.2f}x", f"{r['max_error_mm']:.2f}")  # fmt: skip
    console.print(t)
    from benchmarks.rollout import bench_twin_loop

    w = bench_twin_loop()
    t = Table(title=f"the sim twin's loop: {w['trials']} box-task trials, {w['cycles']} servo cycles, "
                    f"{w['policy_steps']} policy steps (a PPO MLP 256x256 acting)")  # fmt: skip
    for c in ("timed", "p50 ms", "p99 ms", "max ms", "p99 / 2 ms period", "vs bare IK step (p99)"):
        t.add_column(c, justify="right")
    for key, label in (("ik_safety", "IK + safety step"), ("cycle", "servo cycle (+ twin physics)"),
                       ("obs_to_command", "observation to first command")):  # fmt: skip
        p99 = w[f"{key}_p99_ms"]
        t.add_row(label, f"{w[f'{key}_p50_ms']:.3f}", f"{p99:.3f}", f"{w[f'{key}_max_ms']:.3f}",
                  f"{p99 / r['period_ms']:.2f}x", f"{p99 / r['p99_ms']:.2f}x")  # fmt: skip
    console.print(t)
    console.print(f"{w['simulated_s']:.1f} s simulated in {w['wall_s']:.1f} s ({w['realtime_factor']:.2f}x real time); "
                  f"safety stops: {w['safety_stops']}")  # fmt: skip
    return {"rollout": r, "twin_loop": w}


def _section_server(profile, object_id, repeats, console, results) -> dict:
    from benchmarks.server import bench_server

    n = min(repeats, 5)
    console.print(f"cached quick-flow reruns of {object_id}, {n} each way, alternating (gen2real run subprocesses) ...")
    s = bench_server(object_id, n)
    t = Table(title="cached rerun of the quick flow: `gen2real run` wall time, embedded vs persistent server")
    for c in ("server", "median s", "runs s"):
        t.add_column(c, justify="right")
    for label in ("embedded", "persistent"):
        t.add_row(label, f"{s[label + '_s']:.2f}", " ".join(f"{x:.2f}" for x in s["runs_s"][label]))
    console.print(t)
    console.print(f"embedded / persistent: {s['ratio']:.2f}x")
    return {"server": s}


def _section_piom(profile, object_id, repeats, console, results) -> dict:
    from benchmarks.piom import bench_piom

    p = bench_piom(repeats=repeats)
    t = Table(title=f"PIOM on one {p['frames']}-frame trajectory ({p['parameters']:,} parameters; target "
              f"{p['target_ms']:.0f} ms)")  # fmt: skip
    for c in ("backend", "threads", "ms (median)", "ms (best)", "vs target"):
        t.add_column(c, justify="right")
    for r in p["rows"]:
        t.add_row(r["backend"], str(r["threads"]), f"{r['ms']:.1f}", f"{r['best_ms']:.1f}",
                  f"{r['ms'] / p['target_ms']:.2f}x")  # fmt: skip
    console.print(t)
    return {"piom": p}


_SECTION_RUNNERS = {
    "flow": _section_flow,
    "mcap": _section_mcap,
    "demo": _section_demo,
    "perception": _section_perception,
    "retarget": _section_retarget,
    "piom": _section_piom,
    "server": _section_server,
    "control": _section_control,
    "fanout": _section_fanout,
    "rollout": _section_rollout,
    "parallel": _section_parallel,
}
