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
}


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
