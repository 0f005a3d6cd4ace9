"""The errors of the bag tools: each message names the file, the topic or the value, and why."""

from __future__ import annotations

from par4_driver.errors import Par4Error

__all__ = ["BagError", "BagReadError", "BagWriteError"]


class BagError(Par4Error):
    """A bag could not be recorded or played."""


class BagWriteError(BagError):
    """A bag could not be written (the output exists, a type without a definition ...)."""


class BagReadError(BagError):
    """A bag could not be read at all (no such directory, no readable storage file ...)."""
