"""A PIOM checkpoint file (the shipped one, or one trained elsewhere) stored as a PIOMWeights artifact,
so that Table III can score it (``gen2real piom evaluate --weights full=shipped``) without training.
Its key holds the file's content hash: another file at the same path is another artifact."""

from __future__ import annotations

import json
import shutil

from artifacts_schema import ArtifactRef
from gen2real.piom import PIOM_STAGE_VERSION
from tasks.runtime import Runtime
from tasks.stage import current_run, stage_task


@stage_task("piom_import", PIOM_STAGE_VERSION)
def piom_import_task(path: str, sha256: str, label: str, runtime: Runtime) -> ArtifactRef:
    """Store checkpoint ``path`` (content hash ``sha256``) as PIOMWeights.

    Raises:
        CheckpointError: not a PIOM checkpoint of this build (checked before anything is stored).
        ValueError: the file changed since its hash was taken.
    """
    from gen2real.piom.train import load_checkpoint
    from gen2real.store.store import sha256_file

    if sha256_file(path) != sha256:
        raise ValueError(f"{path} changed while it was being imported; run again")
    model = load_checkpoint(path)
    meta = dict(model.meta)
    run = current_run()
    variant = str(meta.get("variant", "imported"))
    metrics = {"variant": variant, "imported_from": label, "sha256": sha256}
    with run.draft("PIOMWeights", backend=variant, metrics=metrics, provenance={"imported_from": label}) as draft:
        shutil.copyfile(path, draft.path("piom.pt"))
        draft.path("train.json").write_text(json.dumps(meta, indent=1, sort_keys=True, default=str))
        stored = run.put(draft, f"{variant}: imported from {label}", subject=variant)
    return stored.ref
