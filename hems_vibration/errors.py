"""Exception types shared by the core and the command line."""

from __future__ import annotations


class HemsVibrationError(Exception):
    """Base class of the project's errors."""


class InputError(HemsVibrationError, ValueError):
    """Bad input data or configuration; the message names file, field and value.

    The command line prints it without a traceback and exits with code 2.
    """
