"""Errors that the CLI turns into one line and exit code 2."""

from __future__ import annotations


class GestureBenchError(Exception):
    """Bad input from the user: a file, an option, a name. Shown as one line, exit 2."""


class UnknownNameError(KeyError, GestureBenchError):
    """An unknown plugin name; the message lists the known names and the closest match."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class WeightsNotFoundError(GestureBenchError):
    """Pretrained weights are not on this machine and cannot be downloaded."""


class DataError(GestureBenchError):
    """A dataset file is malformed; the message names the file and line."""


class GestureBenchWarning(UserWarning):
    """Something the user should know that did not stop the work (a skipped video, a damaged
    checkpoint that tuning restarted without); runs list these in their summary."""
