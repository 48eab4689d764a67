"""Parameter sweeps on Dask (sphframe.sweep, `sphframe sweep`): the plan, the gathered
sweep.nc, a failing member, and a worker killed mid-member (the member resumes)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import sphframe
from sphframe import CaseError, checkpoint
from sphframe import sweeps
from sphframe.cli import main

# the paper's dam break, coarse and short: about a second a member
SMALL = {"particles.dx_m": 0.05, "time.end_s": 0.3, "output.writers": [],
         "output.interval_s": 0.1,
         "gauges.column": {"type": "pressure_probe", "x_m": 0.3, "y_m": 0.1}}


def test_plan_is_the_product_or_the_zip_in_the_order_given():
    pl = sweeps.plan({"particles.dx_m": [0.02, 0.01], "time.end_s": [1.0, 2.0, 3.0]})
    assert pl.dims == ["particles.dx_m", "time.end_s"]
    assert [m.index for m in pl.members] == [(i, j) for i in range(2) for j in range(3)]
    assert pl.members[5].values == {"particles.dx_m": 0.01, "time.end_s": 3.0}
    assert pl.members[5].folder == "005_dx_m=0.01_end_s=3.0"
    z = sweeps.plan({"steps.x.period_s": [1.0, 1.5], "steps.x.wave_height_m": [0.05, 0.1]},
                    zipped=True)
    assert z.dims == ["steps.x.period_s"]
    assert sweeps.plan({"particles.dx_m": np.array([0.02, 0.01])}).coords == {
        "particles.dx_m": [0.02, 0.01]}
    words = sweeps.plan({"rheology.law": ["newtonian", "bingham"]})
    assert [m.folder for m in words.members] == ["000_law=newtonian", "001_law=bingham"]
    assert [m.values for m in z.members] == [
        {"steps.x.period_s": 1.0, "steps.x.wave_height_m": 0.05},
        {"steps.x.period_s": 1.5, "steps.x.wave_height_m": 0.1}]


@pytest.mark.parametrize("vary, zipped, says", [
    ({}, False, "at least one --vary"),
    ({"a.b": []}, False, "non-empty list"),
    ({"a.b": 0.1}, False, "non-empty list"),
    ({"a.b": [1, 2], "c.d": [1]}, True, "as many values"),
    ({"a.b": [1, 1]}, False, "given twice"),
])
def test_bad_plans_are_refused_with_the_key(vary, zipped, says):
    with pytest.raises(CaseError, match=says):
        sweeps.plan(vary, zipped)


def test_shortcuts_expand_as_in_run_and_a_given_dt_is_a_fixed_step(tmp_path):
    """The sweep spells shortcuts out as sphframe.run does (one rule, in the api): a varied
    or set ``dt`` fixes the step in every member, unless time.step is given or varied."""
    _, base, pl, _ = sweeps._inputs("dam_break", {"dt": [1e-3, 2e-3]}, False, {"tf": 0.1},
                                    tmp_path / "a")
    assert pl.keys == ["time.dt_s"] and base == {"time.step": "fixed", "time.end_s": 0.1}
    _, base, _, _ = sweeps._inputs("dam_break", {"dx": [0.04, 0.02]}, False,
                                   {"dt": 1e-3, "time.step": "adaptive"}, tmp_path / "b")
    assert base == {"time.dt_s": 1e-3, "time.step": "adaptive"}
    _, base, pl, _ = sweeps._inputs("dam_break", {"dt": [1e-3, 2e-3], "time.step":
                                    ["fixed", "adaptive"]}, True, None, tmp_path / "c")
    assert base == {} and pl.keys == ["time.dt_s", "time.step"]


def test_values_parse_as_toml_or_as_bare_words():
    assert sweeps.parse_values("0.02,0.01,5e-3") == [0.02, 0.01, 0.005]
    assert sweeps.parse_values("newtonian,bingham") == ["newtonian", "bingham"]
    assert sweeps.parse_values("[1.0, 2.0],[3.0, 4.0]") == [[1.0, 2.0], [3.0, 4.0]]
    assert sweeps.parse_values("true,false") == [True, False]
    with pytest.raises(CaseError, match="not a list of values"):
        sweeps.parse_values("0.1,,0.2")


def test_a_misspelt_key_stops_the_sweep_before_anything_runs(tmp_path, capsys):
    # every member invalid: the sweep's own error, exit 2, nothing written
    rc = main(["sweep", "dam_break", "--vary", "particles.dxm=0.05,0.04",
               "--out", str(tmp_path / "s")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "particles.dxm" in err and "dx_m" in err
    assert not (tmp_path / "s").exists()
    # the sweep sets the members' folders and threads itself
    rc = main(["sweep", "dam_break", "--vary", "output.dir=a,b", "--out", str(tmp_path / "s")])
    assert rc == 2 and "set by the sweep" in capsys.readouterr().err
    rc = main(["sweep", "dam_break", "--vary", "time.end_s=0.1", "--workers", "0",
               "--out", str(tmp_path / "s")])
    assert rc == 2 and "--workers: value 0" in capsys.readouterr().err


@pytest.fixture(scope="module")
def four(tmp_path_factory):
    """2 x 2 members on a local cluster of 2 workers; the member with dt_s = 5e-4 and
    dt_min_s = 1e-3 fails on purpose (its first adaptive step is below the smallest
    allowed: the run stops at step 1)."""
    out = tmp_path_factory.mktemp("sweep") / "s"
    ds = sphframe.sweep("dam_break", {"time.dt_s": [5e-4, 2e-3], "time.dt_min_s": [1e-7, 1e-3]},
                        out=out, workers=2, overrides=SMALL, progress=False)
    return out, ds


def test_sweep_gathers_every_member_along_one_dimension_per_key(four):
    out, ds = four
    assert ds.status.dims == ("time.dt_s", "time.dt_min_s")
    assert list(ds["time.dt_s"].values) == [5e-4, 2e-3]
    assert list(ds["time.dt_min_s"].values) == [1e-7, 1e-3]
    assert ds.status.values.tolist() == [["completed", "aborted"], ["completed", "completed"]]
    # the failure is recorded with its cause, and did not stop the others
    err = ds.error.sel({"time.dt_s": 5e-4, "time.dt_min_s": 1e-3}).item()
    assert "time.dt_min_s" in err and "step 1" in err
    assert (ds.error.values == "").sum() == 3
    # summary.json's numbers and the gauges, on the sweep's dimensions, with their units
    assert ds.t_end_s.sel({"time.dt_min_s": 1e-7}).values.tolist() == [0.3, 0.3]
    assert ds.steps.sel({"time.dt_s": 5e-4, "time.dt_min_s": 1e-3}).item() == 1
    assert ds.pressure.dims == ("time.dt_s", "time.dt_min_s", "time", "probe")
    assert ds.pressure.attrs["units"] == "Pa" and ds.wall_s.attrs["units"] == "s"
    assert list(ds.probe.values) == ["buchner", "wall_floor", "column"]
    column = ds.pressure.sel(probe="column", time=0.1)
    assert np.isfinite(column.sel({"time.dt_min_s": 1e-7})).all()
    assert np.isnan(column.sel({"time.dt_s": 5e-4, "time.dt_min_s": 1e-3}))  # it stopped
    # the file is the returned Dataset
    with xr.open_dataset(out / "sweep.nc") as f:
        assert f.status.values.tolist() == ds.status.values.tolist()
        assert json.loads(f.attrs["varied_keys"]) == ["time.dt_s", "time.dt_min_s"]
        np.testing.assert_array_equal(f.pressure.values, ds.pressure.values)


def test_each_member_is_its_own_run_with_its_values(four):
    out, ds = four
    import tomllib
    for folder, dt, lo in [("000_dt_s=0.0005_dt_min_s=1e-07", 5e-4, 1e-7),
                           ("003_dt_s=0.002_dt_min_s=0.001", 2e-3, 1e-3)]:
        run = out / "members" / folder
        case = tomllib.loads((run / "case.toml").read_text())
        assert (case["time"]["dt_s"], case["time"]["dt_min_s"]) == (dt, lo)
        assert case["particles"]["dx_m"] == 0.05
        assert checkpoint.listing(run)
        # sweep.nc holds the member's own record
        with xr.open_dataset(run / "gauges.nc") as g:
            mine = ds.pressure.sel({"time.dt_s": dt, "time.dt_min_s": lo}).sel(time=g.time)
            np.testing.assert_array_equal(mine.values, g.pressure.values)
            assert len(g.time) == 31 and np.isfinite(g.pressure.sel(probe="column")).all()
        # members x threads = cores
        summary = json.loads((run / "summary.json").read_text())
        assert summary["threads"] == max(1, len(os.sched_getaffinity(0)) // 2), summary["threads"]


def test_the_same_sweep_again_reuses_its_completed_members(four, tmp_path):
    out, ds = four
    stamp = (out / "members" / "002_dt_s=0.002_dt_min_s=1e-07" / "summary.json").stat().st_mtime_ns
    again = sphframe.sweep("dam_break", {"time.dt_s": [5e-4, 2e-3],
                                         "time.dt_min_s": [1e-7, 1e-3]},
                           out=out, workers=1, overrides=SMALL, progress=False)
    assert again.status.values.tolist() == ds.status.values.tolist()
    # the folder alone gives the same records back
    regathered = sweeps.gather(out)
    assert regathered.status.values.tolist() == ds.status.values.tolist()
    np.testing.assert_array_equal(regathered.pressure.values, ds.pressure.values)
    assert (out / "members" / "002_dt_s=0.002_dt_min_s=1e-07" / "summary.json"
            ).stat().st_mtime_ns == stamp
    # another sweep in that folder is refused
    with pytest.raises(CaseError, match="holds another sweep"):
        sphframe.sweep("dam_break", {"time.dt_s": [1e-3]}, out=out, overrides=SMALL,
                       progress=False)


def test_cli_zip_sweep_one_dimension_and_exit_code(tmp_path, capsys):
    out = tmp_path / "z"
    rc = main(["sweep", "dam_break", "--zip", "--vary", "time.end_s=0.1,0.2",
               "--vary", "particles.dx_m=0.05,0.04", "--workers", "1",
               "--set", "output.writers=[]", "--set", "output.interval_s=0.1",
               "--out", str(out)])
    assert rc == 0
    err = capsys.readouterr().err
    assert "sweep: 2/2 done (0 failed), 0 running, 0 waiting" in err
    with xr.open_dataset(out / "sweep.nc") as ds:
        assert ds.status.dims == ("time.end_s",)
        assert ds["particles.dx_m"].dims == ("time.end_s",)
        assert ds["particles.dx_m"].values.tolist() == [0.05, 0.04]
        assert ds.dx_m.values.tolist() == [0.05, 0.04]
        assert ds.t_end_s.values.tolist() == [0.1, 0.2]


# ---------------------------------------------------------------- a worker lost mid-member
@pytest.mark.validation
def test_a_killed_worker_s_member_resumes_from_its_checkpoint(tmp_path):
    from distributed import Client, LocalCluster

    out = tmp_path / "k"
    over = {"particles.dx_m": 0.04, "output.writers": [], "output.interval_s": 0.1,
            "checkpoint.interval_s": 0.05}
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=":0")
    client = Client(cluster)
    target = out / "members" / "000_end_s=1.0"
    killed = {}

    def kill_when_checkpointed():
        # SIGKILL the worker running member 0 once it has checkpointed past its start
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not killed:
            steps = [int(p.stem.split("_")[1]) for p in checkpoint.listing(target)]
            if any(s > 0 for s in steps):
                for addr, keys in client.processing().items():
                    if any("000_end_s" in str(k) for k in keys):
                        pid = client.run(os.getpid, workers=[addr])[addr]
                        os.kill(pid, signal.SIGKILL)
                        killed["step"] = max(steps)
                        return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_when_checkpointed, daemon=True)
    killer.start()
    try:
        ds = sphframe.sweep("dam_break", {"time.end_s": [1.0, 0.4]}, out=out,
                            scheduler=cluster.scheduler_address, overrides=over,
                            progress=False)
    finally:
        killer.join(timeout=5)
        client.close()
        cluster.close()
    assert killed, "the member ended before a checkpoint past its start"
    assert ds.status.values.tolist() == ["completed", "completed"]
    summary = json.loads((target / "summary.json").read_text())
    assert summary["sessions"] == 2 and summary["t_end_s"] == pytest.approx(1.0)
    # the host's cores shared by its two workers' task threads
    assert summary["threads"] == max(1, len(os.sched_getaffinity(0)) // 2)
    records = json.loads((out / "sweep.json").read_text())["records"]
    assert records["000_end_s=1.0"]["how"] == "resumed"
    # its gauges run on from the checkpoint: every sample once, none lost
    with xr.open_dataset(target / "gauges.nc") as g:
        gt = g.time.values
    np.testing.assert_allclose(np.diff(gt), 0.01, atol=1e-9)
    assert gt[-1] == pytest.approx(1.0) and len(gt) == 101


def test_a_rerun_member_keeps_its_share_while_a_lost_worker_restarts():
    """A member rerun on the one worker left on a host, while the lost worker's nanny is
    restarting it, takes the share the sweep planned, not the whole host (CI saw 2 threads
    on 2 cores here before the plan was passed along)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        (host, alive), = sweeps._host_slots(client).items()
        cores = len(os.sched_getaffinity(0))
        assert alive == 1
        assert client.submit(sweeps._worker_threads, None, pure=False).result() == cores
        planned = {host: 2}   # two task threads on this host when the sweep began
        share = client.submit(sweeps._worker_threads, planned, pure=False).result()
        assert share == max(1, cores // 2)


def test_a_member_s_share_never_exceeds_numba_s_thread_limit(monkeypatch):
    """NUMBA_NUM_THREADS below the cores (usual on clusters) caps a member's threads, which
    would otherwise be refused as run.threads out of range and the member recorded invalid."""
    import numba

    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 1)
    assert sweeps._worker_threads() == 1   # not on a worker: one slot, capped cores
    from sphframe.threads import usable_cores
    assert usable_cores() == 1


