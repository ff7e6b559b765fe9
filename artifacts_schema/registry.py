"""Which artifact types and schema versions this build can read."""

from __future__ import annotations

from artifacts_schema.errors import UnknownArtifactTypeError, UnknownSchemaVersionError

#: artifact type → the schema versions this build reads (the last one is what it writes).
KNOWN_VERSIONS: dict[str, tuple[int, ...]] = {
    "CollisionAsset": (1,),
    "Scene": (1,),
    "Video": (1,),
    "GroundTruth": (1,),
    "DepthVideo": (1,),
    "HandTrajectory": (1,),
    "ObjectTrajectory": (1,),
    "InteractionTrajectory": (1,),
    "PerceptionReport": (1,),
    "RobotTrajectory": (1,),
    "Policy": (1,),
    "EvalReport": (1,),
    "PIOMSequence": (1,),
    "PIOMDataset": (1,),
    "PIOMWeights": (1,),
    "PIOMReport": (1,),
    "AblationReport": (1,),
    "RolloutLog": (1,),
}

#: artifact type → the payload file its record is stored in (``store.read(ref, SceneRecord)``)
PAYLOAD_FILES: dict[str, str] = {
    "CollisionAsset": "collision.mcap",
    "Scene": "scene.mcap",
    "Video": "video.mcap",
    "GroundTruth": "ground_truth.mcap",
    "DepthVideo": "depth.mcap",
    "HandTrajectory": "hand_trajectory.mcap",
    "ObjectTrajectory": "object_trajectory.mcap",
    "InteractionTrajectory": "interaction.mcap",
    "RobotTrajectory": "robot_trajectory.mcap",
    "EvalReport": "rollouts.mcap",
    "RolloutLog": "rollout.mcap",
    "Policy": "policy.zip",
    "PIOMSequence": "sequence.mcap",
    "PIOMDataset": "dataset.json",
}


def record_type(record_cls: type) -> str:
    """The artifact type a record class holds: its name without ``Record`` (``SceneRecord`` → ``Scene``)."""
    name = record_cls.__name__
    artifact_type = name[: -len("Record")] if name.endswith("Record") else name
    check_type(artifact_type)
    return artifact_type


def payload_file(artifact_type: str) -> str:
    """The payload file name of ``artifact_type``'s record."""
    check_type(artifact_type)
    if artifact_type not in PAYLOAD_FILES:
        raise UnknownArtifactTypeError(f"artifact type {artifact_type!r} has no single record file")
    return PAYLOAD_FILES[artifact_type]


def current_version(artifact_type: str) -> int:
    """The schema version written for ``artifact_type``."""
    check_type(artifact_type)
    return KNOWN_VERSIONS[artifact_type][-1]


def check_type(artifact_type: str) -> None:
    if artifact_type not in KNOWN_VERSIONS:
        raise UnknownArtifactTypeError(
            f"artifact type {artifact_type!r} is not known; known types: {', '.join(sorted(KNOWN_VERSIONS))}"
        )


def check_version(artifact_type: str, version: int) -> None:
    """Raise :class:`UnknownSchemaVersionError` unless this build reads ``version``."""
    check_type(artifact_type)
    known = KNOWN_VERSIONS[artifact_type]
    if version not in known:
        raise UnknownSchemaVersionError(
            f"{artifact_type} schema version {version} is not known; this build reads "
            f"version(s) {', '.join(map(str, known))}. Upgrade gen2real to read it, or "
            "recompute the artifact."
        )
