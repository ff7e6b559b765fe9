"""One Prefect task per stage: load inputs, call the library, store the output.

Tasks are thin; they take artifact references, their stage config and the run's
:class:`~tasks.runtime.Runtime`, and return an :class:`~artifacts_schema.ArtifactRef`.
"""

from tasks.runtime import Runtime, bind

__all__ = ["Runtime", "bind"]
