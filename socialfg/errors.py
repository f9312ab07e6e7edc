"""Exceptions raised by socialfg. Every one derives from :class:`SocialfgError`.

``InputError`` (and its children) mean the user gave something wrong: the CLI prints
``socialfg: error: <message>`` and exits with code 2. Other ``SocialfgError`` exit 1.
"""
from __future__ import annotations


class SocialfgError(Exception):
    """Root of every exception socialfg raises."""


class InputError(SocialfgError, ValueError):
    """Bad user input: a file, a config value, an argument."""


class DataFormatError(InputError):
    """A data file that cannot be read; the message names file, line and field."""


class ConfigError(InputError):
    """An unknown, mistyped or out-of-range config key."""


class ShapeError(InputError):
    """An array of the wrong shape, dtype or with non-finite values."""


class ConvergenceError(SocialfgError):
    """An optimiser or fit that did not converge."""
