"""Grasp closure: the retargeted trajectory made into an anchor a position-controlled hand can
grasp with.

The retargeting objective (fingertips, wrist rotation, joint similarity) places the robot's
fingertips near the human's but knows nothing of the object: on the Inspire the long palm
ends up centimetres from the object while the finger links pass through it, and a position
target *on* a surface pushes with no force. Replayed, such an anchor shoves the object away.
Closure keeps the demonstration's wrist motion and timing and changes the anchor only around
and after the grasp, with kinematic geometry queries on the simulation model
(``mj_geomDistance`` between the hand's and the object's collision geometry):

1. **Grasp frame** ``k_g``: ``grasp_lead_seconds`` before the object reference first rises
   ``lift_threshold`` above its start (the height, so a drifting reference does not count).
   The geometry below is queried against the object where it rests (the task's initial
   pose), not the reference's pose there: a generated video's object reference drifts.
2. **Approach**: at ``k_g``, with the hand open (the closing actuators at their lower
   bounds), the wrist moves along the palm normal (the mean direction the fingertips travel
   when the hand closes, less its component along the open fingers) until the palm is
   ``palm_margin`` from the object, at most ``approach_max``, stopping before any hand
   geometry would touch the object or the table; a palm already closer than its margin backs
   off instead.
   First, a hand the retargeting left in the table is raised until it clears the table by
   ``table_clearance``, and an open hand that starts inside the object (a perturbed grasp of
   step 5) backs off along the palm normal until it clears it.
3. **Closure**: each closing actuator (the robot config's ``closing_actuators``, with its
   coupled followers) is swept from open toward its upper limit until one of its
   links comes within ``contact_tolerance`` of the object; its target is that value plus
   ``squeeze`` (the position error that makes the grip force), clipped to the limit. A finger
   that touches the table first stops there; one that never touches closes fully (it wraps).
4. **Trajectory**: the closing window starts ``close_seconds`` before ``k_g``, or earlier (at
   most ``window_max_seconds``) at the first frame where the retargeted hand comes within
   ``near_m`` of the resting object: a retargeted approach that runs into a free-standing box
   pushes it over before any finger closes (the sugar box's index links were 2-20 mm inside it).
   In the window the wrist goes from the retargeted pose to a **stand-off** ``pregrasp_m``
   back from the grasp along the palm normal while the hand opens (to the first quarter of
   ``close_seconds`` before ``k_g``), moves in along that line with the hand open (second
   quarter), and then the fingers close (second half), each by smoothstep. The fingers are
   **timed to touch together**: each reaches the value at which it first touched the object
   at ``touch_fraction`` of the closing, and its squeeze after (a hand that closes one side
   first pushes a light object away from the other). From ``k_g`` on the fingers hold
   their targets and the wrist follows the object reference's **motion** from ``k_g``
   rigidly (``T_ref(k) T_ref(k_g)⁻¹`` applied to the grasp's wrist pose), so the anchor
   carries what the reference lifts. With ``carry_to_reference`` the offset between where the
   object rests and where the reference has it at ``k_g`` (a generated video's drift) is
   carried out over ``carry_seconds``: the wrist ends at ``T_ref(k) T_rest⁻¹ T_grasp``, which
   puts a rigidly held object on its reference. Frames before the window are unchanged.
5. **Lift test** (``search_candidates`` > 0): a kinematic closure is no proof of a grasp (a
   pinch may slip, a box may pivot out). The nominal grasp and ``search_candidates`` perturbed
   ones (the wrist offset along and across the fingers within ``search_offset_m`` and rolled
   about the palm normal within ``search_roll_deg``, a scrambled Sobol sequence) each go
   through steps 2-4 and are replayed in the simulation at the object's nominal pose. With
   ``search_aimed`` a second family joins them: the wrist turned about the palm's centre until
   its palm normal points at the object's axis (the retargeted Inspire palm can face past the
   object: the human's palm is not the robot's; the master chef can's palm stood edge-on to it),
   brought within reach, and the same perturbations of it (counted ``AIM_COST`` more perturbed,
   so the retargeted wrist is kept where it does as well). A grasp
   holds when the object's height stays within ``search_hold_m`` of the reference's from the
   grasp frame on; the least perturbed grasp that holds is kept (the nominal one when it
   holds: the anchor stays as close to the demonstration as physics allows), else the one
   with the smallest height error. Only the height is asked: lateral and rotational tracking
   remain the residual policy's job. A replay is ~0.1 s, so the search costs seconds.
6. **Robustness** (``search_trials`` > 0): holding once at the nominal pose is no proof that a
   grasp holds on a real table. The ``search_shortlist`` candidates with the smallest height
   error (and the lift test's own choice, and the nominal grasp) each run ``search_trials``
   randomized replay trials, the same trials for all (the object's pose and ``control.randomize``
   as in training, from :data:`SEARCH_SEED`, a seed no training or evaluation trial uses), judged
   by the paper's success criteria. The most successful grasp is kept, ties to the lift test's
   own choice, then to holding, then to the least perturbed; when none succeeds the lift test
   decides.
   With the instruction's part on the task (``GraspTask.part``) every replay also
   counts the fingertips' contacts on it: the shortlist takes in the holding grasps with the
   largest share there, and of the grasps within ``search_part_slack`` of the best success the
   one with the largest share in its trials is kept ("by its rim" kept a grasp whose thumb held
   the cup's wall 2 cm under the rim). On the parsed banana the lift test's choice succeeds in
   13 of 16 such trials and the kept grasp in 16; over evaluate's 200 trials its replay went
   from 72 % to 100 %.
7. **Pinches of the part** (``search_pinch``): for a pinch strategy with a part ("pick up the
   mug by its handle": no wrist of the retargeted or the aimed family brings the fingers to the
   handle), thumb-index pinches aimed at the part join the search as their own candidates
   (:meth:`_Closer.pinches`): at
   ``search_pinch_points`` points of the part's surface (farthest point sampling), the thumb
   fully opposed and the other fingers curled, the tips' pinch midpoint put
   :data:`PINCH_DEPTH_M` inside the surface, the hand reaching in against the surface normal
   (tilted by :data:`PINCH_TILTS_DEG`), the pinch axis along :data:`PINCH_AXES` tangent
   directions; each comes in with the most open shape that clears the object and the table and
   closes the thumb and index until they touch. They go through the lift test like every other
   candidate (counted least preferred), and the ``search_shortlist`` / 2 with the smallest
   height error join the robustness trials whether they held or not (on the mug's handle none of
   the three held at the nominal pose, and none had been tried).
   Where no such pinch clears the table with the wrist held (the 18 mm marker lying on it: the
   opened fingers reach below the closed tips, and the pads that touch it are at the table), the
   pinches blocked only by the table are planned again as **descending pinches**: the thumb and
   index may reach :data:`PINCH_TABLE_PRESS_M` into the table where they touch the object (they
   slide on it), the rest of the hand clears it by ``table_clearance``, and the wrist comes in
   higher and descends as the fingers close (at most ``pinch_descent_m``; :meth:`_Closer.plan_pinch`).

``control.anchor.closure=false`` gives the paper's anchor, the retargeted trajectory itself.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from gen2real.config.schema import AnchorConfig
from gen2real.control.env import wrist_coordinates


@dataclass(frozen=True)
class ClosureReport:
    """What closure did, for the manifest."""

    grasp_step: int
    approach_m: float  # how far the grasp's wrist is from the retargeted one (search, raise, approach)
    palm_distance_m: float  # palm to object at the grasp, after the approach
    targets: dict[str, float]  # closing actuator -> target (rad)
    contact: dict[str, bool]  # closing actuator -> its links reached the object
    search: dict | None = None  # the lift test's candidates and choice, when it ran
    window_step: int | None = None  # the closing window's first frame
    touch: dict[str, float] | None = None  # closing actuator -> its value at first contact (rad)

    def as_dict(self) -> dict:
        out = {"grasp_step": self.grasp_step, "approach_mm": round(self.approach_m * 1e3, 2),
               "palm_distance_mm": round(self.palm_distance_m * 1e3, 2),
               "targets_rad": {k: round(v, 4) for k, v in self.targets.items()}, "contact": self.contact}  # fmt: skip
        if self.window_step is not None:
            out["window_step"] = self.window_step
        if self.touch is not None:
            out["touch_rad"] = {k: round(v, 4) for k, v in self.touch.items()}
        if self.search is not None:
            out["search"] = self.search
        return out


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


class _Geometry:
    """Kinematic distance queries between the posed hand and the object / table."""

    def __init__(self, env):
        self.env, self.m, self.d = env, env.model, mujoco.MjData(env.model)
        m, gm = self.m, env.gm
        robot_bodies = {b for b in range(m.nbody) if m.body(b).name.startswith("robot_")}
        collides = m.geom_contype | m.geom_conaffinity
        self.hand = [g for g in range(m.ngeom) if m.geom_bodyid[g] in robot_bodies and collides[g]]
        # the object's collision parts only: its visual mesh is a geom too, and a distance to a
        # mesh geom is to its convex hull (an L-shaped drill's hull holds its grip's gap)
        self.obj = [g for g in sorted(gm.object_geoms) if collides[g]]
        self.table = [g for g in range(m.ngeom) if m.geom_bodyid[g] not in robot_bodies and g not in gm.object_geoms
                      and collides[g]]  # fmt: skip
        robot = env.task.robot
        jbody = {j: int(m.joint("robot_" + j).bodyid[0]) for j in robot.joints}

        def subtree(root):
            out = set()
            for b in robot_bodies:
                x = b
                while x > 0:
                    if x == root:
                        out.add(b)
                        break
                    x = int(m.body_parentid[x])
            return out

        moved = set().union(*(subtree(jbody[j]) for j in robot.joints))
        self.palm = [g for g in self.hand if m.geom_bodyid[g] not in moved]
        self._hand_set, self._obj_set = set(self.hand), set(self.obj)
        self.finger = {a: [g for g in self.hand if m.geom_bodyid[g] in subtree(jbody[j])]
                       for a, j in robot.actuators.items()}  # fmt: skip

    def pose(self, T_wrist, joints, T_obj) -> None:
        d, gm = self.d, self.env.gm
        d.qpos[gm.wrist_qpos] = wrist_coordinates(gm.base_R, T_wrist[None])[0]
        d.qpos[gm.hand_qpos] = joints
        q = gm.object_qpos
        d.qpos[q : q + 3] = T_obj[:3, 3]
        d.qpos[q + 3 : q + 7] = Rotation.from_matrix(T_obj[:3, :3]).as_quat(scalar_first=True)
        mujoco.mj_kinematics(self.m, d)

    def penetration(self, T_wrist, joints, T_obj) -> float:
        """m, the deepest overlap of the posed hand with the object (0: none), from the
        simulator's own collision pass (broad phase first: cheap enough for every frame of a path)."""
        self.pose(T_wrist, joints, T_obj)
        m, d = self.m, self.d
        mujoco.mj_collision(m, d)
        hand, obj = self._hand_set, self._obj_set
        deepest = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            if (c.geom1 in hand and c.geom2 in obj) or (c.geom2 in hand and c.geom1 in obj):
                deepest = max(deepest, -float(c.dist))
        return deepest

    def touch_point(self, geoms, others) -> np.ndarray:
        """(3,) the point of ``others`` nearest to ``geoms`` (world; where they touch or would)."""
        best, point = np.inf, np.zeros(3)
        fromto = np.zeros(6)
        for g in geoms:
            for o in others:
                dist = mujoco.mj_geomDistance(self.m, self.d, g, o, 0.2, fromto)
                if dist < best:
                    best, point = dist, fromto[3:].copy()
        return point

    def distance(self, geoms, others) -> float:
        """Smallest signed distance (m) between two geom sets (capped at 0.2 m)."""
        return min((mujoco.mj_geomDistance(self.m, self.d, g, o, 0.2, None) for g in geoms for o in others),
                   default=0.2)  # fmt: skip


