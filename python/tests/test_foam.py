"""The Python package against the command line it shares its engine with."""

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy
import pytest

import foam

ROOT = Path(__file__).resolve().parents[2]
SMALL = {
    "system": {"n_bubbles": 36},
    "shear": {"rate": 1e-2, "strain": 0.3, "transient": 0.1},
    "output": {"trajectory_interval": 0.1},
}


def foam_binary() -> str:
    """The CLI built from the same source (`cargo build --release`), or FOAM_BIN."""
    path = os.environ.get("FOAM_BIN", str(ROOT / "target" / "release" / "foam"))
    if not Path(path).is_file():
        pytest.skip(f"no foam binary at {path} (cargo build --release, or set FOAM_BIN)")
    return path


def test_a_bad_value_is_refused_with_the_key_and_its_range():
    with pytest.raises(ValueError, match=r"system\.phi = 0 is out of range: must be in \(0, 2\]"):
        foam.config(system={"phi": 0})
    with pytest.raises(ValueError, match="rat"):
        foam.config(shear={"rat": 1e-3})
    with pytest.raises(ValueError, match=r"shear\.aqs_step belongs to shear\.protocol"):
        foam.config(shear={"aqs_step": 1e-4})
    with pytest.raises(TypeError, match="system.n_bubbles"):
        foam.config(system={"n_bubbles": [1, 2]})


def test_sections_merge_key_by_key():
    cfg = foam.config(SMALL, system={"seed": 2}).to_dict()
    assert cfg["system"]["n_bubbles"] == 36 and cfg["system"]["seed"] == 2


def test_the_config_is_the_clis():
    cfg = foam.config(shear={"protocol": "aqs"})
    d = cfg.to_dict()
    # dependent defaults follow the protocol, as with --set
    assert d["dynamics"]["background_drag"] == 1e-3
    assert d["shear"]["aqs_step"] == 1e-4
    assert foam.Config.from_toml(cfg.toml) == cfg
    out = subprocess.run(
        [foam_binary(), "config"], check=True, capture_output=True, text=True
    ).stdout
    assert foam.Config.from_toml(out) == foam.config()


def test_a_run_writes_the_clis_run_folder_byte_for_byte(tmp_path):
    # both into the same path (config.toml records it), one after the other
    out = tmp_path / "run"
    result = foam.run(foam.config(SMALL), out=out)
    py = tmp_path / "py"
    out.rename(py)
    sets = []
    for section, keys in SMALL.items():
        for key, value in keys.items():
            sets += ["--set", f"{section}.{key}={value!r}"]
    subprocess.run([foam_binary(), "run", "-q", "--out", str(out)] + sets, check=True)
    cli = out
    for name in [
        "config.toml",
        "start.csv",
        "final.csv",
        "timeseries.csv",
        "drops.csv",
        "t1.csv",
        "events.csv",
        "trajectory.gsd",
    ]:
        assert (py / name).read_bytes() == (cli / name).read_bytes(), name
    assert result.summary["status"] == "completed"
    assert result.dir == out


def test_tables_are_dataframes_with_pandas_and_arrays_without(monkeypatch):
    pandas = pytest.importorskip("pandas")
    result = foam.run(SMALL)
    assert result.dir is None
    assert isinstance(result.timeseries, pandas.DataFrame)
    assert list(result.timeseries.columns)[:3] == ["t", "strain", "energy"]
    assert result.summary["units"]["timeseries.csv"]["t"] == "tau_d"
    monkeypatch.setitem(sys.modules, "pandas", None)
    plain = foam.run(SMALL)
    assert isinstance(plain.timeseries, dict)
    assert numpy.array_equal(
        plain.timeseries["energy"], result.timeseries["energy"].to_numpy()
    )
    assert plain.drops["counted"].dtype == bool


def test_a_stepped_simulation_is_the_run(tmp_path):
    result = foam.run(SMALL, out=tmp_path / "run")
    sim = foam.Simulation(SMALL)
    assert sim.strain == 0.0
    sim.run_until(0.2)
    assert sim.strain == pytest.approx(0.2)
    sim.run_until(0.4)
    last = result.timeseries.iloc[-1] if hasattr(result.timeseries, "iloc") else None
    energy = float(last["energy"]) if last is not None else result.timeseries["energy"][-1]
    assert sim.energy == energy  # bit for bit: the same steps
    pos = sim.positions
    assert pos.shape == (36, 2) and sim.radii.shape == (36,)
    pos[0, 0] = 1e9  # a copy: the simulation does not see it
    assert sim.positions[0, 0] != 1e9
    c = sim.contacts
    assert c.shape[1] == 2 and (c[:, 0] < c[:, 1]).all()
    assert set(numpy.unique(sim.kinds)) <= {0, 1, 2}
    assert sim.counters["accepted"] > 0
    assert sim.e_b == pytest.approx(result.summary["e_b"], rel=1e-12)


