"""``sphframe plot``: render a results folder to PNG, headless (matplotlib, Agg canvas).

Three plots:

* ``snapshots`` -- the particles at chosen times, fluid coloured by |velocity| [m/s];
* ``front`` -- the surge front of a dam break, Z = x_front/a against T = t sqrt(2 g/a), with
  the ideal (Ritter) front and optional experimental points (Martin & Moyce 1952);
* ``hydrostatic`` -- pressure against depth in the last frame, with rho0 g (H - y).

A results folder is what ``sphframe run`` writes: ``particles.pvd`` (the frame index),
``frames/particles_NNNNN.vtu``, ``case.toml`` (the resolved case), ``summary.json`` and
``run.log``. Every problem with the folder or a frame is a :class:`sphframe.CaseError` (exit
code 2 on the command line). The reading functions (:func:`read_frames`, :func:`read_frame`,
:func:`read_case`, :func:`front_series`, :func:`hydrostatic_profile`) need no matplotlib and
can be reused by tests and other plots.
"""

from __future__ import annotations

import math
import sys
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import CaseError
from .fileio import atomic_path
from .particles import FLUID

COLLECTION = "particles.pvd"
CASE_FILE = "case.toml"


# ------------------------------------------------------------------ reading results
def _results_dir(results_dir) -> Path:
    d = Path(results_dir)
    if not d.exists():
        raise CaseError(str(d), None, "no such results folder (write one with `sphframe run`)")
    if not d.is_dir():
        raise CaseError(str(d), None, "is a file, not a results folder written by `sphframe run`")
    return d


def read_case(results_dir) -> dict:
    """The resolved case (``case.toml``) of a results folder, as a dict."""
    d = _results_dir(results_dir)
    path = d / CASE_FILE
    if not path.is_file():
        raise CaseError(str(path), None, "missing: this folder was not written by `sphframe run`"
                                         " (every run writes its resolved case there)")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise CaseError(str(path), None, f"cannot read the resolved case: {e}") from None


def _case_value(case: dict, dotted: str, results_dir, check=None):
    """``case[a][b]...`` for ``"a.b"`` (with ``[0]`` list indices); a CaseError if missing."""
    node = case
    src = str(Path(results_dir) / CASE_FILE)
    for part in dotted.replace("[", ".[").split("."):
        try:
            node = node[int(part[1:-1])] if part.startswith("[") else node[part]
        except (KeyError, IndexError, TypeError, ValueError):
            raise CaseError(src, dotted, "missing from the resolved case") from None
    if check is not None and not check(node):
        raise CaseError(src, dotted, f"value {node!r} is not usable here")
    return node


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_vector(v) -> bool:
    return isinstance(v, list) and len(v) >= 2 and all(_is_number(x) for x in v)


def read_frames(results_dir) -> list[tuple[float, Path]]:
    """``[(t_s, path), ...]`` of the frames listed in ``particles.pvd``, by increasing time.

    A frame whose time does not exceed the previous one's (e.g. a ``last_good`` frame written
    at the time of the last regular frame) is left out, so times strictly increase.
    """
    d = _results_dir(results_dir)
    pvd = d / COLLECTION
    if not pvd.is_file():
        hint = ""
        try:
            writers = read_case(d).get("output", {}).get("writers")
            if isinstance(writers, list) and "vtu" not in writers:
                hint = (f": the run wrote no frames (output.writers = {writers}); "
                        "run it again with writers = [\"vtu\"]")
        except CaseError:
            pass
        raise CaseError(str(pvd), None, f"missing{hint or ': no frames to plot'}")
    try:
        root = ET.parse(pvd).getroot()
    except (ET.ParseError, OSError) as e:
        raise CaseError(str(pvd), None, f"not a readable ParaView collection: {e}") from None
    rows = []
    for n, ds in enumerate(root.iter("DataSet")):
        t, f = ds.get("timestep"), ds.get("file")
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise CaseError(str(pvd), None, f"DataSet {n} has timestep={t!r}, not a "
                                            "number") from None
        if not f or not math.isfinite(t):
            raise CaseError(str(pvd), None, f"DataSet {n} has no file or a non-finite time")
        rows.append((t, d / f))
    rows.sort(key=lambda r: r[0])            # stable: the first of equal times is kept
    out: list[tuple[float, Path]] = []
    for t, f in rows:
        if not out or t > out[-1][0]:
            out.append((t, f))
    if not out:
        raise CaseError(str(pvd), None, "lists no frames")
    return out