@dataclass(frozen=True)
class _Grasp:
    """One planned grasp: the wrist pose at the grasp frame and the hand's closed targets."""

    T_wrist: np.ndarray  # (4, 4) after raise and approach
    target: np.ndarray  # actuated targets
    touched: dict[str, bool]
    palm_distance: float
    reach: np.ndarray  # actuated values at each closing finger's first contact (its target where it touched none)
    T_pre: np.ndarray  # (4, 4) the stand-off: the grasp's wrist backed off along its palm normal
    shape: np.ndarray | None = None  # actuated values it comes in with (None: open, the thumb at its opposition)
    #: m, the wrist's height above ``T_wrist`` at :data:`DESCENT_SAMPLES` even steps of the closing from
    #: ``shape`` to ``reach`` (non-increasing, 0 at the touch); None: the wrist stays at ``T_wrist``
    descent: np.ndarray | None = None

    def wrist(self, s: float) -> np.ndarray:
        """The wrist ``s`` of the way from the opened shape to the touch (``T_wrist`` but for a descent)."""
        T = self.T_wrist.copy()
        if self.descent is not None:
            T[2, 3] += float(np.interp(s, np.linspace(0.0, 1.0, len(self.descent)), self.descent))
        return T


#: what the aimed family's grasps count as perturbation, beside the offsets' and roll's share (a
#: grasp of the retargeted wrist is preferred where it does as well)
AIM_COST = 1.5

