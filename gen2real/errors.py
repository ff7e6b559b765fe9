"""Errors a user can act on. Each message says what is wrong and what to do."""


class Gen2RealError(Exception):
    """Base class of every error the library raises on purpose."""


class ConfigError(Gen2RealError, ValueError):
    """A configuration file, profile or override is invalid (names the key)."""


class UnknownObjectError(Gen2RealError, KeyError):
    """An object id that no catalogue knows (lists the closest ids)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class StoreError(Gen2RealError):
    """The artifact store cannot serve a request."""


class ArtifactNotFoundError(StoreError, KeyError):
    """No artifact with this id (or id prefix) is in the store."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class IntegrityError(StoreError):
    """An artifact's payload does not hash to its id, or its manifest is damaged."""


class MissingResourceError(Gen2RealError, FileNotFoundError):
    """A backend needs weights, a key, a licensed file or hardware that is absent (says how to supply it)."""


class NoLiftError(Gen2RealError, ValueError):
    """A demonstration whose object never leaves the table: there is no grasp to learn from it
    (a parse that lost the object once the hand reached it reads as an object left standing)."""


class RunCheckError(Gen2RealError):
    """A run cannot start: a check before its first stage failed (names the stage and the fix).

    Attributes:
        stage: the stage whose needs are not met, or None for the run as a whole.
    """

    def __init__(self, message: str, stage: str | None = None):
        super().__init__(message)
        self.stage = stage
