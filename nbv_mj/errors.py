"""One exception family for nbv_mj, so callers can catch project errors in one place."""

from __future__ import annotations


class NbvError(Exception):
    """Base class of every error nbv_mj raises on purpose."""


class InputError(NbvError, ValueError):
    """An argument, file or array is invalid; the message names it and says how to fix it."""


class ConfigError(InputError):
    """A configuration value or name is unknown or has the wrong type."""