def test_a_member_started_twice_runs_once_and_the_second_reuses_it(tmp_path):
    """Dask rerunning a member it thinks lost while the first process still runs it (a
    network partition): the second waits on the member's lock and then reuses the first's
    completed run instead of writing over it."""
    from sphframe.folderlock import FolderLock

    folder = tmp_path / "members" / "000_end_s=0.2"
    folder.parent.mkdir(parents=True)
    case = str(Path(sphframe.__file__).resolve().parents[1] / "cases" / "dam_break.toml")
    over = {"particles.dx_m": 0.04, "time.end_s": 0.2, "output.writers": []}
    first = FolderLock(folder.with_name(folder.name + sweeps.LOCK_SUFFIX),
                       heartbeat_s=0.05, stale_s=0.3, poll_s=0.02)
    first.acquire()
    second = {}
    t = threading.Thread(target=lambda: second.update(
        sweeps.run_member(case, over, str(folder), 1)), daemon=True)
    t.start()
    time.sleep(0.5)
    assert not folder.exists() and not second   # waiting, not writing
    ran = sweeps._run_member_locked(case, over, folder, 1, None)   # the first process
    stamp = (folder / "summary.json").stat().st_mtime_ns
    first.release()
    t.join(60)
    assert ran["status"] == "completed" and ran["how"] == "ran"
    assert second["status"] == "completed" and second["how"] == "reused"
    assert (folder / "summary.json").stat().st_mtime_ns == stamp
    assert not first.path.exists()


