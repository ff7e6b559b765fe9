"""Ctrl-C stops a real ``gen2real run`` within seconds and leaves nothing behind; so does ``kill -9``.

Each run is a ``gen2real`` subprocess in a session of its own (as a terminal runs a command),
so its processes are found by session id; processes whose environment names the test's
``GEN2REAL_HOME`` are found too, wherever they went. The two slow tests share one home: the
second finds the stages before ``policy`` cached. The fast tests check the library's worker
hook (:mod:`gen2real.procs`) on a plain ``multiprocessing`` pool.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from tasks.locking import StaleAwareLockManager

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
        """The run's multiprocessing workers that have built their simulation (MuJoCo loaded):
        past their start, so past :func:`gen2real.procs.worker_start`."""
        found = []
        for pid, cmd in self.processes().items():
            with contextlib.suppress(OSError):
                if "spawn_main" in cmd and "mujoco" in Path(f"/proc/{pid}/maps").read_text():
                    found.append(pid)
        return found

    def wait_exit(self, timeout: float) -> int:
        """The CLI's exit code; fails, with its process state, if it runs on after ``timeout`` s."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            pid = self.proc.pid
            state = {n: Path(f"/proc/{pid}/{n}").read_text()[:200] for n in ("stat", "wchan")}
            pytest.fail(f"{self.name}: the CLI still runs {timeout} s on: {state}\n{self.output()}")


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


# An owner process with a spawn Pool of two workers set up by worker_start, as the evaluation
# makes one: prints the workers' pids, then waits on a long map (a trial each) until interrupted.
_OWNER = """
import multiprocessing as mp, os, sys, time
from gen2real.procs import worker_start

def trial(i):
    time.sleep(600)

if __name__ == "__main__":
    with mp.get_context("spawn").Pool(2, initializer=worker_start, initargs=(os.getpid(),)) as pool:
        res = pool.map_async(trial, range(2))
        pids = [p.pid for p in mp.active_children()]
        print(" ".join(map(str, pids)), flush=True)
        try:
            res.wait(600)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            raise
"""


def _owner(tmp_path) -> tuple[subprocess.Popen, list[int]]:
    script = tmp_path / "owner.py"
    script.write_text(_OWNER)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, start_new_session=True)  # fmt: skip
    workers = [int(p) for p in proc.stdout.readline().split()]
    assert len(workers) == 2, proc.stderr.read()
    time.sleep(1.0)  # the workers' start (imports, worker_start) and their trial
    return proc, workers


def _gone(pids: list[int], limit: float) -> float:
    """Seconds until every process in ``pids`` has ended; fails after ``limit`` s."""
    from gen2real.procs import process_alive

    t0 = time.monotonic()
    while alive := [p for p in pids if process_alive(p)]:
        if time.monotonic() - t0 > limit:
            for p in alive:
                os.kill(p, signal.SIGKILL)
            pytest.fail(f"worker processes {alive} still running {limit} s on")
        time.sleep(0.02)
    return time.monotonic() - t0


def test_pool_workers_die_with_their_owner_on_kill_9(tmp_path):
    proc, workers = _owner(tmp_path)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    assert _gone(workers, 2.0) < 2.0


def test_pool_workers_ignore_ctrl_c_and_their_owner_ends_them(tmp_path):
    proc, workers = _owner(tmp_path)
    os.killpg(proc.pid, signal.SIGINT)  # the whole group, as a terminal does
    out, err = proc.communicate(timeout=10)
    assert out.strip() == "interrupted" and "KeyboardInterrupt" in err
    assert err.count("Traceback") == 1, err  # the owner's only: no worker died of the SIGINT
    assert _gone(workers, 2.0) < 2.0


# An owner process with one spawn worker handed a WorkerFactory, as SB3's SubprocVecEnv is: the
# wrapped callable records, as it is unpickled, whether worker_start had already run.
_FACTORY_OWNER = """
import multiprocessing as mp, os, signal, time
from gen2real.procs import WorkerFactory

class Probe:
    def __reduce__(self):
        return (_loaded, ())

    def __call__(self):
        print("armed before the callable was loaded:", self.armed, flush=True)
        time.sleep(600)

def _loaded():
    probe = Probe.__new__(Probe)
    probe.armed = signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    return probe

def work(factory):
    factory()

if __name__ == "__main__":
    worker = mp.get_context("spawn").Process(target=work, args=(WorkerFactory(os.getpid(), Probe()),), daemon=True)
    worker.start()
    print(worker.pid, flush=True)
    worker.join()
"""


def test_a_worker_factory_arms_the_worker_before_loading_its_callable(tmp_path):
    script = tmp_path / "factory_owner.py"
    script.write_text(_FACTORY_OWNER)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip
    worker = int(proc.stdout.readline())
    assert proc.stdout.readline().strip() == "armed before the callable was loaded: True", proc.stderr.read()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    assert _gone([worker], 2.0) < 2.0


