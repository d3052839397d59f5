"""Errors a user can act on: the file, the field, what was found, what is allowed."""

from __future__ import annotations


class HcsynthError(Exception):
    """Base of every error hcsynth reports to a user (exit code 2 from the CLI)."""


class SpecError(HcsynthError):
    """A spec, data file or argument that hcsynth refuses.

    Parameters
    ----------
    source : str
        The file (or ``<arguments>``) the bad value came from.
    field : str
        Dotted path of the field, e.g. ``observer.Qx``.
    found : str
        What was found, already rendered for the user.
    allowed : str
        What would have been accepted.
    """

    def __init__(self, source: str, field: str, found: str, allowed: str):
        self.source, self.field, self.found, self.allowed = source, field, found, allowed
        super().__init__(f"{source}: {field}: found {found}; allowed: {allowed}")


class DesignError(HcsynthError):
    """A spec that is well formed but cannot be designed on (e.g. Maxwell)."""

    def __init__(self, source: str, field: str, reason: str):
        self.source, self.field = source, field
        super().__init__(f"{source}: {field}: {reason}")


class VerificationError(HcsynthError):
    """The compiled controller disagrees with the Python reference (exit code 1)."""


class RequirementError(HcsynthError):
    """A requirement of a robustness run does not hold (exit code 1)."""
