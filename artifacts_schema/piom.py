"""PIOM's records: a clean training sequence (PIOMSequence), a dataset (PIOMDataset), trained
weights (PIOMWeights) and the evaluation tables (PIOMReport, AblationReport).

* PIOMSequence (``sequence.mcap``, ns ``sequence``): one demonstration the synthetic demonstrator
  planned, never rendered: ``/sequence/info`` (gen2real.PerceptionInfo: object, strategy, seed),
  the exact arrays on ``/sequence/arrays``, and for Foxglove ``/hand/state``, ``/hand/skeleton``,
  ``/object/pose`` and ``/tf`` (world → ``wrist``, ``object``), as a parsed trajectory has them.
* PIOMDataset (``dataset.json``, ``objects.npz``): the list of training pairs by artifact id
  (clean: a PIOMSequence; parsed: an InteractionTrajectory and its GroundTruth), the split, the
  perturbation sizes measured on the parsed pairs, and per object its surface points, their
  farthest-point centres and its signed-distance grid (``<id>.points``, ``<id>.centres``,
  ``<id>.sdf``, ``<id>.sdf_lo``, ``<id>.sdf_hi``).
* PIOMWeights (``piom.pt``: :func:`gen2real.piom.train.save_checkpoint`; ``loss.csv``, ``loss.png``).
* PIOMReport / AblationReport (``table.md``, ``table.parquet``, ``table.json``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from artifacts_schema import foxglove as fx
from artifacts_schema.errors import SchemaError
from artifacts_schema.mcap_io import McapReader, McapWriter
from artifacts_schema.perception import (
    HandTrajectoryRecord,
    ObjectTrajectoryRecord,
    _arrays,
    _info,
    _ns,
    _read_arrays,
)
from artifacts_schema.scene import OBJECT, WORLD, _read_version, _write_provenance
from gen2real.trajectory import HandTrajectory, ObjectTrajectory

PIOM_SCHEMA_VERSION = 1
DATASET_KINDS = ("pretrain", "finetune", "test")


@dataclass(frozen=True, eq=False)
class PIOMSequenceRecord:
    """A clean demonstration for pretraining: the ``hand`` and ``object`` the demonstrator planned
    (world frame) for ``object_id`` with ``strategy`` and ``seed`` in Scene ``scene_id``."""

    object_id: str
    strategy: str
    seed: int
    scene_id: str
    hand: HandTrajectory
    object: ObjectTrajectory
    grasp: dict[str, Any] = field(default_factory=dict)

    backend = "synthetic-clean"
    frame = "world"

    def __post_init__(self) -> None:
        if self.hand.frames != self.object.frames or self.hand.fps != self.object.fps:
            raise SchemaError("PIOMSequence: the hand and the object disagree on frames or fps")
        if self.hand.frame != "world" or self.object.frame != "world":
            raise SchemaError("PIOMSequence holds world-frame trajectories")

    @property
    def fps(self) -> float:
        return self.hand.fps

    @property
    def video_id(self) -> str:  # what the shared info header names the source after
        return self.scene_id

    def write_mcap(self, path: Path, provenance: dict[str, Any], config: dict[str, Any]) -> None:
        prov = {**provenance, "artifact_type": "PIOMSequence", "schema_version": PIOM_SCHEMA_VERSION}
        ids = {"object_id": self.object_id, "video_id": self.scene_id, "backend": self.backend}
        h = HandTrajectoryRecord.from_trajectory(self.hand, **ids)
        o = ObjectTrajectoryRecord.from_trajectory(self.object, **ids)
        with McapWriter(path) as w:
            _write_provenance(w, prov, config)
            _info(
                w,
                "sequence",
                "PIOMSequence",
                self,
                self.hand.frames,
                {"strategy": self.strategy, "seed": self.seed, "scale": self.hand.scale, "grasp": self.grasp},
            )
            _arrays(
                w,
                "sequence",
                {
                    **{f"hand.{k}": v for k, v in h._arrays().items()},
                    "object.T_object": o.T_object,
                    "object.valid": o.valid,
                    "object.fitness": o.fitness,
                },
            )
            h.write_channels(w, WORLD)
            o.write_channels(w, WORLD)
            for i, wrist in enumerate(h.wrist_poses()):
                t = _ns(i, self.fps)
                w.add_protobuf(
                    "/tf", fx.frame_transforms([(WORLD, "wrist", wrist), (WORLD, OBJECT, o.T_object[i])], t), t
                )

    @classmethod
    def read_mcap(cls, path: Path) -> PIOMSequenceRecord:
        with McapReader(path) as r:
            _read_version(r, "PIOMSequence")
            info = r.one("/sequence/info").value
            arrays = _read_arrays(r, "sequence")
        extra = info["extra"]
        base = {
            "object_id": info["object_id"],
            "video_id": info["video_id"],
            "backend": info["backend"],
            "fps": float(info["fps"]),
            "frame": "world",
        }
        hand = HandTrajectoryRecord.from_parts(
            {**base, "extra": {"scale": extra["scale"]}}, {k[5:]: v for k, v in arrays.items() if k.startswith("hand.")}
        )
        obj = ObjectTrajectoryRecord.from_parts(
            {**base, "extra": {}}, {k[7:]: v for k, v in arrays.items() if k.startswith("object.")}
        )
        return cls(
            object_id=info["object_id"],
            strategy=extra["strategy"],
            seed=int(extra["seed"]),
            scene_id=info["video_id"],
            hand=hand.trajectory(),
            object=obj.trajectory(),
            grasp=extra.get("grasp", {}),
        )


@dataclass(frozen=True, eq=False)
class PIOMDatasetRecord:
    """A dataset: ``entries`` (one dict per pair: ``kind`` clean | parsed, ``object_id``,
    ``strategy``, ``seed`` and the artifact ids: ``sequence`` or ``interaction`` + ``ground_truth``),
    the ``split`` it was built for, the measured ``perturbation`` (config + raw figures, or empty)
    and ``objects`` {id: {points, centres, sdf, sdf_lo, sdf_hi}} (numpy)."""

    kind: str
    entries: tuple[dict[str, Any], ...]
    split: dict[str, Any]
    perturbation: dict[str, Any]
    objects: dict[str, dict[str, np.ndarray]]
    skipped: tuple[dict[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in DATASET_KINDS:
            raise SchemaError(f"PIOMDataset kind must be one of {DATASET_KINDS}, got {self.kind!r}")
        missing = sorted({e["object_id"] for e in self.entries} - set(self.objects))
        if missing:
            raise SchemaError(f"PIOMDataset has entries of objects without their assets: {missing}")

    def write_mcap(self, path: Path, provenance: dict[str, Any], config: dict[str, Any]) -> None:
        """Write ``dataset.json`` at ``path`` (the record protocol's payload file; JSON here, not MCAP:
        the trajectories are the MCAP files of the artifacts it lists) and ``objects.npz`` beside it."""
        path.write_text(
            json.dumps(
                {
                    "schema_version": PIOM_SCHEMA_VERSION,
                    "kind": self.kind,
                    "entries": list(self.entries),
                    "split": self.split,
                    "perturbation": self.perturbation,
                    "skipped": list(self.skipped),
                    "provenance": provenance,
                },
                indent=1,
                sort_keys=True,
            )
        )
        arrays = {f"{oid}.{k}": np.asarray(v) for oid, parts in sorted(self.objects.items()) for k, v in parts.items()}
        with open(path.parent / "objects.npz", "wb") as f:
            np.savez(f, **arrays)

    @classmethod
    def read_mcap(cls, path: Path) -> PIOMDatasetRecord:
        folder = path.parent
        try:
            meta = json.loads(path.read_text())
            with np.load(folder / "objects.npz") as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise SchemaError(f"{folder}: not a readable PIOMDataset ({exc})") from None
        if meta.get("schema_version") != PIOM_SCHEMA_VERSION:
            raise SchemaError(f"{folder}: PIOMDataset schema version {meta.get('schema_version')} is not known")
        objects: dict[str, dict[str, np.ndarray]] = {}
        for key, arr in arrays.items():
            oid, part = key.rsplit(".", 1)
            objects.setdefault(oid, {})[part] = arr
        return cls(
            meta["kind"],
            tuple(meta["entries"]),
            meta["split"],
            meta["perturbation"],
            objects,
            tuple(meta.get("skipped", ())),
        )
