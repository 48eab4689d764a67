"""Exceptions that the CLI turns into a one-line message and an exit code."""

from __future__ import annotations


class CaseError(Exception):
    """A case file (or an override) is wrong; the CLI prints it and exits with 2.

    The message always names the file, the dotted key, the value found and what is allowed.
    """

    def __init__(self, source: str, key: str | None, message: str):
        self.source = source
        self.key = key
        where = f"{source}: " if source else ""
        what = f"key '{key}': " if key else ""
        super().__init__(f"{where}{what}{message}")


class RunAborted(Exception):
    """The simulation became unphysical (NaN, particles leaving the domain); exit code 1.

    ``time_s``, ``step`` and ``cause`` say when and why; the last good frame has been written.
    """

    def __init__(self, time_s: float, step: int, cause: str):
        self.time_s = time_s
        self.step = step
        self.cause = cause
        super().__init__(f"run stopped at t = {time_s:.6g} s (step {step}): {cause}")


class StepFailed(Exception):
    """Raised by a step operator that cannot complete the step (a linear solve that does not
    converge, a law that returns an invalid value); the scheduler stops the run as it does
    for a blow-up, naming the time, the step and ``cause`` (exit code 1)."""

    def __init__(self, cause: str):
        self.cause = cause
        super().__init__(cause)


class PluginError(Exception):
    """A plugin registered something inconsistent (duplicate name, bad declaration)."""
