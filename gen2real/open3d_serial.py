"""open3d on one thread: ``from gen2real.open3d_serial import o3d``.

open3d (0.20) runs its CPU parallel loops on oneAPI TBB, which no ``OMP_NUM_THREADS`` reaches
and ``threadpoolctl`` does not see. On several threads its reductions add in a different order
from call to call, so the same ICP from the same start gives a transformation that differs in
its last bits (measured here: four calls, four answers on 2 threads; one answer on one), and the
seeded RANSAC of the global registration is not repeatable either (isl-org/Open3D#7475). The
parse stage's object poses rest on both, so two runs of the same inputs stored different
artifacts from ``parse`` on, and every stage after missed the cache. This module limits open3d
to one thread (``o3d.utility.set_max_threads(1)``, process-wide) when it first loads; every open3d
call of the project imports it from here. The cost is open3d's share of the run on one core
(the hand fit, on torch, keeps the run's threads: :mod:`gen2real.threads`).
"""

from __future__ import annotations

import open3d as o3d

o3d.utility.set_max_threads(1)

__all__ = ["o3d"]
