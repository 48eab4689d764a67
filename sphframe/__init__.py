"""sphframe: a plugin-based incompressible SPH framework for free-surface flows.

Public API for users (:func:`run`) and plugin authors (base classes, parameters, the compiled
SPH operators in :mod:`sphframe.operators`, the hook marker :data:`hookimpl`).
"""

from . import jitcache

jitcache.install()  # before any kernel is defined: a stale numba cache never runs old code

from . import linalg, operators  # noqa: E402
from .api import RunResult, prepare, resume, run
from .errors import (CaseError, PluginError, PluginFailed, RunAborted, RunInterrupted,
                     RunStoppedAtOnce, StepFailed)
from .interfaces import (Boundary, BoundarySet, Context, Gauge, Operator,
                         RheologyLaw, Scheme, Writer)
from .kernels import Kernel
from .neighbours import NeighbourList
from .params import REQUIRED, Param
from .particles import DUMMY, FLUID, KIND_NAMES, WALL, Particles
from .plugins import Plugins, hookimpl
from .results import Run, open_run
from .sweeps import sweep

__version__ = "0.1.0"

__all__ = [
    "run", "resume", "prepare", "RunResult", "CaseError", "PluginError", "PluginFailed",
    "RunAborted", "RunInterrupted", "RunStoppedAtOnce", "StepFailed",
    "Boundary", "BoundarySet", "Context", "Operator", "RheologyLaw", "Scheme",
    "Writer", "Gauge",
    "Kernel", "NeighbourList", "Param", "REQUIRED", "Particles", "FLUID", "WALL", "DUMMY", "KIND_NAMES",
    "Plugins", "hookimpl", "linalg", "operators", "open_run", "Run", "sweep",
]