def test_a_worker_factory_copied_in_its_owner_stays_usable():
    import pickle

    from gen2real.procs import WorkerFactory

    copy = pickle.loads(pickle.dumps(WorkerFactory(os.getpid(), abs)))
    assert copy(-3) == 3 and copy.owner_pid == os.getpid()
    assert signal.getsignal(signal.SIGINT) is not signal.SIG_IGN  # the owner's Ctrl-C is untouched


def test_worker_start_refuses_the_owner_itself():
    from gen2real.procs import worker_start

    with pytest.raises(RuntimeError, match="not in its owner"):
        worker_start(os.getpid())


@pytest.mark.slow
def test_ctrl_c_during_evaluate_stops_the_run_and_the_rerun_resumes(run_home):
    run = Run(run_home, EVALUATE_LONG, "ctrl-c")
    both = lambda: run.stored("policy") + run.stored("policy_absolute") >= 2  # noqa: E731
    _ctrl_c_during(run, "evaluate", both, "the evaluation's worker processes", 1.0,
                   lambda: run.stored("evaluate") == 0)  # fmt: skip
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

    # the rerun resumes after the last stored stage (a short evaluation: only its key changes, and the
    # rollout stage after it, which reads the evaluation, runs too)
    again = Run(run_home, [*EVALUATE_LONG, "--set", "evaluate.trials=4", "--json"], "rerun")
    assert again.proc.wait(900) == 0, again.output()
    states = _rows(again.out_path.read_text())
    print("rerun after Ctrl-C:", states)
    assert states == {"collision": "Cached", "scene": "Cached", "video": "Cached", "depth": "Cached",
                      "retarget": "Cached", "policy": "Cached", "policy_absolute": "Cached",
                      "evaluate": "Completed", "rollout": "Completed"}, again.output()  # fmt: skip
    _no_process_left(again, 2.0)


def _ctrl_c_during(run: Run, stage: str, stored: Callable[[], bool], workers: str, into_s: float,
                   still: Callable[[], bool] = lambda: True) -> None:  # fmt: skip
    """Ctrl-C (SIGINT to the run's process group, as a terminal sends it) ``into_s`` after
    ``stored()`` holds and ``workers`` (2 or more) run, while ``still()`` holds: the CLI must end
    within INTERRUPT_LIMIT_S with code 130, and none of its processes outlive it by 2 s."""
    try:
        run.wait_until("the stages before " + stage, stored)
        run.wait_until(workers, lambda: len(run.workers()) >= 2, timeout=300)
        time.sleep(into_s)
        assert run.proc.poll() is None and still()
        t0 = time.monotonic()
        os.killpg(run.sid, signal.SIGINT)
        code = run.wait_exit(INTERRUPT_LIMIT_S + 20)
        ended = time.monotonic() - t0
    finally:
        if run.proc.poll() is None:
            os.killpg(run.sid, signal.SIGKILL)
    left_after = _no_process_left(run, 2.0)
    print(f"Ctrl-C during {stage}: the CLI ended {ended:.2f} s after SIGINT (code {code}); "
          f"its last process {left_after:.2f} s after the CLI")  # fmt: skip
    assert ended < INTERRUPT_LIMIT_S, run.output()
    assert code == 130, run.output()


def _kill_9_during(run: Run, stage: str, stored: Callable[[], bool], workers: str) -> None:
    """``kill -9`` of the CLI once ``stored()`` holds and ``workers`` (2 or more) run: none of its
    processes may outlive it by more than KILL_LIMIT_S."""
    try:
        run.wait_until("the stages before " + stage, stored)
        run.wait_until(workers, lambda: len(run.workers()) >= 2, timeout=300)
        time.sleep(1.0)  # into the stage
        before = run.processes()
        assert run.proc.poll() is None and len(before) >= 4, before  # the CLI, its server, 2 workers (+ tracker)
        t0 = time.monotonic()
        os.kill(run.proc.pid, signal.SIGKILL)
        run.wait_exit(10)
    finally:
        if run.proc.poll() is None:
            os.killpg(run.sid, signal.SIGKILL)
    _no_process_left(run, KILL_LIMIT_S)
    gone = time.monotonic() - t0
    print(f"kill -9 during {stage}: {len(before)} processes ({sorted(before.values())}); "
          f"none left {gone:.2f} s after the kill")  # fmt: skip


@pytest.mark.slow
def test_kill_9_of_the_cli_during_policy_leaves_no_process(run_home):
    run = Run(run_home, POLICY_LONG, "kill-9")
    _kill_9_during(run, "policy", lambda: run.stored("retarget") >= 1, "PPO's worker processes")
    # the dead run's lock is stale: the next run takes it over at once
    locks = StaleAwareLockManager(run_home / "g2r" / "locks")
    assert not [p.name for p in (run_home / "g2r" / "locks").glob("*.lock") if locks.is_locked(p.stem)]