def test_a_failed_run_raises_with_its_diagnosis(tmp_path):
    bad = {"system": {"n_bubbles": 36}, "integrator": {"max_steps": 3}}
    with pytest.raises(RuntimeError, match="integrat"):
        foam.run(bad, out=tmp_path / "run")
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "failed"


def test_ctrl_c_checkpoints_raises_and_resumes(tmp_path):
    long = {
        "system": {"n_bubbles": 100},
        "shear": {"rate": 1e-2, "strain": 300.0, "transient": 0.0},
        "output": {"checkpoint_interval": 100.0, "trajectory_interval": 0.0},
    }
    out = tmp_path / "run"
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            foam.run(long, out=out)
    finally:
        timer.cancel()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert (out / "checkpoint.json").is_file()
    # the stop is withdrawn for the next run: the resumed one ends
    done = foam.resume(out)
    assert done.summary["status"] == "completed"
    assert done.summary["strain_measured"] == pytest.approx(300.0)


def test_analyze_pools_seeds_as_the_cli_does(tmp_path):
    dirs = []
    for seed in (1, 2):
        d = tmp_path / f"s{seed}"
        foam.run(foam.config(SMALL, system={"seed": seed}), out=d)
        dirs.append(d)
    a = foam.analyze(dirs, out=tmp_path / "an")
    subprocess.run(
        [foam_binary(), "analyze", *map(str, dirs), "--out", str(tmp_path / "cli")],
        check=True,
        capture_output=True,
    )
    assert (tmp_path / "an" / "analysis.json").read_bytes() == (
        tmp_path / "cli" / "analysis.json"
    ).read_bytes()
    assert len(a.report["runs"]) == 2 and a.report["n_bubbles"] == 36
    assert hasattr(a, "rates") and hasattr(a, "p_delta_e")
    with pytest.raises(ValueError, match="unexpected argument"):
        foam.cli("analyze", "--no-such-flag")
    with pytest.raises(RuntimeError):
        foam.analyze([tmp_path / "missing"])


def test_a_rheology_workflow_returns_its_result(tmp_path):
    curve = foam.rheology.flow_curve(
        tmp_path / "fc",
        phi=0.95,
        rates=[1e-2, 2e-2, 5e-2, 1e-1],
        n_bubbles=36,
        strain=0.5,
        seeds=1,
    )
    assert (tmp_path / "fc" / "flow_curve.json").is_file()
    assert len(curve["table"]) == 4


def test_progress_is_reported_and_its_exception_stops_the_run(tmp_path):
    seen = []
    foam.run(SMALL, progress=lambda strain, total: seen.append((strain, total)))
    assert seen and seen[-1][0] == pytest.approx(0.4) and seen[-1][1] == pytest.approx(0.4)
    assert all(b[0] >= a[0] for a, b in zip(seen, seen[1:]))

    def fail(strain, total):
        if strain > 0.1:
            raise ValueError("stop here")

    with pytest.raises(ValueError, match="stop here"):
        foam.run(SMALL, out=tmp_path / "stopped", progress=fail)


def test_a_start_file_per_bubble_arrays_and_a_panic(tmp_path):
    result = foam.run(SMALL, out=tmp_path / "run")
    sim = foam.Simulation(SMALL, start=tmp_path / "run" / "final.csv")
    e = sim.bubble_energies
    assert e.shape == (36,) and e.sum() == pytest.approx(sim.energy, rel=1e-12)
    sim.run_until(0.05)
    assert sim.power.shape == (36,)
    assert result.summary["status"] == "completed"
    with pytest.raises(BaseException, match="a test panic") as caught:
        foam._foam._panic("a test panic")
    assert type(caught.value).__name__ == "PanicException"


def test_the_rate_changes_between_stretches():
    sim = foam.Simulation(SMALL)
    sim.run_until(0.1)
    t1 = sim.t
    sim.set_rate(2e-2)
    sim.run_until(0.2)
    assert sim.strain == pytest.approx(0.2)
    assert sim.t - t1 == pytest.approx(0.1 / 2e-2)
    with pytest.raises(ValueError, match="rate = -1"):
        sim.set_rate(-1.0)
    sim.run_until_time(sim.t + 2.5)  # by time: strain 2e-2 x 2.5 more
    assert sim.strain == pytest.approx(0.25)


def test_a_saved_simulation_continues_bit_for_bit(tmp_path):
    a = foam.Simulation(SMALL)
    a.run_until(0.1)
    a.save(tmp_path / "sim.checkpoint")
    a.run_until(0.3)
    b = foam.Simulation.load(tmp_path / "sim.checkpoint")
    assert b.strain == pytest.approx(0.1)
    b.run_until(0.3)
    assert b.energy == a.energy and numpy.array_equal(b.positions, a.positions)
    assert b.counters == a.counters
    (tmp_path / "bad").write_text("not a checkpoint")
    with pytest.raises(ValueError, match="checkpoint"):
        foam.Simulation.load(tmp_path / "bad")
