"""Which checkpoint ``piom.weights`` names (``shipped``, an artifact id, a path): torch-free, so that
the cache machinery (``tasks/identity.py``) reads it without every stage's key holding PIOM's
model code (``tasks.caching`` hashes the modules a stage imports, transitively).
"""

from __future__ import annotations

import re
from pathlib import Path

from gen2real.errors import MissingResourceError

#: the checkpoint that ships with the project (``gen2real piom train --profile default --ship``)
SHIPPED_WEIGHTS = Path(__file__).parent / "assets" / "piom.pt"
_ARTIFACT_ID = re.compile(r"[0-9a-f]{12,64}")


def resolve_weights(setting: str, store=None) -> tuple[Path, str]:
    """``(path, label)`` of the checkpoint that ``piom.weights`` names: ``shipped``, a PIOMWeights
    artifact id (or a unique prefix of one) in ``store``, or a path.

    Raises:
        MissingResourceError: nothing there.
    """
    if setting == "shipped":
        path, label = SHIPPED_WEIGHTS, "shipped"
    elif _ARTIFACT_ID.fullmatch(setting) and store is not None and not Path(setting).exists():
        artifact_id = store.resolve(setting)
        manifest = store.manifest(artifact_id)
        if manifest.type != "PIOMWeights":
            raise MissingResourceError(
                f"piom.weights: artifact {artifact_id[:12]} is a {manifest.type}, not PIOMWeights"
            )
        path, label = store.local_path(artifact_id, "piom.pt"), artifact_id
    else:
        path, label = Path(setting).expanduser(), str(Path(setting).expanduser())
    if not path.is_file():
        hint = (
            (
                " (the project's checkpoint is missing from this checkout: `gen2real piom train --profile default "
                "--ship` makes it)"
            )
            if setting == "shipped"
            else ""
        )
        raise MissingResourceError(
            f"piom.weights={setting!r}: no checkpoint at {path}{hint}; set piom.weights to a .pt file or a PIOMWeights "
            "artifact id, or run with piom.backend=offset or piom.backend=off"
        )
    return path, label