#: m, where the aimed palm is put before its approach sweep
AIM_STANDOFF_M = 0.02

#: m, how far inside the part's surface a pinch's fingertip midpoint is put (half a handle's
#: thickness: the pads close on the surface around it)
PINCH_DEPTH_M = 0.005
#: m, the least gap between the thumb and index tips (their sites) the pinch's opened shape leaves
PINCH_MIN_GAP_M = 0.025
#: directions in the part's tangent plane a pinch's thumb-to-index axis is tried along
PINCH_AXES = 6
#: deg, the hand's tilts about the pinch axis tried, from reaching straight in against the normal
PINCH_TILTS_DEG = (0.0, 30.0, -30.0)
#: m, how far a descending pinch's thumb and index may reach into the table where they touch the
#: object (the pads of a pinch of an 18 mm marker lying on it are at the table: they slide on it)
PINCH_TABLE_PRESS_M = 0.003
#: steps of a descending pinch's closing (from its opened shape to the touch) its wrist height is planned at
DESCENT_SAMPLES = 11


class _Closer:
    """Plans the approach and closure (steps 2 and 3 of the module docstring) for a grasp
    wrist pose, against the object at rest."""

    def __init__(self, env, geo: _Geometry, a_ref: np.ndarray, robot, cfg: AnchorConfig, T_o: np.ndarray):
        self.env, self.geo, self.cfg, self.T_o, self.robot = env, geo, cfg, T_o, robot
        act_names = list(robot.actuators)
        self.closing = list(robot.closing_actuators or act_names)
        self.idx = {a: act_names.index(a) for a in act_names}
        kin = robot.build()  # its actuated range keeps every coupled follower within its limits
        self.lo, self.hi = kin.lower.numpy(), kin.upper.numpy()
        self.full = robot.full_joints
        self.a_open = a_ref.copy()  # the hand opened: closing actuators at their lower bounds
        for a in self.closing:
            self.a_open[self.idx[a]] = self.lo[self.idx[a]]
        self.a_shut = self.a_open.copy()
        for a in self.closing:
            self.a_shut[self.idx[a]] = self.hi[self.idx[a]]
        opp = robot.opposition_actuator
        thumb = [a for a in self.closing if opp is not None and set(geo.finger[a]) <= set(geo.finger[opp])]
        others = [a for a in self.closing if a not in thumb]
        #: the pinch's fingers: the thumb's closing actuators and the first other finger's (the index)
        self.pinch_fingers = thumb + others[:1] if thumb and others else []

    def axes(self, T_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(u, f)``: the palm normal (where the fingertips go when the hand closes, less its
        component along the open fingers) and the open fingers' direction, in the world."""
        geo, sites = self.geo, self.env.gm.tip_sites
        geo.pose(T_w, self.full(self.a_shut), self.T_o)
        tips_shut = geo.d.site_xpos[sites].copy()
        geo.pose(T_w, self.full(self.a_open), self.T_o)
        tips_open = geo.d.site_xpos[sites].copy()
        f = (tips_open - T_w[:3, 3]).mean(0)
        f = f / max(np.linalg.norm(f), 1e-9)
        u = (tips_shut - tips_open).mean(0)
        u = u - (u @ f) * f
        return u / max(np.linalg.norm(u), 1e-9), f

    def aimed(self, T_w: np.ndarray) -> np.ndarray:
        """``T_w`` turned about the palm's centre until its palm normal points at the object: at
        its vertical axis (through its parts' mean, at the palm's height within the object's),
        or its centre when the palm faces down. A retargeted wrist can face past the object (the
        human hand's palm is not the Inspire's), and then its fingers close on air."""
        geo = self.geo
        u, _ = self.axes(T_w)
        geo.pose(T_w, self.full(self.a_open), self.T_o)
        p = geo.d.geom_xpos[geo.palm].mean(0)
        c = geo.d.geom_xpos[geo.obj]
        t = c.mean(0)
        if u[2] > -0.7:  # from the side: aim level at its axis
            t[2] = np.clip(p[2], c[:, 2].min(), c[:, 2].max())
        d = t - p
        if np.linalg.norm(d) < 1e-6:
            return T_w.copy()
        R = Rotation.align_vectors([d / np.linalg.norm(d)], [u])[0].as_matrix()
        out = T_w.copy()
        out[:3, :3] = R @ T_w[:3, :3]
        out[:3, 3] = R @ (T_w[:3, 3] - p) + p
        # and brought in along it to within reach of the approach (a palm turned about its centre
        # can stand a hand's length off the object)
        u, _ = self.axes(out)
        geo.pose(out, self.full(self.a_open), self.T_o)
        out[:3, 3] += max(0.0, geo.distance(geo.palm, geo.obj) - AIM_STANDOFF_M) * u
        return out

    def pinch_shape(self, closed: float) -> np.ndarray:
        """The pinch's actuated shape ``closed`` of the way from open to the pinch: the thumb fully
        opposed, the fingers other than the pinch's curled out of the way, the thumb and index at
        ``closed`` of their values where their tips come nearest (searched once on a grid)."""
        if not hasattr(self, "_pinch"):
            a = self.a_shut.copy()
            opp = self.robot.opposition_actuator
            a[self.idx[opp]] = self.hi[self.idx[opp]]
            best = (np.inf, None)
            grids = [np.linspace(self.lo[self.idx[f]], self.hi[self.idx[f]], 9) for f in self.pinch_fingers]
            for vals in np.stack(np.meshgrid(*grids, indexing="ij"), -1).reshape(-1, len(grids)):
                for f, v in zip(self.pinch_fingers, vals, strict=True):
                    a[self.idx[f]] = v
                th, ix = self._tips(np.eye(4), a)
                gap = float(np.linalg.norm(th - ix))
                if gap < best[0]:
                    best = (gap, a.copy())
            self._pinch = best[1]
        out = self._pinch.copy()
        for f in self.pinch_fingers:
            i = self.idx[f]
            out[i] = self.a_open[i] + closed * (self._pinch[i] - self.a_open[i])
        return out

    def _tips(self, T_w: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.geo.pose(T_w, self.full(a), self.T_o)
        sites = self.env.gm.tip_sites
        return self.geo.d.site_xpos[sites[0]].copy(), self.geo.d.site_xpos[sites[1]].copy()

    def pinches(self, points: np.ndarray, normals: np.ndarray, n: int, part) -> list[_Grasp]:
        """Thumb-index pinches of a part, its surface samples ``points`` (world, with outward
        ``normals``): at ``n`` of them (farthest point sampling), for each of :data:`PINCH_AXES`
        thumb-to-index directions in the tangent plane and each tilt of :data:`PINCH_TILTS_DEG`,
        the wrist that puts the pinched tips' midpoint :data:`PINCH_DEPTH_M` inside the surface
        with the hand reaching in against the normal (tilted about the pinch axis), and the most
        open of the pinch's shapes (in tenths) whose tips stand :data:`PINCH_MIN_GAP_M` apart
        clear of the object and the table; kept when closing it touches the object with both
        fingers, each inside ``part`` (the object-frame region: a pinch of a handle's top can put
        its index on the mug's rim). Returns each one's planned grasp (:meth:`plan_pinch`), most
        open first."""
        from gen2real.geometry.sampling import farthest_point_indices

        geo, cfg = self.geo, self.cfg
        if not self.pinch_fingers or not len(points):
            return []
        k = farthest_point_indices(points, n)

        def on_part(T, grasp) -> bool:
            geo.pose(T, self.full(grasp.reach), self.T_o)
            touch = np.array([geo.touch_point(geo.finger[f], geo.obj) for f in self.pinch_fingers])
            return bool(part.contains((touch - self.T_o[:3, 3]) @ self.T_o[:3, :3]).all())

        closed = self.pinch_shape(1.0)
        th, ix = self._tips(np.eye(4), closed)
        e_h = (ix - th) / max(np.linalg.norm(ix - th), 1e-9)  # wrist frame (posed at the identity)
        reach = 0.5 * (th + ix)
        reach = reach - (reach @ e_h) * e_h  # the way the hand reaches to its pinch, across the pinch axis
        reach /= max(np.linalg.norm(reach), 1e-9)
        out, blocked = [], []
        for p, n in zip(points[k], normals[k], strict=True):
            t1 = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
            t1 /= np.linalg.norm(t1)
            t2 = np.cross(n, t1)
            mid = p - PINCH_DEPTH_M * n
            for j, tilt in itertools.product(range(PINCH_AXES), PINCH_TILTS_DEG):
                ang = np.pi * j / PINCH_AXES
                e_w = np.cos(ang) * t1 + np.sin(ang) * t2
                R = Rotation.align_vectors([e_w, -n], [e_h, reach], weights=[np.inf, 1.0])[0]
                R = (Rotation.from_rotvec(np.radians(tilt) * e_w) * R).as_matrix()
                T = np.eye(4)
                T[:3, :3] = R
                T[:3, 3] = mid - R @ (0.5 * (th + ix))
                for _ in range(3):  # the posed tips' midpoint onto ``mid``
                    a, b = self._tips(T, closed)
                    T[:3, 3] += mid - 0.5 * (a + b)
                low = None  # the most open shape clear of the object, if only the table is in its way
                for closed_by in np.linspace(0.0, 0.7, 8):  # the most open shape that is clear
                    shape = self.pinch_shape(closed_by)
                    a, b = self._tips(T, shape)
                    if np.linalg.norm(a - b) < PINCH_MIN_GAP_M:
                        break
                    if geo.distance(geo.hand, geo.obj) > 0:
                        if geo.distance(geo.hand, geo.table) > cfg.table_clearance:
                            grasp = self.plan_pinch(T, shape, n)
                            if all(grasp.touched.values()) and on_part(T, grasp):
                                out.append(((closed_by, 0.0), grasp))
                            low = None
                            break
                        if low is None:
                            low = (closed_by, T.copy(), shape, n)
                if low is not None:
                    blocked.append(low)
        if not out and cfg.pinch_descent_m > 0.0:  # none with the wrist held: the wrist descends as they close
            for closed_by, T, shape, n in blocked:
                grasp = self.plan_pinch(T, shape, n, descend=True)
                if grasp is not None and all(grasp.touched.values()) and on_part(T, grasp):
                    out.append(((closed_by, float(grasp.descent[0])), grasp))
        out.sort(key=lambda c: c[0])
        return [grasp for _, grasp in out]

    def plan_pinch(self, T_w: np.ndarray, shape: np.ndarray, away: np.ndarray, descend: bool = False) -> _Grasp | None:
        """The pinch at ``T_w`` from its opened ``shape``: the thumb and index closed until they
        touch (:meth:`_close`), the other fingers as curled; the stand-off ``pregrasp_m`` along ``away``.
        ``descend``: the opened shape reaches into the table at ``T_w`` (a lying marker's pinch: the
        open fingers point down past the tips' closed height), so the wrist comes in higher and
        descends as they close: at each of :data:`DESCENT_SAMPLES` steps from ``shape`` to the touch,
        as high as the highest the hand needs from there on to clear the table by
        ``table_clearance``, the thumb and index to reach at most :data:`PINCH_TABLE_PRESS_M` into
        it (it only goes down), 0 at the touch; None where the touching pose is deeper in the
        table, the start is more than ``pinch_descent_m`` up, or a raised pose enters the object."""
        geo, cfg = self.geo, self.cfg
        target, touched, reach = self._close(T_w, shape, self.pinch_fingers, table=not descend)
        descent = None
        if descend:
            pinching = {g for f in self.pinch_fingers for g in geo.finger[f]}
            rest = [g for g in geo.hand if g not in pinching]
            need = []
            for s in np.linspace(0.0, 1.0, DESCENT_SAMPLES):
                geo.pose(T_w, self.full(shape + s * (reach - shape)), self.T_o)
                need.append(max(0.0, cfg.table_clearance - geo.distance(rest, geo.table),
                                -PINCH_TABLE_PRESS_M - geo.distance(sorted(pinching), geo.table)))  # fmt: skip
            descent = np.maximum.accumulate(np.asarray(need)[::-1])[::-1]
            if descent[-1] > 0.0 or descent[0] > cfg.pinch_descent_m:
                return None
            grasp = _Grasp(T_w, target, touched, 0.0, reach, T_w, shape, descent)
            for s in np.linspace(0.0, 1.0, DESCENT_SAMPLES)[:-1]:
                geo.pose(grasp.wrist(s), self.full(shape + s * (reach - shape)), self.T_o)
                if geo.distance(geo.hand, geo.obj) < -cfg.contact_tolerance:
                    return None
        geo.pose(T_w, self.full(shape), self.T_o)
        palm_d = geo.distance(geo.palm, geo.obj)
        T_pre = T_w.copy()
        T_pre[2, 3] += 0.0 if descent is None else descent[0]
        T_pre[:3, 3] += self.cfg.pregrasp_m * np.asarray(away)
        return _Grasp(T_w.copy(), target, touched, float(palm_d), reach, T_pre, shape, descent)

    def plan(self, T_w0: np.ndarray) -> _Grasp:
        geo, cfg, full, T_o = self.geo, self.cfg, self.full, self.T_o
        a_open = self.a_open
        T_w = T_w0.copy()
        u, _ = self.axes(T_w)
        # a retargeted wrist can sit in the table: lift the open hand clear of it first
        geo.pose(T_w, full(a_open), T_o)
        T_w[2, 3] += max(0.0, cfg.table_clearance - geo.distance(geo.hand, geo.table))
        geo.pose(T_w, full(a_open), T_o)
        palm_d = geo.distance(geo.palm, geo.obj)

        def clear(s):
            T = T_w.copy()
            T[:3, 3] += s * u
            geo.pose(T, full(a_open), T_o)
            return geo.distance(geo.palm, geo.obj), geo.distance(geo.hand, geo.obj), geo.distance(geo.hand, geo.table)

        step = cfg.sweep_step_m

        def back_off(done) -> float:
            """The first offset back along the palm normal (at most ``approach_max``) where ``done(clear(s))``."""
            s = 0.0
            for s in np.arange(-step, -cfg.approach_max - 1e-9, -step):
                if done(clear(s)):
                    break
            return float(s)

        s_best = 0.0
        if clear(0.0)[1] < 0.0:  # the open hand starts inside the object (a perturbed grasp): back off first
            T_w[:3, 3] += back_off(lambda c: c[1] >= 0.0) * u
            geo.pose(T_w, full(a_open), T_o)
            palm_d = geo.distance(geo.palm, geo.obj)
        if palm_d > cfg.palm_margin:  # forward while nothing touches and the palm is short of its margin
            last = palm_d
            for s in np.arange(step, cfg.approach_max + 1e-9, step):
                dp, dh, dt = clear(s)
                if dp < cfg.palm_margin or dh < 0.0 or dt < 0.0 or dp > last:  # touching, or not facing it
                    break
                s_best, last = float(s), dp
        else:  # the palm is in or at the object: back off until it clears its margin
            s_best = back_off(lambda c: c[0] >= cfg.palm_margin)
        T_w[:3, 3] += s_best * u
        geo.pose(T_w, full(a_open), T_o)
        palm_after = geo.distance(geo.palm, geo.obj)
        target, touched, reach = self._close(T_w, a_open, self.closing)
        opp = self.robot.opposition_actuator
        if opp is not None:  # a thumb that misses at the retargeted opposition: search the opposition
            thumb = [a for a in self.closing if set(geo.finger[a]) <= set(geo.finger[opp])]
            if thumb and not all(touched[a] for a in thumb):
                i = self.idx[opp]
                cands = np.linspace(self.lo[i], self.hi[i], cfg.opposition_candidates)
                for v in cands[np.argsort(np.abs(cands - a_open[i]))]:
                    base = target.copy()
                    base[i] = v
                    for a in thumb:
                        base[self.idx[a]] = a_open[self.idx[a]]
                    geo.pose(T_w, full(base), T_o)
                    if geo.distance(geo.finger[opp], geo.obj) < 0.0 or geo.distance(geo.finger[opp], geo.table) < 0.0:
                        continue
                    t2, h2, r2 = self._close(T_w, base, thumb)
                    if all(h2.values()):
                        target, touched = t2, {**touched, **h2}
                        for a in thumb:
                            reach[self.idx[a]] = r2[self.idx[a]]
                        reach[i] = v
                        break
        T_pre = T_w.copy()
        T_pre[:3, 3] -= cfg.pregrasp_m * self.axes(T_w)[0]
        return _Grasp(T_w, target, touched, float(palm_after), reach, T_pre)

    def _close(self, T_w, base, names, table: bool = True):
        """Each of ``names`` swept from ``base`` until its links touch the object, plus the squeeze:
        ``(targets, touched, values at first contact)``; with ``table`` a finger that meets the
        table first stops there (a descending pinch's wrist is above ``T_w`` until the touch)."""
        geo, cfg = self.geo, self.cfg
        out, hits = base.copy(), {}
        reach = base.copy()
        for a in names:
            i = self.idx[a]
            v, hit = base[i], False
            trial = base.copy()
            while v < self.hi[i]:
                v = min(v + cfg.sweep_step_rad, self.hi[i])
                trial[i] = v
                geo.pose(T_w, self.full(trial), self.T_o)
                if table and geo.distance(geo.finger[a], geo.table) < 0.0:
                    v -= cfg.sweep_step_rad
                    break
                if geo.distance(geo.finger[a], geo.obj) < cfg.contact_tolerance:
                    hit = True
                    break
            out[i] = min(v + cfg.squeeze, self.hi[i]) if hit else max(v, base[i])
            reach[i] = v if hit else out[i]
            hits[a] = hit
        return out, hits, reach


def _blend(T: np.ndarray, s: float) -> np.ndarray:
    """The rigid transform ``s`` of the way from the identity to ``T`` (slerp, linear)."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(s * Rotation.from_matrix(T[:3, :3]).as_rotvec()).as_matrix()
    out[:3, 3] = s * T[:3, 3]
    return out


def _window(ref, k_s: int, k_g: int, cfg: AnchorConfig) -> tuple[int, int]:
    """The closing window's phase boundaries ``(k_a, k_m)`` in ``[k_s, k_g]``: to the stand-off
    until ``k_a``, in to the grasp until ``k_m``, the fingers close until ``k_g``."""
    n = k_g - k_s
    n_c = min(max(1, round(0.5 * cfg.close_seconds / ref.dt)), max(n - 2, 1))
    n_b = min(max(1, round(0.25 * cfg.close_seconds / ref.dt)), max(n - n_c - 1, 0))
    return k_g - n_c - n_b, k_g - n_c


#: m, the bows tried for the path to the stand-off, smallest first, until no frame of it overlaps
#: the object by more than ``TRANSIT_TOLERANCE_M`` (the retargeted path into a box cut through it)
TRANSIT_BUMPS_M = (0.02, 0.04, 0.06, 0.08)
TRANSIT_TOLERANCE_M = 0.001


def _trajectory(ref, grasp: _Grasp, a_pre, k_s: int, k_g: int, T_o: np.ndarray, cfg: AnchorConfig, full,
                geo: _Geometry | None = None):  # fmt: skip
    """Step 4: the anchor around and after the grasp frame (the module docstring); with ``geo``
    the path to the stand-off bows away from the object until the hand stays out of it."""
    act = ref.actuated.copy()
    Tw = ref.T_world_wrist.copy()
    k_a, k_m = _window(ref, k_s, k_g, cfg)
    T_in = grasp.wrist(0.0)  # where the fingers start closing (above the grasp for a descending pinch)
    L_in = np.linalg.inv(grasp.T_pre) @ T_in  # the stand-off to it
    away = grasp.T_pre[:3, 3] - T_in[:3, 3]
    away = away / max(np.linalg.norm(away), 1e-9)  # from the object, along the grasp's palm normal

    def transit(bump):
        """The frames to the stand-off, the hand opening, bowed ``bump`` m away from the object."""
        for k in range(k_s, k_a + 1):
            x = (k - k_s) / max(k_a - k_s, 1)
            s1 = float(_smoothstep(np.array(x)))
            Tw[k] = ref.T_world_wrist[k] @ _blend(np.linalg.inv(ref.T_world_wrist[k]) @ grasp.T_pre, s1)
            Tw[k][:3, 3] += bump * np.sin(np.pi * x) * away
            act[k] = (1.0 - s1) * ref.actuated[k] + s1 * a_pre

    def clear():
        return all(geo.penetration(Tw[k], full(act[k]), T_o) < TRANSIT_TOLERANCE_M for k in range(k_s + 1, k_a))

    transit(0.0)
    if geo is not None and not clear():  # the least bow whose path keeps the hand out of the object, if any does
        for bump in TRANSIT_BUMPS_M:
            transit(bump)
            if clear():
                break
        else:
            transit(0.0)
    for k in range(k_a + 1, k_m + 1):  # in along the palm normal, open
        Tw[k] = grasp.T_pre @ _blend(L_in, float(_smoothstep(np.array((k - k_a) / max(k_m - k_a, 1)))))
        act[k] = a_pre
    f = cfg.touch_fraction
    for k in range(k_m + 1, k_g + 1):  # every finger reaches its first contact at f, then squeezes
        s2 = float(_smoothstep(np.array((k - k_m) / max(k_g - k_m, 1))))
        Tw[k] = grasp.wrist(min(s2 / f, 1.0))
        act[k] = (a_pre + (grasp.reach - a_pre) * min(s2 / f, 1.0)
                  + (grasp.target - grasp.reach) * max(0.0, (s2 - f) / (1.0 - f)))  # fmt: skip
    R_g = ref.T_world_object[k_g]
    hold = np.linalg.inv(R_g) @ Tw[k_g]  # the wrist in the reference's object frame at the grasp
    C = np.linalg.inv(T_o) @ R_g  # carries the object from where it rests onto the reference
    n_c = max(1, round(cfg.carry_seconds / ref.dt))
    for k in range(k_g, ref.steps):
        w = float(_smoothstep(np.array((k - k_g) / n_c))) if cfg.carry_to_reference else 0.0
        Tw[k] = ref.T_world_object[k] @ _blend(C, w) @ hold
    act[k_g:] = grasp.target
    return replace(ref, T_world_wrist=Tw, actuated=act, joints=full(act), tips=None, links=None)


def _window_start(geo: _Geometry, ref, k_g: int, T_o: np.ndarray, cfg: AnchorConfig) -> int:
    """The closing window's first frame: ``close_seconds`` before the grasp frame, or earlier
    (at most ``window_max_seconds``) where the retargeted hand first comes within ``near_m`` of
    the resting object (its approach there would push a free-standing object)."""
    k_late = max(0, k_g - max(4, round(cfg.close_seconds / ref.dt)))
    k_early = max(0, k_g - max(4, round(cfg.window_max_seconds / ref.dt)))
    for k in range(k_early, k_late):
        geo.pose(ref.T_world_wrist[k], ref.joints[k], T_o)
        if geo.distance(geo.hand, geo.obj) < cfg.near_m:
            return k
    return k_late


def _lift_error(sim, ref) -> tuple[np.ndarray, float]:
    """Replay ``ref`` in ``sim`` (the trial at the nominal pose): the object's height error to the
    reference at every step (m), and the share of the fingertips' contacts on the task's part
    (nan without a part, or without contacts)."""
    sim.reference = sim._with_kinematics(ref)
    sim.reset(options={"motion": (0.0, 0.0, 0.0)})
    zero = np.zeros(sim.action_space.shape)
    q = sim.gm.object_qpos + 2
    err = []
    for k in range(1, ref.steps):
        _, _, term, trunc, info = sim.step(zero)
        if info.get("diverged"):
            err.append(np.inf)
            break
        err.append(abs(float(sim.data.qpos[q]) - float(sim._ep.T_world_object[k, 2, 3])))
        if term or trunc:
            break
    touched, on = sim._contacts
    return np.asarray(err), (on / touched if sim.part is not None and touched else float("nan"))


#: the first seed of the robustness trials (never a training seed, which counts up from the run's
#: seed, nor an evaluation one, ``seed + evaluate.seed_offset`` on)
SEARCH_SEED = 7_000_003


def close_grasp(env, reference, robot, cfg: AnchorConfig, T_world_object0: np.ndarray, sim=None, trials=None):
    """The anchor with grasp closure (see the module docstring); ``env`` supplies the model,
    ``T_world_object0`` is where the object rests (where it is until the hand lifts it; the
    reference of a generated video drifts from it by a centimetre or more). ``sim``, a replay
    :class:`~gen2real.control.env.GraspEnv` of the same task that does not stop on failure,
    runs the lift test of the grasp search (``cfg.search_candidates`` > 0 needs it); ``trials``,
    a replay env of the task in the randomized world of training, runs its robustness trials
    (``cfg.search_trials`` > 0 needs it).
    Returns the new reference and a :class:`ClosureReport` (``None`` if the object reference
    never lifts, when the anchor is returned unchanged)."""
    ref = reference
    z = ref.T_world_object[:, 2, 3] - ref.T_world_object[0, 2, 3]
    if not (z > cfg.lift_threshold).any():
        return ref, None
    k_lift = int(np.argmax(z > cfg.lift_threshold))
    k_g = max(0, k_lift - round(cfg.grasp_lead_seconds / ref.dt))
    T_o = np.asarray(T_world_object0, dtype=np.float64)
    geo = _Geometry(env)
    k_s = _window_start(geo, ref, k_g, T_o, cfg)
    closer = _Closer(env, geo, ref.actuated[k_g], robot, cfg, T_o)
    T_w0 = ref.T_world_wrist[k_g]

    searching = cfg.search_candidates > 0
    axes0 = closer.axes(T_w0) if searching else None  # the frame every perturbation is in
    T_wa = closer.aimed(T_w0) if searching and cfg.search_aimed else None
    if T_wa is not None and np.degrees(Rotation.from_matrix(T_wa[:3, :3] @ T_w0[:3, :3].T).magnitude()) < 5.0:
        T_wa = None  # it already faces the object
    bases = [(T_w0, axes0)] + ([(T_wa, closer.axes(T_wa))] if T_wa is not None else [])
    pinch_grasps: list[_Grasp] = []

    def build(perturbation):
        """A grasp from the 4-vector (along, across, roll, family): family 1 is the aimed wrist;
        a family past the perturbed ones is one pinch of the part (unperturbed)."""
        p = np.zeros(4)
        p[: len(perturbation)] = perturbation
        f = int(p[3])
        if f >= len(bases):
            grasp = pinch_grasps[f - len(bases)]
            return grasp, _trajectory(ref, grasp, grasp.shape, k_s, k_g, T_o, cfg, closer.full, geo)
        T_base, axes = bases[f]
        grasp = closer.plan(_perturbed(axes, T_base, p[:3], cfg))
        a_pre = closer.a_open.copy()  # open, the thumb at the grasp's opposition
        keep = [i for a, i in closer.idx.items() if a not in closer.closing]
        a_pre[keep] = grasp.target[keep]
        return grasp, _trajectory(ref, grasp, a_pre, k_s, k_g, T_o, cfg, closer.full, geo)

    def pinches():
        """The part's pinches, each its own family of one unperturbed grasp (step 7)."""
        pinch_grasps.extend(closer.pinches(*_part_surface(env, T_o), cfg.search_pinch_points, env.task.part))
        return [(p, *build(p)) for p in (np.array([0.0, 0.0, 0.0, len(bases) + j]) for j in range(len(pinch_grasps)))]

    grasp, out = build(np.zeros(3))
    search = None
    if cfg.search_candidates > 0:
        if sim is None:
            raise ValueError("the grasp search (control.anchor.search_candidates > 0) needs a replay env")
        if cfg.search_trials > 0 and trials is None:
            raise ValueError("the grasp search's robustness trials (control.anchor.search_trials > 0) need a "
                             "randomized replay env")  # fmt: skip
        pinching = cfg.search_pinch and env.task.part is not None and env.task.grasp_type == "pinch"
        out, grasp, search = _search(sim, build, grasp, out, k_g, cfg, trials, families=len(bases),
                                     more=pinches if pinching else None)  # fmt: skip
    names = list(robot.actuators)
    report = ClosureReport(k_g, float(np.linalg.norm(grasp.T_wrist[:3, 3] - T_w0[:3, 3])), grasp.palm_distance,
                           {a: float(grasp.target[closer.idx[a]]) for a in names}, grasp.touched,
                           search, k_s, {a: float(grasp.reach[closer.idx[a]]) for a in closer.closing})  # fmt: skip
    return out, report


def _part_surface(env, T_o: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The task's part: the object's surface samples inside it (of 4000, seed 0) and their outward
    normals, in the world at ``T_o``; none without a part."""
    import trimesh

    part = env.task.part
    if part is None:
        return np.zeros((0, 3)), np.zeros((0, 3))
    v, f = env.task.obj.visual
    mesh = trimesh.Trimesh(v, f, process=False)
    pts, face = trimesh.sample.sample_surface(mesh, 4000, seed=0)
    pts, normals = np.asarray(pts), np.asarray(mesh.face_normals[face])
    inside = part.contains(pts)
    return pts[inside] @ T_o[:3, :3].T + T_o[:3, 3], normals[inside] @ T_o[:3, :3].T


def _perturbed(axes, T_w0: np.ndarray, p: np.ndarray, cfg: AnchorConfig) -> np.ndarray:
    """``T_w0`` moved by ``p`` = (along the fingers, across them, roll about the palm normal),
    each in [-1, 1] of ``search_offset_m`` / ``search_roll_deg``."""
    if not np.any(p):
        return T_w0.copy()
    u, f = axes
    w = np.cross(u, f)
    T = T_w0.copy()
    T[:3, 3] += cfg.search_offset_m * (p[0] * f + p[1] * w)
    R = Rotation.from_rotvec(np.radians(cfg.search_roll_deg) * p[2] * u).as_matrix()
    T[:3, :3] = R @ T[:3, :3]
    return T


def _success_rate(env, ref, n: int) -> tuple[float, float]:
    """Replay ``ref`` in ``n`` randomized trials of ``env`` from :data:`SEARCH_SEED`: the
    fraction that meets the success criteria, and the share of all their fingertip contacts on
    the task's part (nan without a part, or without contacts)."""
    from gen2real.control.evaluate import trial_rows

    env.reference = env._with_kinematics(ref)
    rows = trial_rows(env, lambda obs: np.zeros(env.action_space.shape), SEARCH_SEED, n, 0)
    touched = sum(r.get("tip_contacts", 0) for r in rows)
    on = sum(r.get("tip_contacts_on_part", 0) for r in rows)
    return float(np.mean([r["success"] for r in rows])), (on / touched if touched else float("nan"))


def _search(sim, build, grasp, out, k_g: int, cfg: AnchorConfig, trials=None, families: int = 1, more=None):
    """The lift test: the nominal grasp and ``search_candidates`` perturbed ones (a scrambled
    Sobol sequence, seed 0), each replayed; a grasp *holds* when its object's height stays
    within ``search_hold_m`` of the reference's from the grasp frame on. The least perturbed
    grasp that holds is kept (the nominal one if it does), the one with the smallest height
    error if none does. Only the height is asked: the lateral and rotational tracking stays
    the residual policy's job. Then, with ``trials`` (``search_trials`` > 0), the robustness
    trials of the shortlist decide (module docstring, step 6). ``more``: a callable that gives
    further candidates (the part's pinches, step 7), lift-tested with the rest."""
    from scipy.stats import qmc

    n = cfg.search_candidates
    pts = 2.0 * qmc.Sobol(3, scramble=True, seed=0).random(1 << int(np.ceil(np.log2(n))))[:n] - 1.0
    fams = [np.hstack([pts, np.zeros((n, 1))])]  # family 0: perturbations of the retargeted wrist
    for f in range(1, families):  # each other family: its own unperturbed grasp, then the same perturbations
        fams.append(np.vstack([[0.0, 0.0, 0.0, f], np.hstack([pts, np.full((n, 1), f)])]))
    pts = np.concatenate(fams)
    cands = [(np.zeros(4), grasp, out)] + [(p, *build(p)) for p in pts]
    errs, shares = [], []

    def lift_test(new):
        for _, _, r in new:
            e, share = _lift_error(sim, r)
            e = e[max(k_g - 1, 0) :]
            errs.append(float(e.max()) if e.size else np.inf)
            shares.append(share)

    lift_test(cands)
    part = sim.part is not None
    n_pinch = 0
    if more is not None:  # the pinches of the part
        extra = more()
        lift_test(extra)
        cands += extra
        n_pinch = len(extra)
    errs, shares = np.asarray(errs), np.nan_to_num(np.asarray(shares), nan=-1.0)
    size = np.array([np.abs(p[:3]).sum() + AIM_COST * min(p[3], 1.0) + (p[3] >= families) for p, _, _ in cands])
    holds = errs < cfg.search_hold_m
    ok = np.flatnonzero(holds)
    if not ok.size:
        ok = np.flatnonzero(errs == errs.min())
    lift_best = best = int(ok[np.argmin(size[ok])])
    robust = None
    if trials is not None and cfg.search_trials > 0:
        order = np.lexsort((size, errs))  # smallest height error, ties to the least perturbed
        short = [lift_best, 0, *order[: cfg.search_shortlist].tolist()]
        if part:  # and the holding grasps with the most of their contacts on the instruction's part
            on_part = np.lexsort((size, errs, -shares))
            short += [int(i) for i in on_part if holds[i]][: max(1, cfg.search_shortlist // 2)]
        if n_pinch:  # the part's pinches, asked for by the strategy, are tried even where they drop the object
            pinch = np.arange(len(cands) - n_pinch, len(cands))
            first = pinch[np.argsort(errs[pinch], kind="stable")]
            short += [int(i) for i in first[: max(1, cfg.search_shortlist // 2)]]
        short = list(dict.fromkeys(short))
        tried = {i: _success_rate(trials, cands[i][2], cfg.search_trials) for i in short}
        rate = {i: r for i, (r, _) in tried.items()}
        share = {i: (-1.0 if np.isnan(s) else s) for i, (_, s) in tried.items()}
        top = max(rate.values())
        if top > 0.0:  # the most on the part within the slack; then the lift test's choice, holding, least moved
            tied = [i for i in short if rate[i] >= top - (cfg.search_part_slack if part else 0.0)]
            w = 1.0 if part else 0.0  # without a part only success, then the ties, decide
            best = min(tied, key=lambda i: (-w * share[i], -w * rate[i], i != lift_best, not holds[i], size[i],
                                            errs[i]))  # fmt: skip
        robust = {"trials": cfg.search_trials, "shortlist": len(short), "nominal_success": rate[0],
                  "lift_choice": lift_best, "lift_choice_success": rate[lift_best],
                  "chosen_success": rate[best]}  # fmt: skip
        if part:
            for key, i in (("chosen", best), ("lift_choice", lift_best)):  # None: its trials touched nothing
                robust[f"{key}_contact_on_part"] = round(share[i], 4) if share[i] >= 0.0 else None
    p, grasp, out = cands[best]
    info = {"candidates": len(cands), "nominal_height_error_mm": round(float(errs[0]) * 1e3, 2),
            "chosen_height_error_mm": round(float(errs[best]) * 1e3, 2), "chosen": best, "families": families,
            "offset_along_fingers_mm": round(float(p[0]) * cfg.search_offset_m * 1e3, 2),
            "offset_across_fingers_mm": round(float(p[1]) * cfg.search_offset_m * 1e3, 2),
            "roll_deg": round(float(p[2]) * cfg.search_roll_deg, 2), "aimed": bool(p[3] == 1),
            "pinch_candidates": n_pinch, "pinch": bool(p[3] >= families),
            "pinch_descent_mm": 0.0 if grasp.descent is None else round(float(grasp.descent[0]) * 1e3, 2)}  # fmt: skip
    if robust is not None:
        info["robustness"] = robust
    return out, grasp, info