@pytest.mark.slow
def test_ctrl_c_during_policy_stops_the_run_within_seconds(run_home):
    """Three Ctrl-Cs at different moments of training: most of its time the CLI waits in SB3's
    step_wait for its two workers, and a SIGINT between the two results used to leave SB3's close
    waiting for a result it had already taken (the run never ended)."""
    for attempt in range(3):
        run = Run(run_home, POLICY_LONG, f"ctrl-c-policy-{attempt}")
        before = lambda: run.stored("retarget") >= 1  # noqa: B023, E731
        _ctrl_c_during(run, f"policy ({attempt})", before, "PPO's worker processes", 2.0 + 0.37 * attempt)
        assert "stage policy was interrupted" in run.err_path.read_text(), run.output()


@pytest.mark.slow
def test_kill_9_of_the_cli_during_evaluate_leaves_no_dask_worker(run_home):
    """The evaluation's trials run on a local Dask cluster (tasks/fanout.py): its workers die with the CLI."""
    run = Run(run_home, [*EVALUATE_LONG, "--set", "evaluate.trials=3000"], "kill-9-evaluate")
    both = lambda: run.stored("policy") + run.stored("policy_absolute") >= 2  # noqa: E731
    _kill_9_during(run, "evaluate", both, "the evaluation's Dask workers")


def _failed_after_sigterm() -> EOFError:
    """What PPO's clean-up raised on SIGTERM to the run's group: the pipe of a worker that died with
    the CLI closed while Prefect's ``TerminationSignal`` was being handled."""
    from prefect.exceptions import TerminationSignal

    try:
        try:
            raise TerminationSignal(signal.SIGTERM)
        finally:
            raise EOFError()
    except EOFError as exc:
        return exc


def test_a_signal_under_a_clean_up_error_is_found_and_a_plain_error_is_not():
    from prefect.exceptions import TerminationSignal

    from flows.per_object import interrupting

    assert isinstance(interrupting(_failed_after_sigterm()), TerminationSignal)
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise RuntimeError("closing failed") from exc
    except RuntimeError as exc:
        assert isinstance(interrupting(exc), KeyboardInterrupt)
    assert interrupting(EOFError("a worker crashed")) is None
    assert interrupting(None) is None
    looped = ValueError("a")
    looped.__context__ = ValueError("b")
    looped.__context__.__context__ = looped  # a cycle ends the walk
    assert interrupting(looped) is None


def test_a_stage_failed_by_sigterm_ends_the_run_instead_of_failing(prefect_harness):
    """A multi-run flow (``gen2real ablate``) records a failed stage and goes on to its next run;
    a stage whose failure came from SIGTERM must end the run (the signal is raised again)."""
    from types import SimpleNamespace

    from prefect import flow, task
    from prefect.exceptions import TerminationSignal

    from flows.per_object import _run_stage

    @task
    def killed():
        raise _failed_after_sigterm()

    @task
    def broken():
        raise EOFError("a worker crashed")

    @flow
    def one(fn):
        return _run_stage(SimpleNamespace(name="policy"), fn, {})

    # leaving the outermost flow, Prefect re-sends the signal to the process under the handler it
    # found (what ends a real CLI): here a recorder, not the test process's default
    received: list[int] = []
    before = signal.signal(signal.SIGTERM, lambda signum, frame: received.append(signum))
    try:
        with pytest.raises(TerminationSignal):
            one(killed)
    finally:
        signal.signal(signal.SIGTERM, before)
    assert received == [signal.SIGTERM]
    row, result = one(broken)
    assert row["state"] == "Failed" and "EOFError: a worker crashed" in row["error"] and result is None


def test_a_ctrl_c_a_library_swallowed_still_ends_the_run(prefect_harness):
    """pydantic-core turns a KeyboardInterrupt raised inside a serializer into a
    PydanticSerializationError with no ``__cause__`` (the slow evaluate test hit it: exit 1, the stage
    "failed"). A stage that fails after a SIGINT the CLI recorded ends the run as interrupted."""
    from types import SimpleNamespace

    from prefect import flow, task
    from pydantic import BaseModel, model_serializer

    from flows.lifetime import recording_sigint
    from flows.per_object import _run_stage

    class Record(BaseModel):
        x: int = 1

        @model_serializer(mode="wrap")
        def _ser_model(self, handler):
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C, arriving while the record is serialized
            return handler(self)

    @task
    def serializing():
        return Record().model_dump_json()

    @task
    def broken():
        raise EOFError("a worker crashed")

    @flow
    def one(fn):
        return _run_stage(SimpleNamespace(name="evaluate"), fn, {})

    with recording_sigint():
        with pytest.raises(KeyboardInterrupt, match=r"during stage evaluate .*PydanticSerializationError"):
            one(serializing)
        row, result = one(broken)  # no SIGINT during this stage: a failed stage, the run goes on
    assert row["state"] == "Failed" and "EOFError" in row["error"] and result is None
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