@dataclass
class Frame:
    """One particle frame: ``position`` (n, 3) [m] (z = 0 in 2-D), ``velocity`` (n, 3)
    [m/s], ``pressure`` [Pa], ``density`` [kg/m^3], ``kind`` (0 fluid, 1 wall, 2 dummy),
    ``id``; ``t_s`` its time [s] and ``path`` its file."""

    t_s: float
    path: Path
    position: np.ndarray
    velocity: np.ndarray
    pressure: np.ndarray
    density: np.ndarray
    kind: np.ndarray
    id: np.ndarray

    @property
    def fluid(self) -> np.ndarray:
        """Boolean mask of the fluid particles."""
        return self.kind == FLUID


def read_frame(path, t_s: float = float("nan")) -> Frame:
    """Read one ``.vtu`` frame with meshio; a missing or malformed file is a CaseError."""
    import meshio

    path = Path(path)
    if not path.is_file():
        raise CaseError(str(path), None, "missing frame file (listed in particles.pvd)")
    try:
        # the VTU reader itself: meshio.read() prints and calls sys.exit(1) on a bad file
        mesh = meshio.vtu.read(str(path))
    except Exception as e:          # meshio raises many kinds (ReadError, XML, zlib ...)
        raise CaseError(str(path), None, f"cannot read the frame: {type(e).__name__}: "
                                         f"{str(e).strip() or 'malformed file'}") from None
    pd = mesh.point_data
    n = len(mesh.points)
    missing = [k for k in ("velocity", "pressure", "density", "kind") if k not in pd]
    if missing:
        raise CaseError(str(path), None, f"frame lacks the point field(s) {', '.join(missing)}; "
                                         f"it has: {', '.join(pd) or '(none)'}")
    for k in ("velocity", "pressure", "density", "kind"):
        if len(pd[k]) != n:
            raise CaseError(str(path), None, f"field {k!r} has {len(pd[k])} values for {n} points")
    pts = np.zeros((n, 3))
    pts[:, : mesh.points.shape[1]] = mesh.points
    vel = np.zeros((n, 3))
    v = np.asarray(pd["velocity"], float).reshape(n, -1)
    vel[:, : v.shape[1]] = v
    ids = np.asarray(pd["id"]).ravel() if "id" in pd else np.arange(n)
    return Frame(float(t_s), path, pts, vel, np.asarray(pd["pressure"], float).ravel(),
                 np.asarray(pd["density"], float).ravel(),
                 np.asarray(pd["kind"]).ravel().astype(int), ids)


def _dim(case, results_dir) -> int:
    dim = _case_value(case, "particles.dim", results_dir, lambda v: v in (2, 3))
    return int(dim)


def front_series(results_dir) -> tuple[np.ndarray, np.ndarray]:
    """Surge-front position of every frame: ``(t_s, x_front_m)``.

    x_front = (largest x of the fluid particles) + dx/2 [m], with dx = ``particles.dx_m`` of the
    resolved case: the lattice is cell-centred, so the outermost particle stands dx/2 inside the
    fluid's edge. Times increase strictly.
    """
    d = _results_dir(results_dir)
    case = read_case(d)
    dx = _case_value(case, "particles.dx_m", d, lambda v: _is_number(v) and v > 0)
    frames = read_frames(d)
    t = np.empty(len(frames))
    x = np.empty(len(frames))
    for n, (tn, path) in enumerate(frames):
        f = read_frame(path, tn)
        if not f.fluid.any():
            raise CaseError(str(path), None, "frame has no fluid particles")
        t[n] = tn
        x[n] = f.position[f.fluid, 0].max() + 0.5 * dx
    return t, x


