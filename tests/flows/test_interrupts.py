"""Ctrl-C stops a real ``gen2real run`` within seconds and leaves nothing behind; so does ``kill -9``.

Each run is a ``gen2real`` subprocess in a session of its own (as a terminal runs a command),
so its processes are found by session id; processes whose environment names the test's
``GEN2REAL_HOME`` are found too, wherever they went. The two tests share one home: the second
finds the stages before ``policy`` cached.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tasks.locking import StaleAwareLockManager

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
GEN2REAL = str(Path(sys.executable).parent / "gen2real")
BASE = ["run", "025_mug", "--profile", "quick", "--set", "collision.method=convex_hull",
        "--set", "demo_source=ground_truth"]  # fmt: skip
#: a long evaluation in two worker processes, after two short trainings
EVALUATE_LONG = ["--set", "policy.total_timesteps=512", "--set", "policy.validation_trials=0",
                 "--set", "evaluate.trials=2000", "--set", "evaluate.n_envs=2"]  # fmt: skip
#: a long training in two SubprocVecEnv worker processes
POLICY_LONG = ["--set", "policy.total_timesteps=1000000", "--set", "policy.n_envs=2",
               "--set", "policy.validation_trials=0"]  # fmt: skip
#: seconds from SIGINT until the run must have ended
INTERRUPT_LIMIT_S = 10.0
#: seconds from ``kill -9`` of the CLI until none of its processes may run
KILL_LIMIT_S = 5.0


@pytest.fixture(scope="module")
def run_home(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("interrupts")


class Run:
    """One ``gen2real run`` in its own session; output in files (a pipe nobody reads would block it)."""

    def __init__(self, home: Path, args: list[str], name: str):
        self.home, self.name = home, name
        self.tmp = home / f"tmp-{name}"  # the run's TMPDIR: its draft folders
        self.tmp.mkdir(parents=True, exist_ok=True)
        drop = ("PREFECT_API_URL", "PREFECT_API_DATABASE_CONNECTION_URL")
        env = {k: v for k, v in os.environ.items() if k not in drop}
        env.update(GEN2REAL_HOME=str(home / "g2r"), PREFECT_HOME=str(home / "g2r" / "prefect"), TMPDIR=str(self.tmp))
        self.out_path, self.err_path = home / f"{name}.out", home / f"{name}.err"
        with open(self.out_path, "w") as out, open(self.err_path, "w") as err:
            self.proc = subprocess.Popen([GEN2REAL, *BASE, *args], env=env, cwd=ROOT, stdout=out, stderr=err,
                                         stdin=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
        self.sid = self.proc.pid  # a new session's id is its leader's pid

    @property
    def store(self) -> Path:
        return self.home / "g2r" / "store"

    def output(self) -> str:
        return f"--- stdout\n{self.out_path.read_text()}\n--- stderr\n{self.err_path.read_text()[-4000:]}"

    def stored(self, stage: str) -> int:
        """How many artifacts of ``stage`` the store holds."""
        n = 0
        for manifest in self.store.glob("??/*/manifest.json"):
            with contextlib.suppress(OSError, ValueError):  # being written: not stored yet
                n += json.loads(manifest.read_text())["stage"] == stage
        return n

    def wait_until(self, what: str, check, timeout: float = 900.0) -> None:
        deadline = time.monotonic() + timeout
        while not check():
            code = self.proc.poll()
            assert code is None, f"{self.name} ended (code {code}) before {what}\n{self.output()}"
            assert time.monotonic() < deadline, f"{self.name}: no {what} within {timeout:.0f} s\n{self.output()}"
            time.sleep(0.2)

    def processes(self) -> dict[int, str]:
        """The live processes of this run: its session's, and any whose environment names its home."""
        return _processes(self.sid, f"GEN2REAL_HOME={self.home / 'g2r'}")

    def workers(self) -> list[int]:
        return [pid for pid, cmd in self.processes().items() if "spawn_main" in cmd]


def _processes(sid: int, marker: str) -> dict[int, str]:
    found = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            fields = (proc / "stat").read_text().rsplit(")", 1)[1].split()
            environ = (proc / "environ").read_bytes().decode(errors="replace").split("\0")
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # gone meanwhile
            continue
        if fields[0] in ("Z", "X"):  # dead, not yet reaped: not running
            continue
        if int(fields[3]) == sid or marker in environ:
            found[int(proc.name)] = cmd.strip()
    return found


def _no_process_left(run: Run, limit: float) -> float:
    """Seconds until none of ``run``'s processes is left; fails naming them after ``limit`` s."""
    t0 = time.monotonic()
    while left := run.processes():
        if time.monotonic() - t0 > limit:
            for pid in left:  # leave no orphan to the next test, then fail naming them
                os.kill(pid, signal.SIGKILL)
            pytest.fail(f"{run.name}: processes still running {limit} s on: {left}\n{run.output()}")
        time.sleep(0.05)
    return time.monotonic() - t0