def test_the_resolution_study_example_reads_sweep_nc(tmp_path, capsys):
    """docs/examples/sweep_martin_moyce.py on a two-member sweep of martin_moyce: a table
    row and a curve per spacing, from sweep.nc alone."""
    import importlib.util

    out = tmp_path / "mm"
    sphframe.sweep("martin_moyce", {"particles.dx_m": [0.05, 0.03]}, out=out, workers=2,
                   overrides={"time.end_s": 0.34, "output.writers": []}, progress=False)
    path = Path(__file__).resolve().parents[1] / "docs" / "examples" / "sweep_martin_moyce.py"
    spec = importlib.util.spec_from_file_location("sweep_martin_moyce", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    example.main([str(out), "-o", str(tmp_path / "mm.png")])
    table = capsys.readouterr().out.splitlines()
    rows = [r for r in table if r.startswith("| 0.0")]
    assert [r.split("|")[1].strip() for r in rows] == ["0.05", "0.03"]
    # Martin & Moyce within 20 % at these coarse spacings, no member missing
    errors = [float(r.split("|")[4].strip().rstrip(" %")) for r in rows]
    assert all(0.0 < e < 20.0 for e in errors), errors
    assert (tmp_path / "mm.png").stat().st_size > 10_000


def test_dry_run_lists_and_checks_the_members_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "d"
    rc = main(["sweep", "dam_break", "--vary", "particles.dx_m=0.02,-1", "--dry-run",
               "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 2 and not out.exists()
    assert "sweep: 2 members (particles.dx_m)" in text
    assert "000_dx_m=0.02: particles.dx_m = 0.02\n  001_dx_m=-1:" in text
    assert "invalid:" in text and "must be > 0" in text and text.count("invalid:") == 1
    assert main(["sweep", "dam_break", "--vary", "particles.dx_m=0.02,0.01", "--dry-run",
                 "--out", str(out)]) == 0
    assert not out.exists()


def test_a_varied_gauge_position_is_gathered_on_the_sweep_s_dimension(tmp_path):
    ds = sphframe.sweep("dam_break", {"gauges.column.x_m": [0.3, 0.5]}, out=tmp_path / "g",
                        workers=1, overrides={**SMALL, "time.end_s": 0.05}, progress=False)
    assert ds.status.values.tolist() == ["completed", "completed"]
    assert ds.probe_x.dims == ("gauges.column.x_m", "probe")
    assert ds.probe_x.sel(probe="column").values.tolist() == [0.3, 0.5]
    assert ds.probe_x.sel(probe="buchner").values.tolist() == [3.22, 3.22]
    # the column's pressure differs where the probe moved, and each is its own member's
    p = ds.pressure.sel(probe="column").isel(time=-1).values
    assert np.all(np.isfinite(p)) and p[0] != p[1]