def _block0(case, results_dir):
    lo = _case_value(case, "fluid.blocks[0].lo_m", results_dir, _is_vector)
    hi = _case_value(case, "fluid.blocks[0].hi_m", results_dir, _is_vector)
    return np.asarray(lo, float), np.asarray(hi, float)


def hydrostatic_profile(results_dir) -> dict:
    """Pressure against depth in the last frame.

    Returns ``t_s``; ``depth_m`` = H - y and ``pressure_Pa`` of every fluid particle, where
    y is the vertical (last) coordinate and H the top of ``fluid.blocks[0]``; ``rho0_kg_m3``,
    ``g_m_s2`` (the downward component of gravity) and ``H_m``; and ``bottom_ratio`` = mean
    pressure of the bottom layer of fluid (particles less than dx/2 above the lowest one)
    over the hydrostatic value rho0 g (H - y) at their mean height (1 is perfect).
    """
    d = _results_dir(results_dir)
    case = read_case(d)
    dim = _dim(case, d)
    dx = _case_value(case, "particles.dx_m", d, lambda v: _is_number(v) and v > 0)
    rho0 = _case_value(case, "fluid.rho0_kg_m3", d, lambda v: _is_number(v) and v > 0)
    grav = _case_value(case, "physics.gravity_m_s2", d, _is_vector)
    g = max(0.0, -float(grav[-1]))
    if g == 0.0:
        raise CaseError(str(d / CASE_FILE), "physics.gravity_m_s2",
                        f"value {grav}: no downward gravity, so no hydrostatic pressure to plot")
    _, hi = _block0(case, d)
    top = float(hi[-1])
    t, path = read_frames(d)[-1]
    f = read_frame(path, t)
    fl = f.fluid
    if not fl.any():
        raise CaseError(str(path), None, "frame has no fluid particles")
    y = f.position[fl, dim - 1]
    p = f.pressure[fl]
    bottom = y < y.min() + 0.5 * dx
    expected = rho0 * g * (top - y[bottom].mean())
    ratio = float(p[bottom].mean() / expected) if expected > 0 else float("nan")
    return {"t_s": t, "depth_m": top - y, "pressure_Pa": p, "rho0_kg_m3": float(rho0),
            "g_m_s2": g, "H_m": top, "bottom_ratio": ratio, "frame": path}


def read_reference(path) -> tuple[np.ndarray, np.ndarray]:
    """Experimental points ``(T, Z)`` from a CSV file: two columns T,Z (comma, semicolon or
    whitespace separated); lines starting with ``#`` are comments, one header line of
    non-numbers is allowed."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise CaseError(str(path), None, "no such reference file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CaseError(str(path), None, f"cannot read the reference file: {e}") from None
    rows = []
    header_seen = False
    for n, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        cells = [c for c in s.replace(",", " ").replace(";", " ").split()]
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            if not rows and not header_seen:
                header_seen = True
                continue
            raise CaseError(str(path), None, f"line {n}: {s!r} is not two numbers T, Z") from None
        if len(vals) != 2 or not all(math.isfinite(v) for v in vals):
            raise CaseError(str(path), None, f"line {n}: {s!r} is not two numbers T, Z")
        rows.append(vals)
    if not rows:
        raise CaseError(str(path), None, "holds no data rows (expected lines 'T, Z')")
    a = np.asarray(rows)
    return a[:, 0], a[:, 1]


# ------------------------------------------------------------------ figures
def _figure(w_in: float, h_in: float):
    """A matplotlib Figure on an Agg canvas: no pyplot, no display, no global state."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w_in, h_in))
    FigureCanvasAgg(fig)
    return fig


def _save(fig, output, dpi: int) -> Path:
    out = Path(output)
    if out.is_dir():
        raise CaseError(str(out), None, "is a folder: give the PNG file to write, e.g. -o plot.png")
    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
    except OSError as e:
        raise CaseError(str(out), None, f"cannot write the PNG: {e.strerror or e}") from None
    return out


