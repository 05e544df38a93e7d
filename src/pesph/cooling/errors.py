"""Exceptions raised by the cooling module.

All are ``ValueError`` subclasses with one-line messages that name the offending configuration
key or file. When the project-wide ``pesph.errors`` module exists they also derive from its
``ConfigError`` / ``InputError`` so that the CLI can catch every pesph error in one place.
"""

from __future__ import annotations

try:  # the project-wide hierarchy is written by another engineer; use it when present
    from pesph.errors import ConfigError as _ConfigBase  # type: ignore
except Exception:  # pragma: no cover - depends on the rest of the tree
    _ConfigBase = ValueError
try:
    from pesph.errors import InputError as _InputBase  # type: ignore
except Exception:  # pragma: no cover
    _InputBase = ValueError

if not issubclass(_ConfigBase, ValueError):  # pragma: no cover - keep the ValueError contract
    _ConfigBase = type("_ConfigBase", (_ConfigBase, ValueError), {})
if not issubclass(_InputBase, ValueError):  # pragma: no cover
    _InputBase = type("_InputBase", (_InputBase, ValueError), {})


class CoolingError(ValueError):
    """Base class of every error raised by :mod:`pesph.cooling`."""


class CoolingConfigError(CoolingError, _ConfigBase):
    """Invalid ``Cooling`` configuration value; the message names the key."""


class CoolingTableError(CoolingError, _InputBase):
    """A cooling / UV background table is missing or malformed; the message names the file."""


class CoolingInputError(CoolingError, _InputBase):
    """Invalid array input (shape, sign, non-finite values) passed to the cooling API."""