def _rows(stdout: str) -> dict[str, str]:
    doc = json.loads(stdout.strip().splitlines()[-1])
    return {r["name"]: r["state"] for r in doc["stages"]}


def test_ctrl_c_during_evaluate_stops_the_run_and_the_rerun_resumes(run_home):
    run = Run(run_home, EVALUATE_LONG, "ctrl-c")
    try:
        run.wait_until("both policies stored", lambda: run.stored("policy") + run.stored("policy_absolute") >= 2)
        run.wait_until("the evaluation's worker processes", lambda: len(run.workers()) >= 2, timeout=120)
        time.sleep(2.0)  # into the trials
        assert run.proc.poll() is None and run.stored("evaluate") == 0
        t0 = time.monotonic()
        os.killpg(run.sid, signal.SIGINT)  # what a terminal's Ctrl-C does
        code = run.proc.wait(INTERRUPT_LIMIT_S + 20)
        ended = time.monotonic() - t0
    finally:
        if run.proc.poll() is None:
            os.killpg(run.sid, signal.SIGKILL)
    left_after = _no_process_left(run, 2.0)
    print(f"Ctrl-C during evaluate: the CLI ended {ended:.2f} s after SIGINT (code {code}); "
          f"its last process {left_after:.2f} s after the CLI")  # fmt: skip
    assert ended < INTERRUPT_LIMIT_S, run.output()
    assert code == 130, run.output()
    out, err = run.out_path.read_text(), run.err_path.read_text()
    table = out[out.index("stage") :]
    for stage in ("collision", "scene", "video", "depth", "retarget", "policy", "policy_absolute"):
        assert any(line.split("│")[1].strip() == stage and "Completed" in line for line in table.splitlines()
                   if line.count("│") > 2), f"{stage} not Completed in\n{out}"  # fmt: skip
    assert any("evaluate" in line and "Interrupted" in line for line in table.splitlines()), out
    assert "interrupted:" in err and "stage evaluate was interrupted" in err, err
    assert "Traceback" not in out + err, run.output()
    # nothing half-written: no staging folder, no draft, no stored evaluation, no live lock
    assert not list((run.store / ".staging").glob("*")), list((run.store / ".staging").iterdir())
    assert not list(run.tmp.glob("gen2real-draft-*")), list(run.tmp.iterdir())
    assert run.stored("evaluate") == 0
    locks = StaleAwareLockManager(run_home / "g2r" / "locks")
    assert not [p.name for p in (run_home / "g2r" / "locks").glob("*.lock") if locks.is_locked(p.stem)]

    # the rerun resumes after the last stored stage (a short evaluation: only its key changes)
    again = Run(run_home, [*EVALUATE_LONG, "--set", "evaluate.trials=4", "--json"], "rerun")
    assert again.proc.wait(900) == 0, again.output()
    states = _rows(again.out_path.read_text())
    print("rerun after Ctrl-C:", states)
    assert states == {"collision": "Cached", "scene": "Cached", "video": "Cached", "depth": "Cached",
                      "retarget": "Cached", "policy": "Cached", "policy_absolute": "Cached",
                      "evaluate": "Completed"}, again.output()  # fmt: skip
    _no_process_left(again, 2.0)


def test_kill_9_of_the_cli_during_policy_leaves_no_process(run_home):
    run = Run(run_home, POLICY_LONG, "kill-9")
    try:
        run.wait_until("the retargeted trajectory stored", lambda: run.stored("retarget") >= 1)
        run.wait_until("PPO's worker processes", lambda: len(run.workers()) >= 2, timeout=120)
        time.sleep(2.0)  # into the training
        before = run.processes()
        assert run.proc.poll() is None and len(before) >= 4, before  # the CLI, its server, 2 workers (+ tracker)
        t0 = time.monotonic()
        os.kill(run.proc.pid, signal.SIGKILL)
        run.proc.wait(10)
    finally:
        if run.proc.poll() is None:
            os.killpg(run.sid, signal.SIGKILL)
    _no_process_left(run, KILL_LIMIT_S)
    gone = time.monotonic() - t0
    print(f"kill -9 during policy: {len(before)} processes ({sorted(before.values())}); "
          f"none left {gone:.2f} s after the kill")  # fmt: skip
    # the dead run's lock is stale: the next run takes it over at once
    locks = StaleAwareLockManager(run_home / "g2r" / "locks")
    assert not [p.name for p in (run_home / "g2r" / "locks").glob("*.lock") if locks.is_locked(p.stem)]