def _nearest(frames, wanted: float) -> int:
    times = np.array([t for t, _ in frames])
    return int(np.argmin(np.abs(times - wanted)))


def plot_snapshots(results_dir, output, times=None, dpi: int = 150) -> Path:
    """One panel per requested time [s] (the nearest frame; its time in the panel title),
    fluid coloured by |velocity| [m/s] with one shared colour bar, walls and dummies grey.
    Without ``times``: the first, middle and last frames."""
    d = _results_dir(results_dir)
    frames = read_frames(d)
    try:
        case = read_case(d)
        dim = _dim(case, d)
        dx = float(_case_value(case, "particles.dx_m", d, lambda v: _is_number(v) and v > 0))
    except CaseError:
        case, dim, dx = None, 2, None
    if times:
        picks = [(float(t), _nearest(frames, float(t))) for t in times]
    else:
        idx = sorted({0, (len(frames) - 1) // 2, len(frames) - 1})
        picks = [(None, i) for i in idx]
    loaded = {}
    for _, i in picks:
        if i not in loaded:
            loaded[i] = read_frame(frames[i][1], frames[i][0])
    vert = dim - 1
    allpos = np.concatenate([f.position for f in loaded.values()])
    lo = allpos[:, [0, vert]].min(axis=0)
    hi = allpos[:, [0, vert]].max(axis=0)
    if dx is None:
        dx = float(np.max(hi - lo)) / max(100.0, math.sqrt(len(allpos)))
    lo, hi = lo - dx, hi + dx
    span = np.maximum(hi - lo, 1e-12)
    vmax = max(float(np.linalg.norm(f.velocity[f.fluid], axis=1).max(initial=0.0))
               for f in loaded.values())
    vmax = vmax if vmax > 0 else 1e-12

    n = len(picks)
    wide = span[0] > 4.0 * span[1]   # a flume: one column of wide panels, as the paper's Fig. 4
    ncols = 1 if n == 1 or wide else (2 if span[0] <= 1.5 * span[1] or n > 3 else 1)
    ncols = min(ncols, n)
    nrows = math.ceil(n / ncols)
    panel_w = 12.0 if wide else 5.0
    panel_h = max(1.6, min(6.0, panel_w * span[1] / span[0])) + 0.6
    fig = _figure(panel_w * ncols + 1.2, panel_h * nrows)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    fig.subplots_adjust(left=0.08, right=0.86, bottom=0.08, top=0.92, hspace=0.45, wspace=0.25)
    sc = None
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_visible(False)
            continue
        asked, i = picks[k]
        f = loaded[i]
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        # marker diameter ~ 0.9 dx in points, from the axes' size on the page
        box = ax.get_position()
        w_pt = box.width * fig.get_figwidth() * 72.0
        h_pt = box.height * fig.get_figheight() * 72.0
        scale = min(w_pt / span[0], h_pt / span[1])          # points per metre
        s = max(0.3, (0.9 * dx * scale) ** 2)
        wall = ~f.fluid
        ax.scatter(f.position[wall, 0], f.position[wall, vert], s=s, c="0.6", marker="o",
                   linewidths=0, rasterized=True)
        speed = np.linalg.norm(f.velocity[f.fluid], axis=1)
        sc = ax.scatter(f.position[f.fluid, 0], f.position[f.fluid, vert], s=s, c=speed,
                        cmap="viridis", vmin=0.0, vmax=vmax, marker="o", linewidths=0,
                        rasterized=True)
        title = f"t = {f.t_s:.4g} s"
        if asked is not None and not math.isclose(asked, f.t_s, rel_tol=1e-6, abs_tol=1e-9):
            title += f" (nearest frame to {asked:g} s)"
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel(("z" if dim == 3 else "y") + " [m]")
    cax = fig.add_axes([0.89, 0.15, 0.02, 0.7])
    fig.colorbar(sc, cax=cax, label="|velocity| [m/s]")
    name = case["case"].get("name", d.name) if isinstance(case, dict) and "case" in case else d.name
    fig.suptitle(f"{name}: fluid coloured by speed, walls grey"
                 + (" (x-z projection)" if dim == 3 else ""), fontsize=11)
    return _save(fig, output, dpi)


def ritter_front(T, H0_m: float, a_m: float):
    """The ideal (Ritter 1892) dam-break front in Martin & Moyce's units.

    Over a dry, frictionless floor the front of a released column of height H0 moves at
    the constant speed 2 sqrt(g H0), so x_front(t) = a + 2 sqrt(g H0) t (the column's width a
    measured from the back wall). With Z = x_front/a and T = t sqrt(2 g/a), i.e.
    t = T sqrt(a/(2 g)):  Z = 1 + 2 sqrt(g H0) sqrt(a/(2 g)) T / a = 1 + sqrt(2 H0/a) T.
    g cancels; for H0 = 2a (Martin & Moyce's n^2 = 2) this is Z = 1 + 2T.
    """
    return 1.0 + math.sqrt(2.0 * H0_m / a_m) * np.asarray(T, float)


def plot_front(results_dir, output, reference=None, dpi: int = 150) -> Path:
    """Surge front Z = (x_front - x0)/a against T = t sqrt(2 g/a), with the ideal front.

    a and H0 are the width and height of ``fluid.blocks[0]`` and x0 its left edge (the back
    wall; 0 in the bundled cases, so Z = x_front/a); g = |physics.gravity_m_s2|.
    ``reference`` is a CSV of measured points (T, Z) to overlay.
    """
    d = _results_dir(results_dir)
    case = read_case(d)
    lo, hi = _block0(case, d)
    a = float(hi[0] - lo[0])
    H0 = float(hi[-1] - lo[-1])
    grav = _case_value(case, "physics.gravity_m_s2", d, _is_vector)
    g = float(np.linalg.norm(grav))
    if g == 0.0:
        raise CaseError(str(d / CASE_FILE), "physics.gravity_m_s2",
                        f"value {grav}: without gravity there is no surge front to scale")
    ref = read_reference(reference) if reference is not None else None
    t, x = front_series(d)
    T = t * math.sqrt(2.0 * g / a)
    Z = (x - lo[0]) / a
    fig = _figure(6.0, 4.5)
    ax = fig.add_subplot()
    Tmax = max(T.max(), ref[0].max() if ref is not None else 0.0)
    Tl = np.linspace(0.0, Tmax, 50)
    ax.plot(Tl, ritter_front(Tl, H0, a), "k--", lw=1,
            label=f"ideal (Ritter): Z = 1 + {math.sqrt(2 * H0 / a):.3g} T")
    if ref is not None:
        ax.plot(ref[0], ref[1], "o", mfc="none", mec="C3", label=f"reference ({Path(reference).name})")
    ax.plot(T, Z, "-", color="C0", marker=".", ms=4, label="sphframe")
    ax.set_xlabel(r"T = t $\sqrt{2g/a}$  [-]")
    ax.set_ylabel(r"Z = $x_{front}$ / a  [-]")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=9)
    name = case.get("case", {}).get("name", d.name)
    ax.set_title(f"{name}: surge front (a = {a:g} m, H0 = {H0:g} m, "
                 f"dx = {case['particles']['dx_m']:g} m)", fontsize=10)
    fig.tight_layout()
    return _save(fig, output, dpi)


def plot_hydrostatic(results_dir, output, dpi: int = 150) -> Path:
    """Pressure [Pa] against depth H - y [m] of the fluid in the last frame, with the
    hydrostatic line rho0 g (H - y); the title gives the bottom layer's pressure ratio."""
    d = _results_dir(results_dir)
    prof = hydrostatic_profile(d)
    depth, p = prof["depth_m"], prof["pressure_Pa"]
    fig = _figure(5.5, 4.5)
    ax = fig.add_subplot()
    ax.scatter(p, depth, s=6, c="C0", linewidths=0, label="fluid particles", rasterized=True)
    dl = np.linspace(min(0.0, depth.min()), depth.max(), 20)
    rho0, g = prof["rho0_kg_m3"], prof["g_m_s2"]
    ax.plot(rho0 * g * dl, dl, "k--", lw=1,
            label=rf"$\rho_0 g (H - y)$, $\rho_0$ = {rho0:g} kg/m$^3$, g = {g:g} m/s$^2$")
    ax.invert_yaxis()
    ax.set_xlabel("pressure [Pa]")
    ax.set_ylabel(f"depth below H = {prof['H_m']:g} m  [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title(f"t = {prof['t_s']:.4g} s: bottom-layer pressure / hydrostatic = "
                 f"{prof['bottom_ratio']:.4f}", fontsize=10)
    fig.tight_layout()
    return _save(fig, output, dpi)


def read_summary(results_dir) -> dict:
    """The run's summary.json as a dict (a CaseError naming the file if it is missing)."""
    import json
    d = _results_dir(results_dir)
    path = d / "summary.json"
    if not path.is_file():
        raise CaseError(str(path), None, "no summary.json: is this a finished `sphframe run` "
                                         "folder?")
    return json.loads(path.read_text())


def read_log(results_dir) -> dict:
    """run.log's columns as arrays, by their header names (``t_s``, ``vmax_m_s``, ...)."""
    d = _results_dir(results_dir)
    path = d / "run.log"
    if not path.is_file():
        raise CaseError(str(path), None, "no run.log: is this a `sphframe run` folder?")
    lines = path.read_text().splitlines()
    header = next((ln[1:].split() for ln in lines if ln.startswith("# step ")), None)
    rows = [ln.split() for ln in lines if ln and not ln.startswith("#")]
    if header is None or not rows:
        raise CaseError(str(path), None, "has no statistics lines")
    out = {}
    for k, name in enumerate(header):
        col = [r[k] for r in rows]
        try:
            out[name] = np.array(col, float)
        except ValueError:
            out[name] = np.array(col)
    return out


def plot_energy(results_dir, output, others=(), dpi: int = 150) -> Path:
    """E(t)/E0 of the fluid (kinetic + potential, from summary.json) for one run and any
    ``others`` on the same axes, labelled by case name and scheme."""
    fig = _figure(6.0, 3.8)
    ax = fig.add_subplot()
    for k, d in enumerate([results_dir, *others]):
        s = read_summary(d)
        case = read_case(d)
        e = s["energy"]
        label = (f"{s['case']} ({case.get('scheme', {}).get('name', '?')} scheme): "
                 f"max {e['max_E_over_E0']:.4f}")
        ax.plot(e["t_s"], e["E_over_E0"], f"C{k}-", lw=1.4, label=label)
    ax.axhline(1.0, color="k", lw=0.6, ls=":")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$E / E_0$ (fluid kinetic + potential)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, output, dpi)


