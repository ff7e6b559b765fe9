"""The ``gen2real`` command in fresh processes, as a user runs it (each starts Prefect's
embedded server, so these take seconds each)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from artifacts_schema import foxglove as fx
from flows.stages import STAGES, planned, stage_names
from gen2real.config import load_config
from gen2real.store import ArtifactStore, sha256_file

GEN2REAL = [sys.executable, "-m", "flows.cli"]


SHORT = ["--set", "policy.total_timesteps=1024"]  # a short PPO run: the flow, not the learning, is tested here


def _env(home: Path, prefect_home: Path | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env["GEN2REAL_HOME"] = str(home)
    env["PREFECT_HOME"] = str(prefect_home or home / "prefect")
    for k in ("PREFECT_API_URL", "PREFECT_API_DATABASE_CONNECTION_URL"):
        env.pop(k, None)
    return env


def _cli(args, home, timeout=600, prefect_home=None):
    return subprocess.run(
        [*GEN2REAL, *args],
        env=_env(home, prefect_home),
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=Path(__file__).resolve().parents[2],
    )


@pytest.fixture(scope="module")
def cli_home(tmp_path_factory):
    return tmp_path_factory.mktemp("cli-home")


@pytest.fixture(scope="module")
def two_runs(cli_home):
    """`gen2real run 025_mug --profile quick --json`, twice."""
    runs = [_cli(["run", "025_mug", "--profile", "quick", "--json", *SHORT], cli_home) for _ in range(2)]
    for r in runs:
        assert r.returncode == 0, r.stderr[-3000:]
    return [json.loads(r.stdout) for r in runs]


def test_run_json_twice_completed_then_cached(two_runs):
    first, second = two_runs
    keys = {"flow_run_id", "object", "instruction", "strategy", "demo_source", "stages", "seconds", "log"}
    assert set(first) == keys
    assert first["object"] == "025_mug" and first["demo_source"] == "parsed"  # the default: from the video alone
    assert first["strategy"] == {"name": "body_power", "part": "body", "grasp_type": "power"}
    assert [s["name"] for s in first["stages"]] == list(stage_names(planned(load_config("quick"))))
    assert all(s["state"] == "Completed" for s in first["stages"])
    assert all(s["state"] == "Cached" for s in second["stages"])
    assert [s["artifact_id"] for s in first["stages"]] == [s["artifact_id"] for s in second["stages"]]
    for s in first["stages"]:
        assert set(s) == {"name", "state", "artifact_id", "seconds", "error"} and s["seconds"] >= 0
    assert Path(first["log"]).is_file()  # the run's whole log, Prefect's included


def test_scene_mcap_opens_with_the_mcap_reader_and_pixels_match(two_runs, cli_home):
    scene_id = two_runs[0]["stages"][1]["artifact_id"]
    art = ArtifactStore(cli_home / "store").get(scene_id)
    path = art.path("scene.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert all(ch.schema_id != 0 and ch.schema_id in summary.schemas for ch in summary.channels.values())
        topics = {ch.topic for ch in summary.channels.values()}
        assert {
            "/camera/rgb",
            "/camera/depth",
            "/camera/calibration",
            "/tf",
            "/scene/info",
        } <= topics
    from mcap_protobuf.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        images = {
            ch.topic: fx.decode_raw_image(msg)
            for _, ch, _, msg in reader.iter_decoded_messages(topics=["/camera/rgb", "/camera/depth"])
        }
    # the pixels the stage rendered: re-render the same scene and compare bit for bit
    from artifacts_schema import CollisionAssetRecord
    from gen2real.config import load_config
    from gen2real.objects import ObjectCatalog
    from gen2real.scene import make_scene
    from gen2real.sim import ObjectBody

    store = ArtifactStore(cli_home / "store")
    asset = CollisionAssetRecord.read_mcap(store.get(art.manifest.parents["collision"]).path("collision.mcap"))
    info = ObjectCatalog().get("025_mug")
    mesh = info.load_mesh()
    res = make_scene(
        ObjectBody((mesh.vertices, mesh.faces), asset.parts, asset.mass),
        load_config("quick").scene,
        0,
        object_id="025_mug",
        object_name=info.name,
        collision_asset_id=art.manifest.parents["collision"],
        source_mesh_sha256=info.mesh_sha256,
    )
    assert images["/camera/rgb"].tobytes() == res.record.rgb.tobytes()
    assert images["/camera/depth"].tobytes() == res.record.depth.tobytes()


def test_inspect_and_ls(two_runs, cli_home):
    scene_id = two_runs[0]["stages"][1]["artifact_id"]
    r = _cli(["inspect", scene_id[:10], "--json"], cli_home)
    assert r.returncode == 0, r.stderr
    manifest = json.loads(r.stdout)
    assert manifest["id"] == scene_id and manifest["type"] == "Scene"
    assert manifest["parents"]["collision"] == two_runs[0]["stages"][0]["artifact_id"]
    r = _cli(["inspect", scene_id], cli_home)
    assert "collision: CollisionAsset" in r.stdout  # the lineage tree
    r = _cli(["ls", "--json"], cli_home)
    assert {a["id"] for a in json.loads(r.stdout)} >= {s["artifact_id"] for s in two_runs[0]["stages"]}
    r = _cli(["inspect", "ffff0000"], cli_home)
    assert r.returncode == 2 and "no artifact" in r.stderr


def test_stages_prints_the_graph(cli_home):
    r = _cli(["stages", "--json"], cli_home)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [row["stage"] for row in rows] == list(stage_names(STAGES))
    parse = next(row for row in rows if row["stage"] == "parse")
    assert parse["writes"] == {"hand": "HandTrajectory", "object": "ObjectTrajectory"} and parse["config"] == "parse"
    r = _cli(["stages", "--profile", "quick", "--set", "demo_source=ground_truth", "--json"], cli_home)
    runs = {row["stage"]: row["runs"] for row in json.loads(r.stdout)}
    assert runs["retarget"] and not runs["parse"] and not runs["perception_quality"]
    r = _cli(["stages"], cli_home)
    assert r.returncode == 0 and all(name in r.stdout for name in stage_names(STAGES))


def test_a_backend_without_weights_fails_before_prefect_starts(tmp_path):
    home = tmp_path / "home"
    t0 = time.perf_counter()
    r = _cli(["run", "025_mug", "--set", "depth.backend=network"], home)
    seconds = time.perf_counter() - t0
    assert r.returncode == 2
    err_lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(err_lines) <= 3 and "Traceback" not in r.stderr, r.stderr
    assert "stage depth" in r.stderr and "depth.weights_path" in r.stderr
    assert "nothing ran" in r.stdout and "check failed" in r.stdout and "collision" in r.stdout
    assert not (home / "prefect" / "prefect.db").exists()  # no Prefect server was started for it
    assert seconds < 60


def test_bad_input_is_a_clear_error(cli_home):
    r = _cli(["run", "025_mugg", "--profile", "quick", "--json"], cli_home)
    assert r.returncode == 2 and "unknown object '025_mugg'" in r.stderr and "025_mug" in r.stderr
    assert r.stdout == ""
    r = _cli(["run", "025_mug", "--set", "scene.camera.fov=3"], cli_home)
    assert r.returncode == 2 and "scene.camera.fov" in r.stderr
    r = _cli(["run", "025_mug", "--set", "scene.camera.width=wide"], cli_home)
    assert r.returncode == 2 and "scene.camera.width" in r.stderr
    r = _cli(["sweep", "--suite", "language-13"], cli_home)
    assert r.returncode == 2 and "unknown suite 'language-13'" in r.stderr
    r = _cli(["sweep", "--suite", "language-12", "--instruction", "pick it up"], cli_home)
    assert r.returncode == 2 and "a suite names its own objects and instructions" in r.stderr


def test_a_run_killed_mid_stage_loses_nothing_and_the_rerun_completes(tmp_path):
    home = tmp_path / "home"
    ok = _cli(
        [
            "run",
            "011_banana",
            "--profile",
            "quick",
            "--json",
            "--set",
            "collision.method=convex_hull",
            "--until",
            "scene",
        ],
        home,
    )
    assert ok.returncode == 0, ok.stderr[-2000:]
    store = ArtifactStore(home / "store")
    before = {m.id: {n: sha256_file(store.get(m.id).path(n)) for n in m.files} for m in store.iter_manifests()}
    # the mug's decomposition runs for seconds: kill -9 while the stage holds its cache lock
    args = ["run", "025_mug", "--profile", "quick", "--json", "--until", "scene"]
    proc = subprocess.Popen(
        [*GEN2REAL, *args],
        env=_env(home),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    locks = home / "locks"
    deadline = time.time() + 240
    while time.time() < deadline and not (locks.exists() and any(locks.glob("*.lock"))):
        time.sleep(0.1)
    assert any(locks.glob("*.lock")), "the collision stage never started"
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    after = {m.id: {n: sha256_file(store.get(m.id).path(n)) for n in m.files} for m in store.iter_manifests()}
    assert after == before  # nothing new half-written, nothing old changed
    assert any(locks.glob("*.lock"))  # the killed run's lock is left behind...
    rerun = _cli(args, home, timeout=300)  # ...and the same command, the same key, is not blocked by it
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert all(s["state"] == "Completed" for s in json.loads(rerun.stdout)["stages"])
    assert not any(locks.glob("*.lock"))


def test_the_readme_stage_table_is_the_graph():
    from flows.stages import markdown_table

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    table = readme.split("<!-- stages:begin -->\n", 1)[1].split("<!-- stages:end -->", 1)[0]
    assert table == markdown_table(STAGES), "README's stage table is stale: paste `gen2real stages --markdown`"


def test_a_hardware_dry_run_prints_what_would_be_sent_and_sends_nothing(two_runs, cli_home):
    """The flow's earlier stages are cached by ``two_runs``; only the rollout runs again, on hardware's dry run."""
    r = _cli(["rollout", "025_mug", "--profile", "quick", "--backend", "hardware", *SHORT], cli_home)
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-3000:]
    out = r.stdout
    assert "DRY RUN: nothing was sent, no driver connected" in out
    assert "UR5e at 192.168.1.102 (RTDE :30004" in out and "modbus-tcp://192.168.11.210:6000 unit 1" in out
    assert "servo commands at 500 Hz" in out and "hand commands" in out and "peaks: TCP" in out
    assert "to execute: the same command with --execute" in out


def test_execute_asks_for_the_arms_address_and_a_wrong_answer_sends_nothing(cli_home):
    r = subprocess.run([*GEN2REAL, "rollout", "025_mug", "--profile", "quick", "--backend", "hardware", "--execute"],
                       env=_env(cli_home), capture_output=True, text=True, timeout=120, input="yes\n",
                       cwd=Path(__file__).resolve().parents[2])  # fmt: skip
    assert r.returncode == 1
    assert "--execute: this MOVES the robot." in r.stdout and "Type the arm's address (192.168.1.102)" in r.stdout
    assert "aborted: the answer was not 192.168.1.102; nothing was sent" in r.stderr + r.stdout
    assert "flow run" not in r.stdout  # the flow never started


def test_execute_needs_the_hardware_backend(cli_home):
    r = _cli(["rollout", "025_mug", "--execute"], cli_home, timeout=120)
    assert r.returncode == 2 and "--execute sends commands to a real robot: it needs --backend hardware" in r.stderr
