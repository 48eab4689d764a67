"""Exceptions that the CLI turns into a one-line message and an exit code."""

from __future__ import annotations

import signal


def one_line(text: str) -> str:
    """``text`` with every non-printable character (newlines, controls, direction marks)
    written as an escape, so that a message is one readable line whatever a file held."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else ascii(c)[1:-1] for c in text)


class CaseError(Exception):
    """A case file (or an override) is wrong; the CLI prints it and exits with 2.

    The message always names the file, the dotted key, the value found and what is allowed.
    """

    def __init__(self, source: str, key: str | None, message: str):
        self.source = source
        self.key = key
        self.detail = one_line(message)   #: the message without its 'source: key' prefix
        where = f"{source}: " if source else ""
        what = f"key '{key}': " if key else ""
        super().__init__(one_line(f"{where}{what}{message}"))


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


class PluginFailed(Exception):
    """A plugin raised an unexpected exception, at load or during the run; exit code 1.

    ``where`` names the plugin and the hook or step (``step 'viscosity'``); ``cause`` is the
    exception's type and message. During a run, summary.json and the last good frame are
    written first.
    """

    def __init__(self, where: str, cause: str, time_s: float | None = None,
                 step: int | None = None):
        self.where, self.cause, self.time_s, self.step = where, cause, time_s, step
        when = f" at t = {time_s:.6g} s (step {step})" if time_s is not None else ""
        super().__init__(f"{where} failed{when}: {cause}")


class RunInterrupted(Exception):
    """The run was stopped by SIGINT or SIGTERM after completing a step; a frame, a checkpoint
    and summary.json (status ``interrupted``) were written. ``signal_number`` gives the exit
    code 128 + signal (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, signal_number: int, time_s: float, step: int, out_dir):
        self.signal_number, self.time_s, self.step, self.out_dir = (signal_number, time_s,
                                                                    step, out_dir)
        super().__init__(f"interrupted at t = {time_s:.6g} s (step {step}); continue it with "
                         f"`sphframe run --resume {out_dir}`")


class RunStoppedAtOnce(RunInterrupted):
    """A second SIGINT or SIGTERM stopped the run at once, in the middle of a step (or of
    numba compiling it): no frame or checkpoint was written for the stop. ``checkpoint`` is
    the newest checkpoint of the run (``None`` if none was written yet), the one
    ``sphframe run --resume`` continues from; summary.json says status ``interrupted``.
    ``during`` says what was stopped ("in step 12"). Exit code 128 + signal, as for
    :class:`RunInterrupted`."""

    def __init__(self, signal_number: int, time_s: float, step: int, out_dir,
                 during: str, checkpoint=None, checkpoint_step: int | None = None):
        Exception.__init__(self)
        self.signal_number, self.time_s, self.step, self.out_dir = (signal_number, time_s,
                                                                    step, out_dir)
        self.during, self.checkpoint, self.checkpoint_step = during, checkpoint, checkpoint_step
        name = signal.Signals(signal_number).name
        what = f"stopped at once by a second {name} at t = {time_s:.6g} s, {during}"
        if checkpoint is None:
            kept = ("no checkpoint was written yet, nothing to resume: start the run again "
                    f"(with --overwrite); summary.json and run.log are in {out_dir}")
        else:
            kept = (f"kept: the checkpoint of step {checkpoint_step}, {checkpoint}; continue "
                    f"with `sphframe run --resume {out_dir}` (it redoes the steps after that "
                    "checkpoint)")
        self.args = (f"{what}; {kept}",)