def plot_vmax(results_dir, output, dpi: int = 150) -> Path:
    """Largest fluid speed over sqrt(g H) against time, from run.log (H: the first fluid
    block's height), on a log scale: how still a still tank is."""
    d = _results_dir(results_dir)
    case = read_case(d)
    log = read_log(d)
    lo, hi = _block0(case, d)
    H = float(hi[-1] - lo[-1])
    g = float(np.linalg.norm(_case_value(case, "physics.gravity_m_s2", d)))
    fig = _figure(6.0, 3.6)
    ax = fig.add_subplot()
    # a short run logs a few lines only: mark them, or a single line would draw nothing
    marker = "." if len(log["t_s"]) < 50 else None
    ax.semilogy(log["t_s"], log["vmax_m_s"] / np.sqrt(g * H), "C0-", lw=1.2, marker=marker)
    ax.axhline(1e-3, color="C3", lw=0.8, ls="--", label="0.1 % of $\\sqrt{gH}$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"max $|v|$ / $\sqrt{gH}$")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{case.get('case', {}).get('name', d.name)}: H = {H:g} m", fontsize=10)
    fig.tight_layout()
    return _save(fig, output, dpi)


# ------------------------------------------------------------------ command line
def read_gauges(results_dir):
    """The run's ``gauges.nc`` as a loaded ``xarray.Dataset`` (:attr:`sphframe.Run.gauges`; a
    CaseError naming the file if it is missing or unreadable)."""
    from .results import open_run
    with open_run(_results_dir(results_dir)) as run:
        return run.gauges.load()


