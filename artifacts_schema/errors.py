"""Errors raised while reading or writing artifact records and MCAP files."""


class SchemaError(ValueError):
    """A record or file does not match the declared layout."""


class UnknownSchemaVersionError(SchemaError):
    """A record of a schema version this build does not know (never guessed at)."""


class UnknownArtifactTypeError(SchemaError):
    """A manifest names an artifact type this build does not know."""


class CorruptMcapError(SchemaError):
    """An MCAP file that is unreadable, truncated, unindexed, or fails a CRC check."""


class NonFiniteValueError(SchemaError):
    """NaN or Inf about to be written into JSON (use a validity field instead)."""
