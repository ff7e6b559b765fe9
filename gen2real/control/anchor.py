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
   ``table_clearance``.
3. **Closure**: each closing actuator (the robot config's ``closing_actuators``, with its
   coupled followers) is swept from open toward its upper limit until one of its
   links comes within ``contact_tolerance`` of the object; its target is that value plus
   ``squeeze`` (the position error that makes the grip force), clipped to the limit. A finger
   that touches the table first stops there; one that never touches closes fully (it wraps).
4. **Trajectory**: over ``close_seconds`` before ``k_g`` the wrist offset ramps in while
   the hand opens (first half), then the fingers close (second half), both by smoothstep; from ``k_g`` on the
   fingers hold their targets and the wrist follows the object reference's **motion** from
   ``k_g`` rigidly (``T_ref(k) T_ref(k_g)⁻¹`` applied to the grasp's wrist pose), so the
   anchor carries what the reference lifts. Frames before the window are the retargeted
   trajectory unchanged.

``control.anchor.closure=false`` gives the paper's anchor, the retargeted trajectory itself.
"""

from __future__ import annotations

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
    approach_m: float
    palm_distance_m: float  # palm to object at the grasp, after the approach
    targets: dict[str, float]  # closing actuator -> target (rad)
    contact: dict[str, bool]  # closing actuator -> its links reached the object

    def as_dict(self) -> dict:
        return {"grasp_step": self.grasp_step, "approach_mm": round(self.approach_m * 1e3, 2),
                "palm_distance_mm": round(self.palm_distance_m * 1e3, 2),
                "targets_rad": {k: round(v, 4) for k, v in self.targets.items()}, "contact": self.contact}  # fmt: skip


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

    def distance(self, geoms, others) -> float:
        """Smallest signed distance (m) between two geom sets (capped at 0.2 m)."""
        return min((mujoco.mj_geomDistance(self.m, self.d, g, o, 0.2, None) for g in geoms for o in others),
                   default=0.2)  # fmt: skip


def close_grasp(env, reference, robot, cfg: AnchorConfig, T_world_object0: np.ndarray):
    """The anchor with grasp closure (see the module docstring); ``env`` supplies the model,
    ``T_world_object0`` is where the object rests (where it is until the hand lifts it; the
    reference of a generated video drifts from it by a centimetre or more).
    Returns the new reference and a :class:`ClosureReport` (``None`` if the object reference
    never lifts, when the anchor is returned unchanged)."""
    ref = reference
    z = ref.T_world_object[:, 2, 3] - ref.T_world_object[0, 2, 3]
    if not (z > cfg.lift_threshold).any():
        return ref, None
    k_lift = int(np.argmax(z > cfg.lift_threshold))
    k_g = max(0, k_lift - round(cfg.grasp_lead_seconds / ref.dt))
    n_win = max(2, round(cfg.close_seconds / ref.dt))
    k_s = max(0, k_g - n_win)
    geo = _Geometry(env)
    act_names = list(robot.actuators)
    closing = list(robot.closing_actuators or act_names)
    idx = {a: act_names.index(a) for a in act_names}
    kin = robot.build()  # its actuated range keeps every coupled follower within its limits
    kin_lo, kin_hi = kin.lower.numpy(), kin.upper.numpy()
    full = robot.full_joints

    a_open = ref.actuated[k_g].copy()  # the hand opened: closing actuators at their lower bounds
    for a in closing:
        a_open[idx[a]] = kin_lo[idx[a]]
    a_shut = a_open.copy()
    for a in closing:
        a_shut[idx[a]] = kin_hi[idx[a]]
    T_w = ref.T_world_wrist[k_g].copy()
    T_o = np.asarray(T_world_object0, dtype=np.float64)
    # 2. approach (or back off) along the palm normal: where the fingertips go when the hand closes
    geo.pose(T_w, full(a_shut), T_o)
    tips_shut = geo.d.site_xpos[env.gm.tip_sites].copy()
    geo.pose(T_w, full(a_open), T_o)
    tips_open = geo.d.site_xpos[env.gm.tip_sites].copy()
    f = (tips_open - T_w[:3, 3]).mean(0)  # along the open fingers
    f = f / max(np.linalg.norm(f), 1e-9)
    u = (tips_shut - tips_open).mean(0)
    u = u - (u @ f) * f  # the closing motion across the fingers: the way the palm faces
    u = u / max(np.linalg.norm(u), 1e-9)
    # a retargeted wrist can sit in the table: lift the open hand clear of it first
    raise_m = max(0.0, cfg.table_clearance - geo.distance(geo.hand, geo.table))
    T_w[2, 3] += raise_m
    geo.pose(T_w, full(a_open), T_o)
    palm_d = geo.distance(geo.palm, geo.obj)

    def clear(s):
        T = T_w.copy()
        T[:3, 3] += s * u
        geo.pose(T, full(a_open), T_o)
        return geo.distance(geo.palm, geo.obj), geo.distance(geo.hand, geo.obj), geo.distance(geo.hand, geo.table)

    s_best, step = 0.0, cfg.sweep_step_m
    if palm_d > cfg.palm_margin:  # forward while nothing touches and the palm is short of its margin
        last = palm_d
        for s in np.arange(step, cfg.approach_max + 1e-9, step):
            dp, dh, dt = clear(s)
            if dp < cfg.palm_margin or dh < 0.0 or dt < 0.0 or dp > last:  # touching, or not facing it
                break
            s_best, last = float(s), dp
    else:  # the palm is in or at the object: back off until it clears its margin
        for s in np.arange(-step, -cfg.approach_max - 1e-9, -step):
            s_best = float(s)
            if clear(s)[0] >= cfg.palm_margin:
                break
    T_w[:3, 3] += s_best * u
    delta = s_best * u + np.array([0.0, 0.0, raise_m])
    geo.pose(T_w, full(a_open), T_o)
    palm_after = geo.distance(geo.palm, geo.obj)

    # 3. close each closing actuator from open until its links touch the object
    def close(base, names):
        out, hits = base.copy(), {}
        for a in names:
            i = idx[a]
            v, hit = base[i], False
            trial = base.copy()
            while v < kin_hi[i]:
                v = min(v + cfg.sweep_step_rad, kin_hi[i])
                trial[i] = v
                geo.pose(T_w, full(trial), T_o)
                if geo.distance(geo.finger[a], geo.table) < 0.0:
                    v -= cfg.sweep_step_rad
                    break
                if geo.distance(geo.finger[a], geo.obj) < cfg.contact_tolerance:
                    hit = True
                    break
            out[i] = min(v + cfg.squeeze, kin_hi[i]) if hit else max(v, base[i])
            hits[a] = hit
        return out, hits

    target, touched = close(a_open, closing)
    opp = robot.opposition_actuator
    if opp is not None:  # a thumb that misses at the retargeted opposition: search the opposition
        thumb = [a for a in closing if set(geo.finger[a]) <= set(geo.finger[opp])]
        if thumb and not all(touched[a] for a in thumb):
            i = idx[opp]
            cands = np.linspace(kin_lo[i], kin_hi[i], cfg.opposition_candidates)
            for v in cands[np.argsort(np.abs(cands - a_open[i]))]:
                base = target.copy()
                base[i] = v
                for a in thumb:
                    base[idx[a]] = a_open[idx[a]]
                geo.pose(T_w, full(base), T_o)
                if geo.distance(geo.finger[opp], geo.obj) < 0.0 or geo.distance(geo.finger[opp], geo.table) < 0.0:
                    continue
                t2, h2 = close(base, thumb)
                if all(h2.values()):
                    target, touched = t2, {**touched, **h2}
                    break
    # 4. the trajectory
    act = ref.actuated.copy()
    Tw = ref.T_world_wrist.copy()
    k_m = k_s + (k_g - k_s) // 2
    for k in range(k_s, k_g + 1):
        s1 = _smoothstep(np.array((k - k_s) / max(k_m - k_s, 1)))
        s2 = _smoothstep(np.array((k - k_m) / max(k_g - k_m, 1))) if k >= k_m else 0.0
        Tw[k, :3, 3] = ref.T_world_wrist[k, :3, 3] + s1 * delta
        base = (1.0 - s1) * ref.actuated[k] + s1 * a_open  # open while approaching
        act[k] = (1.0 - s2) * base + s2 * target
    T_hold = np.linalg.inv(ref.T_world_object[k_g]) @ Tw[k_g]
    Tw[k_g:] = ref.T_world_object[k_g:] @ T_hold
    act[k_g:] = target
    joints = full(act)
    out = replace(ref, T_world_wrist=Tw, actuated=act, joints=joints, tips=None, links=None)
    report = ClosureReport(k_g, float(np.linalg.norm(delta)), float(palm_after),
                           {a: float(target[idx[a]]) for a in act_names}, touched)  # fmt: skip
    return out, report