def plot_gauges(results_dir, output, dpi: int = 150) -> Path:
    """Surface elevation eta(t) [m] at every elevation gauge, one panel each; where the record
    holds a paddle's position (``paddle_x`` with its ``rest_x_m`` and ``water_depth_m``),
    linear theory's elevation for that paddle motion at the gauge's distance from it
    (:func:`sphframe.analysis.linear_elevation`) on the same axes."""
    from . import analysis
    ds = read_gauges(results_dir)
    if "eta" not in ds:
        raise CaseError(str(_results_dir(results_dir) / "gauges.nc"), None,
                        "no elevation gauges (type = \"elevation\") to plot")
    t = ds["time"].values
    paddle = ds["paddle_x"] if "paddle_x" in ds else None
    if paddle is not None and not {"rest_x_m", "water_depth_m"} <= set(paddle.attrs):
        paddle = None   # a record from before the paddle wrote its rest position and depth
    n = ds.sizes["gauge"]
    fig = _figure(8.0, 1.9 * n + 0.8)
    axes = [fig.add_subplot(n, 1, k + 1) for k in range(n)]
    for k, ax in enumerate(axes):
        g = ds["gauge"].values[k]
        x = float(ds["gauge_x"].values[k])
        ax.plot(t, ds["eta"].values[:, k], "-", color="C0", lw=1.2, label="sphframe")
        if paddle is not None and len(t) > 2:
            rest = float(paddle.attrs["rest_x_m"])
            depth = float(paddle.attrs["water_depth_m"])
            lin = analysis.linear_elevation(t, paddle.values, x - rest, depth)
            ax.plot(t, lin, "k--", lw=1, label="linear theory (recorded paddle motion)")
        ax.set_ylabel("eta [m]")
        ax.set_title(f"{g}: x = {x:g} m", fontsize=9, loc="left")
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(fontsize=8, loc="upper left")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return _save(fig, output, dpi)


