"""How many threads each process uses: one setting, ``GEN2REAL_THREADS``.

Every native thread pool in a run follows it: torch's intra-op pool (OpenMP, with MKL inside
torch), numpy's and scipy's OpenBLAS, and the worker processes that the
control stages start (SB3's ``SubprocVecEnv``, the evaluation's trial ``Pool``), which split
their owner's threads between them (:func:`worker_share`).

Why it matters. Two runs on one machine each started every pool at the machine's core count,
and libgomp (torch's OpenMP) *spins* at the end of every parallel region until all of its
threads arrive. The hand fit runs thousands of tiny parallel regions a second; with more
threads than cores, the spinning thread burns the core that the thread it waits for needs.
Measured on this project's 2-core machine (the parse stage's hand fit on the quick mug clip,
8 frames, torch 2 threads): 21.8 CPU-s with ``OMP_WAIT_POLICY=PASSIVE`` against 117.5 CPU-s
with libgomp's default spin while the machine was busy, and two fits at once took 63 s each
instead of 740 s. So the default wait policy here is ``PASSIVE`` (idle OpenMP threads sleep;
a policy the user set is kept), and the thread counts are one setting.

Precedence: an explicit count (``gen2real run --threads N``) over ``GEN2REAL_THREADS`` over
the cores this process may use (``len(os.sched_getaffinity(0))``). A library variable that is
already set (``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``) caps its
library. open3d is the exception: it runs on TBB, which none of these reach, and always on one
thread, so that its registrations repeat run to run (:mod:`gen2real.open3d_serial`).

Environment variables reach a library only if they are set before it loads (libgomp reads
``OMP_NUM_THREADS`` and the wait policy at ``import torch``); :func:`apply` therefore runs
first thing in a process (the CLI, before the flow's imports; a worker, at its start), and
also sets what it can at run time in libraries already loaded (torch, and every OpenMP / BLAS
pool that ``threadpoolctl`` finds). Spawned workers inherit the environment: each starts with
its owner's budget and takes its share.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator, Mapping

from gen2real.errors import ConfigError

ENV = "GEN2REAL_THREADS"
#: the library variables the budget sets (and that, set before, cap their library)
LIBRARY_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
WAIT_POLICY_VAR = "OMP_WAIT_POLICY"
DEFAULT_WAIT_POLICY = "PASSIVE"


def available_cores() -> int:
    """The number of CPUs this process may run on (its affinity mask; ``os.cpu_count()`` where
    the platform has no affinity)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _positive(name: str, value: str, hint: str) -> int:
    text = value.strip().split(",")[0]  # OMP_NUM_THREADS may list nested levels: the outer one
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ConfigError(f"{name}={value!r} is not a positive whole number of threads; {hint}")
    return n


def thread_budget(environ: Mapping[str, str] | None = None) -> int:
    """Threads this process may use: ``GEN2REAL_THREADS`` if set, else :func:`available_cores`.

    Raises:
        ConfigError: ``GEN2REAL_THREADS`` is set but not a whole number >= 1.
    """
    env = os.environ if environ is None else environ
    value = env.get(ENV, "").strip()
    if not value:
        return available_cores()
    hint = f"set it to e.g. {available_cores()} (or unset it: the cores this process may use, {available_cores()})"
    return _positive(ENV, value, hint)


