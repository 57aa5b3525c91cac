"""The one error type for bad input: it names where (file, row or key) and which rule broke."""

from __future__ import annotations


class DrillsimError(ValueError):
    """Bad input or an impossible request, with a message a user can act on.

    ``source`` is the file (or case key path) the problem is in, ``where`` the row or key,
    ``rule`` the rule that was broken. ``str(err)`` joins them into one line.
    """

    def __init__(self, rule: str, source: str | None = None, where: str | None = None):
        self.rule = rule
        self.source = source
        self.where = where
        parts = [p for p in (source, where) if p]
        prefix = ": ".join(parts)
        super().__init__(f"{prefix}: {rule}" if prefix else rule)


class SimulationError(RuntimeError):
    """The numerical state went bad (non-finite values); the message names the time and inputs."""
