"""Content-addressed, immutable artifact store on an fsspec root."""

from gen2real.store.store import ArtifactDraft, ArtifactStore, StoredArtifact, sha256_file

__all__ = ["ArtifactDraft", "ArtifactStore", "StoredArtifact", "sha256_file"]
