"""The one thread setting (gen2real.threads): the share arithmetic, the budget's sources and
their errors, what apply() sets, and that spawned workers (a Pool, SB3's SubprocVecEnv) take
their share at their start."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from gen2real import threads
from gen2real.errors import ConfigError


@pytest.mark.parametrize(
    ("budget", "workers", "share"),
    [(2, 2, 1), (4, 2, 2), (5, 2, 2), (6, 4, 1), (1, 2, 1), (3, 4, 1), (8, 1, 8)],
)
def test_worker_share_splits_the_budget(budget, workers, share):
    assert threads.worker_share(budget, workers) == share


@pytest.mark.parametrize(("budget", "workers"), [(0, 1), (2, 0), (-1, 2)])
def test_worker_share_refuses_nonpositive_counts(budget, workers):
    with pytest.raises(ValueError, match=f"budget={budget}, workers={workers}"):
        threads.worker_share(budget, workers)


def test_the_default_budget_is_the_cores_this_process_may_use():
    assert threads.thread_budget({}) == len(os.sched_getaffinity(0)) == threads.available_cores()
    assert threads.thread_budget({"GEN2REAL_THREADS": " "}) == threads.available_cores()


def test_gen2real_threads_sets_the_budget():
    assert threads.thread_budget({"GEN2REAL_THREADS": "3"}) == 3
    assert threads.thread_budget({"GEN2REAL_THREADS": "64"}) == 64  # more than the cores is the user's choice


@pytest.mark.parametrize("value", ["0", "-2", "two", "1.5"])
def test_a_bad_gen2real_threads_names_the_variable_and_the_fix(value):
    pattern = rf"GEN2REAL_THREADS='{value}' is not a positive whole number.*set it to e\.g\."
    with pytest.raises(ConfigError, match=pattern):
        threads.thread_budget({"GEN2REAL_THREADS": value})


def test_a_library_variable_set_before_caps_its_library():
    env = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "8"}
    assert threads.library_threads(4, env) == {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 4}
    one = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}
    assert threads.library_threads(4, {"OMP_NUM_THREADS": "1"}) == one  # as the tests set it: every pool at one
    assert threads.library_threads(4, {"MKL_NUM_THREADS": "2"}) == {**dict.fromkeys(one, 4), "MKL_NUM_THREADS": 2}
    assert threads.library_threads(4, {}) == dict.fromkeys(one, 4)
    assert threads.library_threads(2, {"OMP_NUM_THREADS": "3,1"})["OMP_NUM_THREADS"] == 2  # nested levels: the outer
    with pytest.raises(ConfigError, match=r"MKL_NUM_THREADS='many'.*fix or unset it"):
        threads.library_threads(2, {"MKL_NUM_THREADS": "many"})


def _fresh_python(code: str, env: dict[str, str]) -> dict:
    """Run ``code`` (which prints one JSON line last) in a fresh interpreter with ``env`` on top of
    this one's environment minus the thread variables."""
    drop = (threads.ENV, *threads.LIBRARY_VARS, threads.WAIT_POLICY_VAR)
    base = {k: v for k, v in os.environ.items() if k not in drop}
    done = subprocess.run([sys.executable, "-c", code], env={**base, **env}, capture_output=True, text=True,
                          timeout=300, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


_APPLY_THEN_IMPORT = """
import json
from gen2real import threads
budget = threads.apply()
import numpy, torch  # loaded after apply: they start from the environment it set
info = threads.describe()
print(json.dumps({"budget": budget, "torch": torch.get_num_threads(), "interop": torch.get_num_interop_threads(),
                  "env": {k: info[k] for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                               "OMP_WAIT_POLICY")},
                  "pools": info["pools"]}))
"""

_IMPORT_THEN_APPLY = """
import json
import numpy, torch
from gen2real import threads
budget = threads.apply()
print(json.dumps({"budget": budget, "torch": torch.get_num_threads(), "interop": torch.get_num_interop_threads(),
                  "pools": threads.describe()["pools"]}))
"""


def test_apply_before_the_imports_sets_every_pool_from_the_environment():
    got = _fresh_python(_APPLY_THEN_IMPORT, {"GEN2REAL_THREADS": "3"})
    assert got["budget"] == 3 and got["torch"] == min(3, threads.available_cores())  # torch caps its env at the cores
    assert got["env"] == {"OMP_NUM_THREADS": "3", "MKL_NUM_THREADS": "3", "OPENBLAS_NUM_THREADS": "3",
                          "OMP_WAIT_POLICY": "PASSIVE"}  # fmt: skip
    apis = {api for api, _, _ in got["pools"]}
    assert {"openmp", "openblas"} <= apis, got["pools"]  # torch's libgomp and numpy's OpenBLAS were found
    assert all(n == min(3, threads.available_cores()) for _, _, n in got["pools"]), got["pools"]  # likewise OpenBLAS


def test_apply_after_the_imports_resets_the_loaded_pools():
    got = _fresh_python(_IMPORT_THEN_APPLY, {"GEN2REAL_THREADS": "3"})
    assert got["budget"] == 3 and got["torch"] == 3 and got["interop"] == 3
    assert got["pools"] and all(n == 3 for _, _, n in got["pools"]), got["pools"]


def test_the_tests_omp_num_threads_1_keeps_every_pool_at_one_thread():
    got = _fresh_python(_APPLY_THEN_IMPORT, {"GEN2REAL_THREADS": "3", "OMP_NUM_THREADS": "1"})
    assert got["torch"] == 1
    assert got["env"]["OMP_NUM_THREADS"] == got["env"]["MKL_NUM_THREADS"] == got["env"]["OPENBLAS_NUM_THREADS"] == "1"
    assert all(n == 1 for _, _, n in got["pools"]), got["pools"]


def test_a_wait_policy_the_user_set_is_kept():
    got = _fresh_python(_APPLY_THEN_IMPORT, {"GEN2REAL_THREADS": "2", "OMP_WAIT_POLICY": "ACTIVE"})
    assert got["env"]["OMP_WAIT_POLICY"] == "ACTIVE"


def test_limited_lowers_torch_threads_for_the_block_and_never_raises_them():
    import torch

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        with threads.limited(1) as n:
            assert n == 1 and torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
        with threads.limited(8) as n:
            assert n == 2 and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


# -- spawned workers: what they report from inside ------------------------------------------------
def _worker_report(_: int = 0) -> dict:
    import torch
    from threadpoolctl import threadpool_info

    return {"pid": os.getpid(), "torch": torch.get_num_threads(), "budget": os.environ.get(threads.ENV),
            "omp": os.environ.get("OMP_NUM_THREADS"),
            "pools": sorted({p["num_threads"] for p in threadpool_info()})}  # fmt: skip


class _ReportEnv(gym.Env):
    """A one-step environment whose ``report()`` says its worker's threads."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        return np.zeros(1, np.float32), 0.0, True, False, {}

    def report(self) -> dict:
        return _worker_report()


def _report_env_in_worker_of(workers: int):
    def build():
        threads.start_worker(workers)
        return _ReportEnv()

    return build


def _thread_env(monkeypatch, budget: int) -> None:
    """This process's budget ``budget`` and no library variable, as a worker's owner sees them
    after its own :func:`threads.apply`; the spawned workers inherit this environment."""
    monkeypatch.setenv(threads.ENV, str(budget))
    for var in threads.LIBRARY_VARS:
        monkeypatch.delenv(var, raising=False)


def test_a_subproc_vec_env_worker_takes_its_share_at_its_start(monkeypatch):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    _thread_env(monkeypatch, 6)
    vec = SubprocVecEnv([_report_env_in_worker_of(2)] * 2, start_method="spawn")
    try:
        reports = vec.env_method("report")
    finally:
        vec.close()
    assert len({r["pid"] for r in reports}) == 2
    for r in reports:  # 6 threads, 2 workers: 3 each (neither the budget nor this machine's cores)
        assert r["torch"] == 3 and r["budget"] == "3" and r["omp"] == "3" and r["pools"] == [3], r


# -- the control stages' own worker starts -----------------------------------------------------------
def _call_and_report(pickled_factory: bytes) -> dict:
    import cloudpickle

    cloudpickle.loads(pickled_factory)()
    return _worker_report()


def test_the_ppo_env_factory_takes_its_share_in_a_spawned_worker(monkeypatch, quick_config):
    import cloudpickle

    from gen2real.control.synthetic import box_task
    from gen2real.control.train import _make

    _thread_env(monkeypatch, 6)
    task = box_task(quick_config.control)
    in_process, in_worker = (_make(task, quick_config.control, "residual", 0, workers=n) for n in (0, 2))
    with mp.get_context("spawn").Pool(1) as pool:  # one worker: first the in-process factory (no share), then the other
        plain = pool.apply(_call_and_report, (cloudpickle.dumps(in_process),))
        shared = pool.apply(_call_and_report, (cloudpickle.dumps(in_worker),))
    assert plain["torch"] == min(6, threads.available_cores()) != 3 and plain["budget"] == "6"
    assert shared["torch"] == 3 and shared["budget"] == "3" and shared["pools"] == [3], shared


def test_the_evaluation_pool_workers_take_their_share(monkeypatch):
    from gen2real.control.evaluate import _start_worker

    _thread_env(monkeypatch, 6)
    with mp.get_context("spawn").Pool(2, initializer=_start_worker, initargs=(os.getpid(), 2)) as pool:
        reports = pool.map(_worker_report, range(2))
    for r in reports:
        assert r["torch"] == 3 and r["budget"] == "3" and r["pools"] == [3], r