def main(args) -> int:
    """``sphframe plot {snapshots,front,hydrostatic,energy,vmax,gauges} RESULTS -o OUT.png``."""
    what = args.what
    times = getattr(args, "times", None)
    reference = getattr(args, "reference", None)
    dpi = getattr(args, "dpi", None) or 150
    if times and what != "snapshots":
        raise CaseError("--times", None, f"applies to `plot snapshots` only, not `plot {what}`")
    if reference is not None and what != "front":
        raise CaseError("--reference", None, f"applies to `plot front` only, not `plot {what}`")
    others = getattr(args, "compare", None) or []
    if others and what != "energy":
        raise CaseError("--compare", None, f"applies to `plot energy` only, not `plot {what}`")
    if dpi <= 0:
        raise CaseError("--dpi", None, f"value {dpi} must be > 0")
    if what == "snapshots":
        out = plot_snapshots(args.results, args.output, times, dpi)
    elif what == "front":
        out = plot_front(args.results, args.output, reference, dpi)
    elif what == "hydrostatic":
        out = plot_hydrostatic(args.results, args.output, dpi)
    elif what == "energy":
        out = plot_energy(args.results, args.output, others, dpi)
    elif what == "vmax":
        out = plot_vmax(args.results, args.output, dpi)
    elif what == "gauges":
        out = plot_gauges(args.results, args.output, dpi)
    else:                                   # argparse's choices prevent this
        raise CaseError("plot", None, f"unknown plot {what!r}")
    print(f"sphframe: wrote {out}", file=sys.stderr)
    return 0
