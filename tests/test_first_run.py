"""The first run: numba compiling is announced, and Ctrl-C twice stops a run at once.

A plugin installed for the test (a distribution on PYTHONPATH, as a user's would be) adds two
steps: ``slow``, whose first call sleeps, and ``fresh``, which calls an ``@njit(cache=True)``
kernel of a module written afresh for every test, so that it is a real cache miss while
sphframe's own kernels load from the cache. Its compile is made slow on purpose: the kernel
calls a function whose numba typing sleeps (``FIRSTRUN_COMPILE_S``), Python code inside
numba's compiler as much of a real compile is. The runs go through the command line in
subprocesses, as a user runs them; the pipeline is the plugin's step alone, so that they are
quick.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PLUGIN = '''
import os
import time

import sphframe
from numba import njit
from numba.extending import overload


def _mark(what):
    folder = os.environ.get("FIRSTRUN_MARKS")
    if folder:
        open(os.path.join(folder, what), "w").close()


def slow_typing():
    return 0.0


@overload(slow_typing)
def _slow_typing():
    _mark("compiling")        # numba types the kernel: it is compiling
    time.sleep(float(os.environ.get("FIRSTRUN_COMPILE_S", "0")))
    return lambda: 0.0


@njit(cache=True)
def fresh_kernel(v):
    s = slow_typing()
    for i in range(v.shape[0]):
        s += v[i, 0]
    return s


class Slow(sphframe.Operator):
    """Sleeps FIRSTRUN_SLEEP_S in its first call."""

    reads = ("velocity",)

    def setup(self, p):
        self.calls = 0

    def __call__(self, p, nbrs, dt):
        self.calls += 1
        if self.calls == 1:
            _mark("sleeping")
            time.sleep(float(os.environ.get("FIRSTRUN_SLEEP_S", "0")))
        return p


class Fresh(sphframe.Operator):
    """Calls fresh_kernel, then sleeps FIRSTRUN_STEP_S."""

    reads = ("velocity",)

    def __call__(self, p, nbrs, dt):
        fresh_kernel(p.velocity)
        time.sleep(float(os.environ.get("FIRSTRUN_STEP_S", "0")))
        return p


@sphframe.hookimpl
def sphframe_register_operators(registry):
    registry.add("slow", Slow)
    registry.add("fresh", Fresh)
'''


def plugin_env(tmp_path: Path, **extra) -> dict:
    """The environment of a run that loads the test plugin (a fresh module in ``tmp_path``)."""
    site = tmp_path / "site"
    (site / "firstrun_plugin-0.1.dist-info").mkdir(parents=True)
    (site / "firstrun_plugin.py").write_text(PLUGIN)
    (site / "firstrun_plugin-0.1.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: firstrun-plugin\nVersion: 0.1\n")
    (site / "firstrun_plugin-0.1.dist-info" / "entry_points.txt").write_text(
        "[sphframe]\nfirstrun = firstrun_plugin\n")
    marks = tmp_path / "marks"
    marks.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "SPHFRAME_DISABLE_PLUGINS"}
    path = os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")]))
    env.update(PYTHONPATH=path, FIRSTRUN_MARKS=str(marks), PYTHONUNBUFFERED="1",
               **{k: str(v) for k, v in extra.items()})
    return env


def run_args(out: Path, steps: str, *more) -> list:
    """`sphframe run still_tank` with ``steps`` (``'"slow"'``) as its pipeline."""
    return [sys.executable, "-m", "sphframe.cli", "run", "still_tank", "--out", str(out),
            "--threads", "1", "--set", f"scheme.steps=[{steps}]", *more]


@pytest.fixture(scope="module", autouse=True)
def core_kernels_cached(tmp_path_factory):
    """A run of both steps first: the core kernels these runs use are in numba's cache (they
    are after any run; a checkout fresh from an install compiles them here)."""
    tmp = tmp_path_factory.mktemp("warm")
    r = subprocess.run(run_args(tmp / "run", '"slow", "fresh"', "--tf", "0.01",
                                "--set", "output.progress=false"),
                       cwd=tmp, env=plugin_env(tmp), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr


def wait_for(path: Path, proc, timeout=120.0):
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, f"the run ended first: {proc.communicate()[1]}"
        assert time.monotonic() - t0 < timeout, f"no {path.name} after {timeout} s"
        time.sleep(0.02)


class Lines:
    """stderr of a running process, read line by line in a thread."""

    def __init__(self, proc):
        self.lines = []
        self.thread = threading.Thread(target=self._read, args=(proc.stderr,), daemon=True)
        self.thread.start()

    def _read(self, stream):
        for line in stream:
            self.lines.append(line)

    def wait_for(self, needle: str, proc, timeout=120.0) -> str:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            for line in list(self.lines):
                if needle in line:
                    return line
            assert proc.poll() is None or self.thread.is_alive(), "".join(self.lines)
            time.sleep(0.02)
        raise AssertionError(f"no {needle!r} on stderr: {''.join(self.lines)}")

    def text(self) -> str:
        self.thread.join(timeout=10)
        return "".join(self.lines)


def stop_twice(proc, sig) -> float:
    """Send ``sig``, then after 1 s again; return how long the process took to exit after
    the second one [s] (the process is killed after 20 s)."""
    proc.send_signal(sig)
    time.sleep(1.0)
    assert proc.poll() is None, "the first signal alone stopped it"
    proc.send_signal(sig)
    t0 = time.monotonic()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return time.monotonic() - t0


def assert_stopped_at_once(out: Path, err: str, code: int, rc: int, took: float):
    assert took < 5.0, f"took {took:.1f} s to stop after the second signal: {err}"
    assert rc == code, err
    assert "Traceback" not in err, err
    assert "stopping after this step" in err and "stopping at once" in err, err
    # what is kept: the start checkpoint, and how to continue from it
    start = out / "checkpoints" / "checkpoint_000000000.npz"
    assert start.is_file()
    assert str(start) in err and f"sphframe run --resume {out}" in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted", summary
    assert "stopped at once" in summary["cause"] and summary["steps"] == 0
    assert (out / "run.log").read_text().splitlines()[-1].startswith("# interrupted")
    assert not list(out.rglob("*.tmp")), "a temporary file was left behind"


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["SIGINT", "SIGTERM"])
def test_a_second_signal_stops_a_slow_step_at_once(tmp_path, sig, code):
    out = tmp_path / "run"
    env = plugin_env(tmp_path, FIRSTRUN_SLEEP_S=30)
    proc = subprocess.Popen(run_args(out, '"slow"', "--tf", "0.03",
                                     "--set", "output.progress=false"),
                            cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    wait_for(tmp_path / "marks" / "sleeping", proc)     # in step 1, for 30 s
    took = stop_twice(proc, sig)
    err = proc.stderr.read()
    assert_stopped_at_once(out, err, code, proc.returncode, took)
    assert "in step 1 (step 'slow')" in err
    # and it continues from the start checkpoint
    env["FIRSTRUN_SLEEP_S"] = "0"
    r = subprocess.run([sys.executable, "-m", "sphframe.cli", "run", "--resume", str(out)],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["sessions"] == 2
    assert summary["t_end_s"] == pytest.approx(0.03)


def test_a_second_sigint_stops_numba_compiling_at_once(tmp_path):
    """While numba compiles a kernel, a first SIGINT asks to stop after the step (numba goes
    on compiling), a second one stops it through numba's compiler; the notice named the
    kernel (progress off: a plain line)."""
    out = tmp_path / "run"
    proc = subprocess.Popen(run_args(out, '"fresh"', "--tf", "0.03",
                                     "--set", "output.progress=false"),
                            cwd=tmp_path, env=plugin_env(tmp_path, FIRSTRUN_COMPILE_S=30),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines = Lines(proc)
    line = lines.wait_for("compiling numba kernels", proc)
    assert "firstrun_plugin.fresh_kernel" in line, line
    took = stop_twice(proc, signal.SIGINT)
    err = lines.text()
    assert_stopped_at_once(out, err, 130, proc.returncode, took)
    assert "compiled" not in err    # a compile that was stopped is not reported as done


def test_progress_off_says_when_numba_compiles_and_how_long_it_took(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(run_args(out, '"fresh"', "--tf", "0.03", "--set", "output.progress=false"),
                       cwd=tmp_path, env=plugin_env(tmp_path, FIRSTRUN_COMPILE_S=1.5),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    start = [k for k, s in enumerate(lines) if "compiling numba kernels" in s]
    done = [k for k, s in enumerate(lines)
            if re.search(r"compiled \d+ numba kernels? in [\d.]+ s", s)]
    assert start and done and start[0] < done[0], r.stderr
    assert "firstrun_plugin.fresh_kernel" in lines[start[-1]], r.stderr
    seconds = float(re.search(r"in ([\d.]+) s", lines[done[-1]]).group(1))
    assert seconds >= 1.4, r.stderr       # at least the typing that slept
    assert lines[-1].startswith("sphframe: done:"), r.stderr


def run_on_a_terminal(args, env, cwd, timeout=120.0) -> list:
    """Run ``args`` with stderr on a pseudo-terminal (the progress bar is on); return what
    it showed: the lines and bar states, in order (\\r or \\n ends one)."""
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 200, 0, 0))
    proc = subprocess.Popen(args, env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=slave, cwd=cwd)
    os.close(slave)
    data, t0 = b"", time.monotonic()
    try:
        while time.monotonic() - t0 < timeout:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    chunk = os.read(master, 65536)
                except OSError:      # the process closed the terminal
                    break
                if not chunk:
                    break
                data += chunk
            elif proc.poll() is not None:
                break
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        os.close(master)
    assert proc.returncode == 0, data.decode(errors="replace")
    text = data.decode(errors="replace").replace("\x1b[K", "")
    return [s.strip() for s in re.split(r"[\r\n]", text) if s.strip()]


def test_the_bar_says_what_numba_compiles_and_no_time_left_before_the_rate_is_known(tmp_path):
    out = tmp_path / "run"
    env = plugin_env(tmp_path, FIRSTRUN_COMPILE_S=3, FIRSTRUN_STEP_S=0.008)
    shown = run_on_a_terminal(run_args(out, '"fresh"', "--tf", "0.6"), env, tmp_path)
    everything = "\n".join(shown)
    notices = [s for s in shown if "compiling numba kernels" in s]
    assert notices, everything
    assert all("firstrun_plugin.fresh_kernel" in s for s in notices[-2:]), everything
    # the time so far, kept up to date while the kernel compiles
    seconds = {re.search(r"(\d+) s, \d+ so far", s).group(1) for s in notices}
    assert len(seconds) >= 2, everything
    done = [k for k, s in enumerate(shown) if re.search(r"compiled \d+ numba kernels? in", s)]
    assert done, everything
    bars = [(k, s) for k, s in enumerate(shown) if re.search(r"\d+%\|", s)
            and "compiling" not in s]
    left = [k for k, s in bars if re.search(r"\[\d\d:\d\d<", s)]
    # no time left while compiling, nor right after: the bar that follows the compile has
    # none; then it comes, and it is sane (the run has about a second to go)
    assert left, everything
    assert left[0] > done[-1], everything
    first_after = next((s for k, s in bars if k > done[-1]), None)
    assert first_after is not None and "<" not in first_after, everything
    for k in left:
        remaining = re.search(r"<(\d\d):(\d\d)\]", shown[k])
        assert remaining and remaining.group(1) == "00", shown[k]
