"""Grasp strategies for any object, composed from the parts its geometry names
(:mod:`gen2real.objects.parts`): what an object without a hand-written entry in
``configs/grasps.yaml`` gets.

One strategy per graspable part, named ``<part>_<grasp type>``, with the part's names and
synonyms (:data:`gen2real.objects.parts.SYNONYMS`) as its cues:

=================================  ==========  ===================================================
part                               grasp type  approach (object frame: the hand moves this way)
=================================  ==========  ===================================================
top, rim, cap, neck, middle, end   pinch       from above, ``(0, 0, -1)``
body                               power       from the side, along the body's longest horizontal
                                               axis (the hand closes across its thinnest one, as
                                               on the cracker box); ``-y`` for a round body; from
                                               above for an object resting on its side (its
                                               standing axis within :data:`LYING_DEG` of level:
                                               the Windex bottle), the hand closing across it.
                                               From the side, either sense serves
                                               (``either_sense``): the demonstrator films the
                                               one whose hand its camera sees. The fingers
                                               wrap it level (``level_wrap``) where the hand
                                               spans it (thinnest extent within
                                               :data:`POWER_SPAN_M`; not a bowl, whose rim the
                                               fingers reach over)
handle, a loop out of the body     pinch       from the side, from the handle towards the body
handle, a grip under a wide head   power       from the side, as a body
bottom                             (none)      the table is under it
=================================  ==========  ===================================================

The default strategy (what an instruction naming no part gets):

* a long object: ``middle_pinch`` (the banana's);
* an open object lower than :data:`FLAT_OPEN` of its width: ``body_power`` from the side when it
  stands at least :data:`BOWL_MIN_HEIGHT_M` high (a bowl: the palm on its wall, the fingers over
  its rim), else ``rim_pinch`` (a plate);
* otherwise ``body_power`` where the hand can close around the body (its thinnest horizontal
  extent at most :data:`POWER_SPAN_M`, its height at least :data:`POWER_MIN_HEIGHT_M`: the fingers
  must wrap it above the table), else the pinch from above of its top (``top``, ``cap`` or
  ``rim``).

The object rests in the scene as scanned (mesh z up, :mod:`gen2real.scene.stage`), so "above" is
the mesh's -z whatever the upright frame the parts were named in.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

#: the widest body (m, its thinnest horizontal extent) given a power grasp by default: the paper
#: objects grasped that way measure 0.068 m across (the tomato soup can, the bleach bottle's
#: depth) and 0.092 m (the mug's body). The master chef can (0.102 m) is wrapped too: a pinch from
#: above of its 0.102 m lid closed no finger on it (the sweep of stop 38: 0 % replay, no contact)
POWER_SPAN_M = 0.11
#: the lowest body (m) a power grasp from the side wraps without the fingers meeting the table
POWER_MIN_HEIGHT_M = 0.07
#: an open object lower than this fraction of its width is a bowl or a plate
FLAT_OPEN = 0.6
#: the lowest bowl (m) wrapped from the side by default; a lower one (a plate) is pinched at its rim.
#: A pinch of a bowl's rim cannot hold it: the two contacts oppose each other across the wall, on the
#: axis the bowl's weight turns it about (the rim's tangent), so it swings down out of the pinch (the
#: YCB bowl, 0.147 kg at 0.08 m: 0 % replay, rim pinch or rim power). From the side with the whole
#: hand the palm presses the wall and the fingers reach over the rim: 58 % replay of 50 randomized
#: trials on the ground-truth demonstration, before any residual (stop 41)
BOWL_MIN_HEIGHT_M = 0.04
#: a body whose horizontal extents differ by less than this ratio is round: approach along -y
ROUND_RATIO = 1.15
#: an object whose standing axis (``upright``) is within this many degrees of level rests on its
#: side: its body is wrapped from above (from the side the hand would meet its end, or its base)
LYING_DEG = 30.0

#: part → grasp type (a handle's depends on its kind: see :func:`computed_strategies`)
PART_TYPE = {"top": "pinch", "rim": "pinch", "cap": "pinch", "neck": "pinch", "middle": "pinch", "end": "pinch",
             "body": "power", "handle": "pinch"}  # fmt: skip
ABOVE = (0.0, 0.0, -1.0)
#: words left out of the parts' cues: approach words, not parts ("from above" sets the approach)
NOT_CUES = frozenset({"above"})


@lru_cache(maxsize=16)
def cached_parts(object_id: str):
    """The computed parts of a catalogue object (:func:`gen2real.objects.parts.object_parts`), once per process."""
    from gen2real.objects.parts import object_parts

    return object_parts(object_id)


def _horizontal_axes(points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The unit horizontal (object-frame xy) axis of the largest extent of ``points``, that extent
    and the extent across it (m)."""
    xy = points[:, :2] - points[:, :2].mean(0)
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    long_axis = vt[0] / np.linalg.norm(vt[0])
    across = np.array([-long_axis[1], long_axis[0]])
    return long_axis, float(np.ptp(xy @ long_axis)), float(np.ptp(xy @ across))


