"""Errors shared by the configuration layer, low in the import order (it imports nothing of the package)."""

from __future__ import annotations

from numbers import Integral, Real

__all__ = ["ConfigError", "kind_of"]


class ConfigError(ValueError):
    """A configuration problem; ``str(error)`` is one line naming the key."""


def kind_of(value) -> str:
    """What a TOML value is, for messages: "a boolean", "a string", "an integer", "a number", ..."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, Integral):
        return "an integer"
    if isinstance(value, Real):
        return "a number"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a table"
    return f"a {type(value).__name__}"