def worker_share(budget: int, workers: int) -> int:
    """Threads for each of ``workers`` processes that run at once on a ``budget`` of threads:
    ``budget // workers``, at least 1 (with more workers than threads each gets one, and the
    processes themselves share the cores).

    Raises:
        ValueError: ``budget`` or ``workers`` below 1.
    """
    if budget < 1 or workers < 1:
        raise ValueError(f"worker_share needs budget >= 1 and workers >= 1, got budget={budget}, workers={workers}")
    return max(1, budget // workers)


def library_threads(budget: int, environ: Mapping[str, str] | None = None) -> dict[str, int]:
    """Per library variable, the threads it gets for ``budget`` (``{"OMP_NUM_THREADS": 2, ...}``).

    A variable already set lower caps its library. MKL (inside torch, which reads
    ``MKL_NUM_THREADS`` over ``OMP_NUM_THREADS``) and OpenBLAS (which falls back to
    ``OMP_NUM_THREADS``) follow OpenMP's count unless their own variable is set, as the libraries
    themselves do: ``OMP_NUM_THREADS=1`` alone keeps every pool at one thread.
    """
    env = os.environ if environ is None else environ

    def capped(var: str, default: int) -> int:
        value = env.get(var, "").strip()
        if not value:
            return default
        return min(budget, _positive(var, value, f"fix or unset it (the thread setting is {ENV})"))

    omp = capped("OMP_NUM_THREADS", budget)
    return {"OMP_NUM_THREADS": omp, "MKL_NUM_THREADS": capped("MKL_NUM_THREADS", omp),
            "OPENBLAS_NUM_THREADS": capped("OPENBLAS_NUM_THREADS", omp)}  # fmt: skip


def apply(threads: int | None = None) -> int:
    """Give this process ``threads`` threads (default :func:`thread_budget`) in every pool.

    Sets ``GEN2REAL_THREADS`` (read by the worker processes this one starts) and the library
    variables (for libraries loaded later, here and in children), ``OMP_WAIT_POLICY=PASSIVE``
    unless set; then torch's intra-op and inter-op threads if torch is loaded (inter-op only
    while torch still allows it), and every OpenMP / BLAS pool already loaded. torch is not
    imported here (the CLI's checks before the first stage run without it): loaded later, it
    starts from ``OMP_NUM_THREADS``, which torch itself caps at the machine's cores.

    Returns:
        The budget applied (threads).

    Raises:
        ConfigError: ``threads`` below 1, or a thread variable that is not a positive number.
    """
    budget = thread_budget() if threads is None else threads
    if budget < 1:
        raise ConfigError(f"--threads {budget}: a run needs at least 1 thread")
    libs = library_threads(budget)
    os.environ[ENV] = str(budget)
    os.environ.update({var: str(n) for var, n in libs.items()})
    os.environ.setdefault(WAIT_POLICY_VAR, DEFAULT_WAIT_POLICY)
    omp, mkl = libs["OMP_NUM_THREADS"], libs["MKL_NUM_THREADS"]
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(mkl)  # also MKL's count inside torch
        with contextlib.suppress(RuntimeError):  # torch allows it once, before any inter-op work
            torch.set_num_interop_threads(mkl)
    _limit_loaded_pools({"openmp": omp, "openblas": libs["OPENBLAS_NUM_THREADS"], "mkl": mkl})
    return budget


def _limit_loaded_pools(limits: dict[str, int]) -> None:
    """Set the size of every pool loaded in this process, by its ``threadpoolctl`` internal API
    (``openmp``, ``openblas``, ``mkl``; any other BLAS takes OpenBLAS's count). A static OpenMP
    inside a library is invisible here and only follows the environment (open3d's TBB does not
    even do that: :mod:`gen2real.open3d_serial`)."""
    from threadpoolctl import ThreadpoolController

    controller = ThreadpoolController()
    for lib in controller.lib_controllers:
        n = limits.get(lib.internal_api, limits["openblas"])
        controller.select(filepath=lib.filepath).limit(limits=n)  # not restored: the process's setting


def start_worker(workers: int) -> int:
    """In a worker process, one of ``workers`` that its owner runs at once: apply this worker's
    share of the owner's budget (the ``GEN2REAL_THREADS`` it inherited). Call it first thing in
    the worker (a ``Pool`` initializer, an env factory), never in the owner.

    Returns:
        The worker's threads.
    """
    import torch  # noqa: F401  (loaded now, so that apply() sets its pool: every such worker uses it)

    return apply(worker_share(thread_budget(), workers))


@contextlib.contextmanager
def limited(threads: int) -> Iterator[int]:
    """Run the block with at most ``threads`` torch intra-op threads (never more than the
    process has), then restore them. For work on tensors too small to gain from more threads,
    whose result should not depend on the machine's thread count (PPO's MLP, the batched
    retargeting solve).

    Yields:
        The threads the block runs with.
    """
    import torch

    before = torch.get_num_threads()
    now = max(1, min(threads, before))
    torch.set_num_threads(now)
    try:
        yield now
    finally:
        torch.set_num_threads(before)


def describe() -> dict:
    """This process's thread settings: the budget, the library variables and wait policy,
    torch's pools (if loaded) and the OpenMP / BLAS pools ``threadpoolctl`` finds."""
    from threadpoolctl import threadpool_info

    out: dict = {"budget": thread_budget(), "cores": available_cores(),
                 **{var: os.environ.get(var) for var in (*LIBRARY_VARS, WAIT_POLICY_VAR)}}  # fmt: skip
    torch = sys.modules.get("torch")
    if torch is not None:
        out["torch_intra_op"] = torch.get_num_threads()
        out["torch_inter_op"] = torch.get_num_interop_threads()
    out["pools"] = [(p["internal_api"], os.path.basename(p["filepath"]), p["num_threads"]) for p in threadpool_info()]
    return out