def _side_approach(points: np.ndarray) -> tuple[float, float, float]:
    """The side approach onto ``points``: along their longest horizontal axis (its -x sense, or
    -y for a round body), so the hand closes across the thinnest extent."""
    axis, longest, thinnest = _horizontal_axes(points)
    if longest < ROUND_RATIO * thinnest:
        return (0.0, -1.0, 0.0)
    if axis[0] > 0 or (axis[0] == 0 and axis[1] > 0):
        axis = -axis
    return (float(axis[0]), float(axis[1]), 0.0)


def computed_strategies(object_id: str, types: dict, parts=None) -> list:
    """The strategies of ``object_id`` from its computed parts (see the module docstring).

    Args:
        object_id: a catalogue YCB id.
        types: the grasp types of ``configs/grasps.yaml`` (name → ``fingers``, ``cues``).
        parts: its :class:`~gen2real.objects.parts.ObjectParts` (default: computed from its mesh).
    """
    from gen2real.demo.language import GraspStrategy, PartRegion
    from gen2real.objects.parts import SYNONYMS

    parts = parts if parts is not None else cached_parts(object_id)
    pts = parts.points
    height = float(np.ptp(pts[:, 2]))
    _, longest, thinnest = _horizontal_axes(pts)
    lying = abs(float(np.asarray(parts.up)[2])) < np.sin(np.radians(LYING_DEG))
    out = []
    for name in parts.names:
        if name == "bottom":
            continue
        on = pts[parts.mask(name)]
        grasp_type, approach = PART_TYPE[name], ABOVE
        either = False  # a body from the side: either sense grasps it (the demonstrator takes the one it sees)
        level = True  # level fingers around a side power grasp's body (grasp.side_level_deg)
        if name == "body":
            approach = ABOVE if lying else _side_approach(on)
            either = not lying
            # a bowl wider than the hand spans is held by its wall, the fingers over the rim: not
            # level (level fingers pushed the YCB bowl onto its edge: 0 % parsed replay, stop 43)
            level = _horizontal_axes(on)[2] <= POWER_SPAN_M
        elif name == "handle":
            body = pts[np.isin(parts.labels, ["body", "top", "rim", "cap", "neck"])]
            towards = (body[:, :2].mean(0) - on[:, :2].mean(0)) if len(body) else np.zeros(2)
            if len(body) and np.linalg.norm(towards) > 0.01:  # a loop out of the body: from it towards the body
                t = towards / np.linalg.norm(towards)
                approach = (float(t[0]), float(t[1]), 0.0)
            else:  # a grip under a wide head: wrapped as a body
                grasp_type, approach = "power", _side_approach(on)
        cues = tuple(c for c in SYNONYMS[name] if c not in NOT_CUES)
        region = PartRegion(name, outer_only=(name == "body" and parts.shape == "open"), computed=object_id)
        out.append(GraspStrategy(object_id=object_id, name=f"{name}_{grasp_type}", part=region,
                                 approach=approach, grasp_type=grasp_type,
                                 fingers=tuple(types[grasp_type]["fingers"]), cues=cues,
                                 either_sense=either, level_wrap=level))  # fmt: skip
    if not out:
        return out
    names = [s.part.name for s in out]
    if parts.shape == "long":
        default = "middle"
    elif parts.shape == "open" and height < FLAT_OPEN * longest:
        default = "body" if height >= BOWL_MIN_HEIGHT_M and "body" in names else "rim"
    elif "body" in names and thinnest <= POWER_SPAN_M and height >= POWER_MIN_HEIGHT_M:
        default = "body"
    else:
        default = next((p for p in ("top", "cap", "rim", "middle", "body", "handle") if p in names), names[0])
    from dataclasses import replace

    return [replace(s, default=True) if s.part.name == default else s for s in out]
