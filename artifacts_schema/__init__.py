"""Typed artifact records and their MCAP layout: the one place that says what each
artifact contains. Used by ``gen2real/``, ``tasks/`` and ``flows/`` alike. The trajectory records
are the library's trajectory types (:mod:`gen2real.trajectory`) plus their provenance."""

from artifacts_schema.errors import (
    CorruptMcapError,
    NonFiniteValueError,
    SchemaError,
    UnknownArtifactTypeError,
    UnknownSchemaVersionError,
)
from artifacts_schema.manifest import ArtifactRef, FileEntry, Manifest, payload_digest
from artifacts_schema.mcap_io import McapReader, McapWriter
from artifacts_schema.perception import HandTrajectoryRecord, InteractionTrajectoryRecord, ObjectTrajectoryRecord
from artifacts_schema.registry import KNOWN_VERSIONS, check_version, current_version
from artifacts_schema.robot import RobotTrajectoryRecord
from artifacts_schema.scene import CameraModel, CollisionAssetRecord, SceneRecord
from artifacts_schema.video import GroundTruthRecord, VideoRecord

__all__ = [
    "KNOWN_VERSIONS",
    "ArtifactRef",
    "CameraModel",
    "CollisionAssetRecord",
    "CorruptMcapError",
    "FileEntry",
    "GroundTruthRecord",
    "HandTrajectoryRecord",
    "InteractionTrajectoryRecord",
    "Manifest",
    "McapReader",
    "McapWriter",
    "NonFiniteValueError",
    "ObjectTrajectoryRecord",
    "RobotTrajectoryRecord",
    "SceneRecord",
    "SchemaError",
    "UnknownArtifactTypeError",
    "UnknownSchemaVersionError",
    "VideoRecord",
    "check_version",
    "current_version",
    "payload_digest",
]
