"""foam: sheared two-dimensional wet foams in Durian's bubble model (Tewari et al., Phys.
Rev. E 60, 4385 (1999)), from Python.

The engine is the Rust library of the `foam` command line, so a configuration is
validated by the same code (the same messages, raised as ``ValueError``), a run writes
the same run folder, byte for byte, and a ``Simulation`` steps the same engine. The model,
its units (lengths in the mean radius <R>, energies in F0 <R>, times in tau_d = b / k) and
every file's columns are defined in the repository's docs/MODEL.md.

    import foam
    cfg = foam.config(system={"n_bubbles": 64}, shear={"rate": 1e-2, "strain": 1.0})
    result = foam.run(cfg)                  # or foam.run(cfg, out="runs/a")
    result.timeseries["energy"]             # a pandas Series (numpy arrays without pandas)
    sim = foam.Simulation(cfg)
    sim.run_until(0.5)
    sim.positions                           # numpy array (N, 2), a copy
"""

from __future__ import annotations

import csv
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Dict, Iterable, Mapping, Optional, Union

import numpy

from . import _foam

__all__ = [
    "Config",
    "config",
    "run",
    "resume",
    "load",
    "Result",
    "Simulation",
    "cli",
    "analyze",
    "Analysis",
    "rheology",
]


def _toml_value(value: Any, key: str) -> str:
    """A Python value as a TOML value, for `section.key=value`."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    raise TypeError(
        f"{key}: a number, a bool or a string, not {type(value).__name__}"
    )


class Config:
    """A validated run configuration (the resolved TOML of `foam config`).

    Build it with :func:`config` (sections as keyword arguments or a dict), from a TOML
    file (``Config.load(path)``) or TOML text (``Config.from_toml(text)``). Invalid keys
    or values raise ``ValueError`` naming the key and its allowed range.
    """

    def __init__(self, toml: str):
        self.toml = _foam.resolve_config(toml)

    @classmethod
    def from_toml(cls, text: str, overrides: Iterable[str] = ()) -> "Config":
        """From TOML text with `section.key=value` overrides (as `--set`)."""
        return cls(_foam.resolve_config(text, list(overrides)))

    @classmethod
    def load(cls, path: Union[str, os.PathLike], **sections: Mapping[str, Any]) -> "Config":
        """From a TOML file, with sections of overrides as in :func:`config`."""
        text = Path(path).read_text()
        return cls.from_toml(text, _overrides(sections))

    def to_dict(self) -> Dict[str, Any]:
        """The resolved configuration as nested dicts."""
        try:
            import tomllib
        except ModuleNotFoundError:  # Python < 3.11
            import tomli as tomllib  # type: ignore[no-redef]
        return tomllib.loads(self.toml)

    def __repr__(self) -> str:
        return f"foam.Config({self.toml!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Config) and other.toml == self.toml


def _overrides(sections: Mapping[str, Mapping[str, Any]]) -> list:
    out = []
    for section, keys in sections.items():
        if not isinstance(keys, Mapping):
            raise TypeError(f"{section}: a dict of keys, not {type(keys).__name__}")
        for key, value in keys.items():
            name = f"{section}.{key}"
            out.append(f"{name}={_toml_value(value, name)}")
    return out


def config(
    base: Optional[Mapping[str, Mapping[str, Any]]] = None, **sections: Mapping[str, Any]
) -> Config:
    """A configuration from the defaults with the keys given, by section:

        foam.config(system={"n_bubbles": 64}, shear={"protocol": "aqs"})
        foam.config({"dynamics": {"dissipation": "local"}})
        foam.config(base, system={"seed": 2})   # base's keys, the seed changed

    Keys whose default depends on others (the integrator, its tolerance, the background
    drag) follow them, as with `foam run --set`.
    """
    merged: Dict[str, Dict[str, Any]] = {}
    for source in (base or {}, sections):
        for section, keys in source.items():
            if not isinstance(keys, Mapping):
                raise TypeError(f"{section}: a dict of keys, not {type(keys).__name__}")
            merged.setdefault(section, {}).update(keys)
    return Config.from_toml("", _overrides(merged))


def _as_config(cfg: Union[Config, Mapping, str, os.PathLike, None]) -> Config:
    if cfg is None:
        return config()
    if isinstance(cfg, Config):
        return cfg
    if isinstance(cfg, Mapping):
        return config(cfg)
    return Config.load(cfg)


def _table(path: Path):
    """A run folder's CSV table as a pandas DataFrame, or a dict of numpy arrays without
    pandas (numbers as float, flags as bool; the columns of docs/MODEL.md §9)."""
    try:
        import pandas
    except ModuleNotFoundError:
        pandas = None
    if not path.is_file():
        return None
    if pandas is not None:
        return pandas.read_csv(path, comment="#")
    with path.open() as f:
        reader = csv.reader(line for line in f if not line.startswith("#"))
        names = next(reader)
        rows = list(reader)
    columns = list(zip(*rows)) if rows else [() for _ in names]
    out = {}
    for name, values in zip(names, columns):
        if name == "counted" or (values and all(v in ("true", "false") for v in values)):
            out[name] = numpy.array([v == "true" for v in values], dtype=bool)
        else:
            out[name] = numpy.array([float(v) if v else numpy.nan for v in values], dtype=float)
    return out


class Result:
    """A finished run: its summary and tables (pandas DataFrames when pandas is installed,
    dicts of numpy arrays when not). Units as in docs/MODEL.md §9 and ``summary["units"]``.
    """

    def __init__(self, folder: Path, keep: bool):
        folder = Path(folder)
        self.dir: Optional[Path] = folder if keep else None
        self.summary: Dict[str, Any] = json.loads((folder / "summary.json").read_text())
        self.timeseries = _table(folder / "timeseries.csv")
        self.drops = _table(folder / "drops.csv")
        self.t1 = _table(folder / "t1.csv")
        self.events = _table(folder / "events.csv")
        self.aqs = _table(folder / "aqs.csv")
        self.config = Config((folder / "config.toml").read_text())

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"foam.Result({s['n_bubbles']} bubbles, status {s['status']}, "
            f"E_b = {s['e_b']:.4e}, {s['drops_counted']} drops, {s['t1_counted']} T1s)"
        )


def _progress(progress: Any):
    """A callable ``(strain, total)`` for ``progress``: ``True`` gives a tqdm bar (text
    lines every tenth without tqdm), a callable is used as it is."""
    if progress is None or progress is False:
        return None, None
    if callable(progress):
        return progress, None
    try:
        from tqdm.auto import tqdm

        bar = tqdm(total=1.0, unit="strain", bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f}")

        def update(strain: float, total: float) -> None:
            bar.total = total
            bar.n = min(strain, total)
            bar.refresh()

        return update, bar
    except ModuleNotFoundError:
        state = {"next": 0.1}

        def report(strain: float, total: float) -> None:
            if strain >= state["next"] * total:
                print(f"strain {strain:.3f} / {total}")
                state["next"] += 0.1

        return report, None


def run(
    cfg: Union[Config, Mapping, str, os.PathLike, None] = None,
    out: Union[str, os.PathLike, None] = None,
    force: bool = False,
    progress: Any = None,
) -> Result:
    """Runs a configuration to its end and returns its :class:`Result`.

    With ``out`` it writes the run folder there, the same files as
    ``foam run --out OUT`` (``force``: over a run already there); without, in a
    temporary folder that is removed. The GIL is released while the run computes; Ctrl-C
    stops it at the next accepted step after a checkpoint (``resume(out)`` continues) and
    raises ``KeyboardInterrupt``. A failed run raises ``RuntimeError`` with its diagnosis;
    its folder keeps what it wrote. ``progress``: ``True`` for a progress bar (tqdm, in
    notebooks too), or a callable ``(strain, total)`` called at every accepted state.
    """
    c = _as_config(cfg)
    callback, bar = _progress(progress)
    try:
        if out is None:
            with tempfile.TemporaryDirectory(prefix="foam-") as tmp:
                folder = Path(tmp) / "run"
                _foam.run(c.toml, str(folder), force, callback)
                return Result(folder, keep=False)
        _foam.run(c.toml, str(out), force, callback)
        return Result(Path(out), keep=True)
    finally:
        if bar is not None:
            bar.close()


def resume(out: Union[str, os.PathLike], progress: Any = None) -> Result:
    """Continues the interrupted run in ``out`` from its checkpoint (`foam run --resume`)."""
    callback, bar = _progress(progress)
    try:
        _foam.resume(str(out), callback)
    finally:
        if bar is not None:
            bar.close()
    return Result(Path(out), keep=True)


def load(run_dir: Union[str, os.PathLike]) -> Result:
    """The summary and tables of a run folder written by `foam run` or :func:`run`."""
    return Result(Path(run_dir), keep=True)


class Simulation:
    """A simulation in memory, stepped from Python: the configuration's foam, packed at
    strain 0, sheared by its protocol. Arrays are numpy copies (changing them changes
    nothing in the simulation).

        sim = foam.Simulation(foam.config(system={"n_bubbles": 64}))
        sim.run_until(0.2)
        sim.energy, sim.positions, sim.contacts
    """

    def __init__(
        self,
        cfg: Union[Config, Mapping, str, os.PathLike, None] = None,
        start: Union[str, os.PathLike, None] = None,
    ):
        """The configuration's foam, packed; or the configuration file ``start``
        (a run folder's ``start.csv`` or ``final.csv``) as given."""
        self.config = _as_config(cfg)
        self._sim = _foam.Simulation(
            self.config.toml, None if start is None else os.fspath(start)
        )

    def run_until(self, strain: float) -> None:
        """Advances until the imposed strain reaches ``strain`` (a state lands on it)."""
        self._sim.run_until(float(strain))

    def run_until_time(self, t: float) -> None:
        """Advances until time ``t`` (units tau_d): exactly onto it at a constant rate or
        under oscillation, to the first state at or after it otherwise."""
        self._sim.run_until_time(float(t))

    def step(self, until: float) -> None:
        """One accepted step, landing no later than strain ``until``."""
        self._sim.step(float(until))

    def save(self, path: Union[str, os.PathLike]) -> None:
        """Writes the simulation to a checkpoint file; :meth:`load` continues it bit for
        bit."""
        self._sim.save(os.fspath(path))

    @classmethod
    def load(cls, path: Union[str, os.PathLike]) -> "Simulation":
        """The simulation a checkpoint file of :meth:`save` holds (``ValueError`` for a
        file that does not read or does not fit)."""
        sim = cls.__new__(cls)
        sim._sim = _foam.Simulation.load(os.fspath(path))
        sim.config = None
        return sim

    def set_rate(self, rate: float) -> None:
        """Shears at ``rate`` (units 1/tau_d) from now on; the strain continues."""
        self._sim.set_rate(float(rate))

    @property
    def t(self) -> float:
        """Time since shearing started (units tau_d)."""
        return self._sim.t

    @property
    def strain(self) -> float:
        """The imposed strain."""
        return self._sim.strain

    @property
    def positions(self) -> numpy.ndarray:
        """Bubble centres, shape (N, 2), x unwrapped (units <R>)."""
        return numpy.array(self._sim.positions, dtype=float).reshape(-1, 2)

    @property
    def radii(self) -> numpy.ndarray:
        """Radii (units <R>)."""
        return numpy.array(self._sim.radii, dtype=float)

    @property
    def kinds(self) -> numpy.ndarray:
        """0 interior, 1 bottom plate, 2 top plate."""
        return numpy.array(self._sim.kinds, dtype=numpy.uint32)

    @property
    def contacts(self) -> numpy.ndarray:
        """Overlapping pairs, shape (M, 2), i < j."""
        return numpy.array(self._sim.contacts, dtype=numpy.uint32).reshape(-1, 2)

    @property
    def energy(self) -> float:
        """Elastic energy E (units F0 <R>)."""
        return self._sim.energy

    @property
    def stress_xy(self) -> float:
        """Shear stress (units F0/<R>)."""
        return self._sim.stress_xy

    @property
    def bubble_energies(self) -> numpy.ndarray:
        """Each bubble's elastic energy, half of each of its pairs' (units F0 <R>)."""
        return numpy.array(self._sim.bubble_energies, dtype=float)

    @property
    def power(self) -> numpy.ndarray:
        """Each bubble's non-affine power F_i . (v_i - gamma_dot y_i x) (F0 <R>/tau_d)."""
        return numpy.array(self._sim.power, dtype=float)

    @property
    def e_b(self) -> float:
        """E_b = <E>/N_bub over the measured part so far (0 before it)."""
        return self._sim.e_b

    @property
    def drops(self) -> Dict[str, numpy.ndarray]:
        """The energy drops so far: start_strain, end_strain, delta_e, n_changed, counted."""
        rows = self._sim.drops
        names = ["start_strain", "end_strain", "delta_e", "n_changed", "counted"]
        cols = list(zip(*rows)) if rows else [[] for _ in names]
        return {n: numpy.array(c) for n, c in zip(names, cols)}

    @property
    def counters(self) -> Dict[str, int]:
        """Accepted and rejected steps, right-hand-side evaluations."""
        a, r, e = self._sim.counters
        return {"accepted": a, "rejected": r, "rhs_evaluations": e}


def cli(*args: Union[str, os.PathLike]) -> None:
    """Runs a command of the `foam` binary in this process, with the same code, files and
    messages: ``foam.cli("sweep", "sweep.toml", "--jobs", "2")``. Ctrl-C stops it (runs
    checkpoint first) and raises ``KeyboardInterrupt``; a bad argument raises
    ``ValueError`` with clap's message, a failure ``RuntimeError``."""
    _foam.cli([os.fspath(a) for a in args])


def _flags(options: Mapping[str, Any]) -> list:
    """Keyword options as the binary's flags: ``n_bubbles=64`` -> ``--n-bubbles 64``,
    lists joined by commas, ``True`` as a bare flag, ``sets={"shear.rate": 1e-2}`` as
    ``--set`` pairs."""
    out = []
    for key, value in options.items():
        if value is None or value is False:
            continue
        if key == "sets":
            for k, v in dict(value).items():
                out += ["--set", f"{k}={_toml_value(v, k)}"]
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            out.append(flag)
        elif isinstance(value, (list, tuple)):
            out += [flag, ",".join(repr(v) if isinstance(v, float) else str(v) for v in value)]
        else:
            out += [flag, os.fspath(value) if isinstance(value, os.PathLike) else str(value)]
    return out


class Analysis:
    """The pooled statistics of `foam analyze` (docs/MODEL.md §7): ``report`` is its
    analysis.json, and each of its tables (``p_delta_e``, ``p_n``, ``scatter``, ``rates``,
    ...) a DataFrame (dict of arrays without pandas)."""

    def __init__(self, folder: Path):
        self.dir = Path(folder)
        self.report: Dict[str, Any] = json.loads((self.dir / "analysis.json").read_text())
        for path in sorted(self.dir.glob("*.csv")):
            setattr(self, path.stem, _table(path))

    def __repr__(self) -> str:
        return f"foam.Analysis({self.dir})"


def analyze(
    run_dirs: Iterable[Union[str, os.PathLike]],
    out: Union[str, os.PathLike, None] = None,
    **options: Any,
) -> Analysis:
    """Pools run folders of one parameter set (seeds) as `foam analyze` does; with
    ``out`` its files are kept there, without in a temporary folder."""
    dirs = [os.fspath(d) for d in run_dirs]
    if out is None:
        with tempfile.TemporaryDirectory(prefix="foam-analysis-") as tmp:
            cli("analyze", *dirs, "--out", tmp, *_flags(options))
            a = Analysis(Path(tmp))
            a.dir = None  # type: ignore[assignment]
            return a
    cli("analyze", *dirs, "--out", os.fspath(out), *_flags(options))
    return Analysis(Path(out))


class _Rheology:
    """The rheology workflows of `foam rheology` (flow curve, oscillation, creep, jamming,
    scaling collapse), each writing its sweep and results into ``out`` and returning its
    result: the JSON the command writes, with its table under ``"table"``. Options are the
    command's flags as keywords (``foam rheology flow-curve --help``):

        curve = foam.rheology.flow_curve("rheo/fc", phi=0.9, n_bubbles=64, seeds=2)
    """

    def _run(self, command: str, name: str, out, options: Mapping[str, Any]) -> Dict[str, Any]:
        cli("rheology", command, "--out", os.fspath(out), *_flags(options))
        result = json.loads((Path(out) / f"{name}.json").read_text())
        result["table"] = _table(Path(out) / f"{name}.csv")
        return result

    def flow_curve(self, out, **options: Any) -> Dict[str, Any]:
        """Stress against rate and its Herschel–Bulkley fit (`rheology flow-curve`)."""
        return self._run("flow-curve", "flow_curve", out, options)

    def oscillation(self, out, **options: Any) -> Dict[str, Any]:
        """G' and G'' against amplitude (`rheology oscillation`)."""
        return self._run("oscillation", "oscillation", out, options)

    def creep(self, out, **options: Any) -> Dict[str, Any]:
        """Strain against time under applied stresses (`rheology creep`)."""
        return self._run("creep", "creep", out, options)

    def jamming(self, out, **options: Any) -> Dict[str, Any]:
        """Moduli, yield stress, pressure and Z against phi (`rheology jamming`)."""
        return self._run("jamming", "jamming", out, options)

    def collapse(self, out, **options: Any) -> Dict[str, Any]:
        """Flow curves around phi_c and their scaling collapse (`rheology collapse`)."""
        return self._run("collapse", "collapse", out, options)


rheology = _Rheology()

