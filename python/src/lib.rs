//! `foam._foam`: the Rust library under the Python package `foam` (python/foam/). The
//! configuration is validated by the CLI's own code (`Config::from_toml_str`, the same
//! messages), runs write the same run folders as `foam run`, and a `Simulation` steps
//! the same engine. The GIL is released while Rust computes; Ctrl-C is seen at every
//! accepted step, which then checkpoints and raises `KeyboardInterrupt`.

use foam::app::interrupt::Interrupted;
use foam::app::run::Progress;
use foam::io::config::Config;
use foam::model::{cancel, packing};
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// The configuration `text` (TOML) with `overrides` (`section.key=value`, values in TOML
/// syntax) applied, validated; returns it resolved, every default filled in.
#[pyfunction]
#[pyo3(signature = (text, overrides=Vec::new()))]
fn resolve_config(text: &str, overrides: Vec<String>) -> PyResult<String> {
    parse(text, &overrides).map(|c| c.to_toml())
}

fn parse(text: &str, overrides: &[String]) -> PyResult<Config> {
    Config::from_toml_str(text, overrides).map_err(|e| PyValueError::new_err(e.0))
}

/// Sees Python's signals at every accepted step (and every thousandth packing iteration):
/// a pending `KeyboardInterrupt` asks the run to stop, which it does at its next accepted
/// step after a checkpoint.
struct Signals {
    raised: Arc<Mutex<Option<PyErr>>>,
    iterations: u64,
    /// Called with `(strain, total)` at every accepted state (a progress bar).
    callback: Option<Py<PyAny>>,
}

impl Signals {
    fn new(raised: &Arc<Mutex<Option<PyErr>>>, callback: Option<Py<PyAny>>) -> Signals {
        Signals {
            raised: raised.clone(),
            iterations: 0,
            callback,
        }
    }

    /// Sees Python's signals, and calls the callback if `progress` is given; an exception
    /// of either stops the run.
    fn check(&mut self, progress: Option<(f64, f64)>) {
        if cancel::requested() {
            return;
        }
        let outcome = Python::attach(|py| {
            py.check_signals()?;
            match (&self.callback, progress) {
                (Some(f), Some(p)) => f.call1(py, p).map(|_| ()),
                _ => Ok(()),
            }
        });
        if let Err(e) = outcome {
            *self.raised.lock().expect("not poisoned") = Some(e);
            cancel::request();
        }
    }
}

impl Progress for Signals {
    fn packing(&mut self, _iteration: u64, _energy: f64, _max_force: f64) {
        self.iterations += 1;
        if self.iterations.is_multiple_of(1000) {
            self.check(None);
        }
    }

    fn shear(&mut self, strain: f64, total: f64) {
        self.check(Some((strain, total)));
    }
}

/// An error of a run as a Python exception: `KeyboardInterrupt` for a stop asked for by
/// a signal (the run folder keeps its checkpoint), `RuntimeError` with the diagnosis
/// otherwise.
fn run_error(e: anyhow::Error, raised: &Arc<Mutex<Option<PyErr>>>) -> PyErr {
    if let Some(i) = e.downcast_ref::<Interrupted>() {
        let pending = raised.lock().expect("not poisoned").take();
        return pending.unwrap_or_else(|| PyKeyboardInterrupt::new_err(i.to_string()));
    }
    PyRuntimeError::new_err(format!("{e:#}"))
}

/// Runs the resolved configuration `text` into the run folder `out`, as `foam run --out
/// OUT` does (with `force`, over a run already there); returns `summary.json`'s text.
#[pyfunction]
#[pyo3(signature = (text, out, force=false, progress=None))]
fn run(
    py: Python<'_>,
    text: &str,
    out: &str,
    force: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let mut cfg = parse(text, &[])?;
    // as `foam run --out OUT` records it
    cfg.output.dir = out.to_string();
    let raised = Arc::new(Mutex::new(None));
    cancel::clear();
    let progress = Signals::new(&raised, progress);
    let summary = py
        .detach(|| foam::app::run::run(&cfg, None, Path::new(out), force, Box::new(progress)))
        .map_err(|e| run_error(e, &raised))?;
    serde_json::to_string_pretty(&summary).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Continues the interrupted run in `out` from its checkpoint, as `foam run --resume OUT`;
/// returns `summary.json`'s text.
#[pyfunction]
#[pyo3(signature = (out, progress=None))]
fn resume(py: Python<'_>, out: &str, progress: Option<Py<PyAny>>) -> PyResult<String> {
    let raised = Arc::new(Mutex::new(None));
    cancel::clear();
    let progress = Signals::new(&raised, progress);
    let resumed = py
        .detach(|| foam::app::run::resume(Path::new(out), false, Box::new(progress)))
        .map_err(|e| run_error(e, &raised))?;
    serde_json::to_string_pretty(&resumed.summary)
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Runs a command of the `foam` binary in this process (`args` without the program
/// name, e.g. `["analyze", "runs/a", "--out", "an"]`): the same code, files and messages.
/// It runs on a worker thread while this one watches Python's signals: Ctrl-C asks it to
/// stop (runs checkpoint first) and raises `KeyboardInterrupt`.
#[pyfunction]
fn cli(py: Python<'_>, args: Vec<String>) -> PyResult<()> {
    use clap::Parser;
    let argv = std::iter::once("foam".to_string()).chain(args);
    let parsed = foam::app::cli::Cli::try_parse_from(argv)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    cancel::clear();
    let raised: Arc<Mutex<Option<PyErr>>> = Arc::new(Mutex::new(None));
    let mut signals = Signals::new(&raised, None);
    let result = py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| foam::app::cli::execute(parsed));
            while !worker.is_finished() {
                std::thread::sleep(std::time::Duration::from_millis(20));
                signals.check(None);
            }
            worker.join()
        })
    });
    match result {
        Ok(r) => r.map_err(|e| {
            let interrupted = raised.lock().expect("not poisoned").take();
            interrupted.unwrap_or_else(|| run_error(e, &raised))
        }),
        Err(_) => Err(pyo3::exceptions::PyRuntimeError::new_err(
            "the command panicked (a bug: please report it with its arguments)",
        )),
    }
}

/// A simulation in memory, stepped from Python: the foam of a configuration, packed, then
/// sheared by its protocol. Arrays are returned as copies.
#[pyclass(name = "Simulation", module = "foam._foam")]
struct PySimulation {
    /// Behind a lock: a Python object may be shared between threads.
    inner: Mutex<foam::simulation::Simulation>,
    /// The configuration's tolerances, for a change of rate.
    common: foam::protocol::Common,
    /// The resolved configuration and the start (as `start.csv`), for checkpoints.
    config: String,
    start: String,
}

/// A simulation's checkpoint file ([`PySimulation::save`]): what `Simulation::restore`
/// needs, in the run folders' checkpoint format.
#[derive(serde::Serialize, serde::Deserialize)]
struct SimulationCheckpoint {
    config: String,
    start: String,
    simulation: foam::simulation::Saved,
}

fn sim_error(e: foam::simulation::Error) -> PyErr {
    match e {
        foam::simulation::Error::Protocol(foam::protocol::ProtocolError::Interrupted {
            strain,
        }) => PyKeyboardInterrupt::new_err(format!("interrupted at strain {strain}")),
        e => PyRuntimeError::new_err(e.to_string()),
    }
}

impl PySimulation {
    fn sim(&self) -> std::sync::MutexGuard<'_, foam::simulation::Simulation> {
        // a panic inside a step poisons the lock; the state is then still readable
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[pymethods]
impl PySimulation {
    /// The foam of the resolved configuration `text`: packed (FIRE) at strain 0, or the
    /// configuration file `start` (`start.csv`, `final.csv`) as given.
    #[new]
    #[pyo3(signature = (text, start=None))]
    fn new(py: Python<'_>, text: &str, start: Option<String>) -> PyResult<PySimulation> {
        let cfg = parse(text, &[])?;
        let common = cfg.shear.common(&cfg.integrator);
        let built = py.detach(|| -> Result<_, String> {
            let foam = match &start {
                Some(path) => {
                    foam::io::files::read_foam_csv(Path::new(path)).map_err(|e| format!("{e:#}"))?
                }
                None => {
                    packing::generate(&cfg.packing_spec(), &mut |_, _, _| {})
                        .map_err(|e| e.0)?
                        .0
                }
            };
            let start = foam::io::files::foam_csv(&foam).map_err(|e| format!("{e:#}"))?;
            let sim = foam::simulation::Simulation::new(&foam, &cfg).map_err(|e| e.to_string())?;
            Ok((sim, String::from_utf8_lossy(&start).into_owned()))
        });
        built
            .map(|(inner, start)| PySimulation {
                inner: Mutex::new(inner),
                common,
                config: cfg.to_toml(),
                start,
            })
            .map_err(PyRuntimeError::new_err)
    }

    /// Writes the simulation to the checkpoint file `path` (atomically; the run folders'
    /// format): [`PySimulation::load`] continues it bit for bit.
    fn save(&self, path: &str) -> PyResult<()> {
        let saved = self.sim().save().map_err(sim_error)?;
        let c = SimulationCheckpoint {
            config: self.config.clone(),
            start: self.start.clone(),
            simulation: saved,
        };
        foam::io::checkpoint::write(Path::new(path), &c)
            .map_err(|e| PyRuntimeError::new_err(format!("{e:#}")))
    }

    /// The simulation a checkpoint file of [`PySimulation::save`] holds.
    #[staticmethod]
    fn load(py: Python<'_>, path: &str) -> PyResult<PySimulation> {
        let c: SimulationCheckpoint = foam::io::checkpoint::read(Path::new(path))
            .map_err(|e| PyValueError::new_err(format!("{e:#}")))?;
        let cfg = parse(&c.config, &[])?;
        let common = cfg.shear.common(&cfg.integrator);
        let restored = py.detach(|| -> Result<_, String> {
            let foam = foam::io::files::parse_foam_csv(&c.start).map_err(|e| format!("{e:#}"))?;
            foam::simulation::Simulation::restore(&foam, &cfg, c.simulation)
                .map_err(|e| format!("{path}: {e}"))
        });
        let inner = restored.map_err(PyValueError::new_err)?;
        Ok(PySimulation {
            inner: Mutex::new(inner),
            common,
            config: c.config,
            start: c.start,
        })
    }

    /// Advances until the strain reaches `strain` (a state lands on it) or the protocol
    /// ends; Python's signals are seen between accepted steps.
    fn run_until(&self, py: Python<'_>, strain: f64) -> PyResult<()> {
        let mut guard = self.sim();
        let sim = &mut *guard;
        sim.start().map_err(sim_error)?;
        while !sim.done(strain) {
            let s = &mut *sim;
            py.detach(move || s.step(strain)).map_err(sim_error)?;
            py.check_signals()?;
        }
        Ok(())
    }

    /// Shears at `rate` (units 1/tau_d) from the current state on, at a constant rate
    /// whatever the configuration's protocol; the strain continues from the state's.
    fn set_rate(&self, rate: f64) -> PyResult<()> {
        if !(rate.is_finite() && rate > 0.0 && rate <= 10.0) {
            return Err(PyValueError::new_err(format!(
                "rate = {rate} is out of range: must be in (0, 10]"
            )));
        }
        let mut sim = self.sim();
        let origin = (sim.state.t, sim.state.strain);
        let tol = self.common.tolerance(rate);
        let rate = foam::protocol::rate::Rate::from(rate, tol, origin);
        sim.set_protocol(Box::new(rate)).map_err(sim_error)
    }

    /// Advances until time `t` (units tau_d): exactly onto it at a constant rate or under
    /// oscillation, to the first state at or after it otherwise.
    fn run_until_time(&self, py: Python<'_>, t: f64) -> PyResult<()> {
        let mut guard = self.sim();
        let sim = &mut *guard;
        py.detach(move || sim.run_until_time(t)).map_err(sim_error)
    }

    /// One accepted step, landing no later than strain `until`.
    fn step(&self, py: Python<'_>, until: f64) -> PyResult<()> {
        let mut guard = self.sim();
        let sim = &mut *guard;
        py.detach(move || sim.step(until)).map_err(sim_error)
    }

    /// Time since shearing started (units tau_d).
    #[getter]
    fn t(&self) -> f64 {
        self.sim().state.t
    }

    /// The imposed strain (accumulated under oscillation).
    #[getter]
    fn strain(&self) -> f64 {
        self.sim().state.strain
    }

    /// Bubble centres `[[x, y], ...]`, x unwrapped (units ⟨R⟩), a copy.
    #[getter]
    fn positions(&self) -> Vec<[f64; 2]> {
        self.sim().state.pos.clone()
    }

    /// Radii (units ⟨R⟩).
    #[getter]
    fn radii(&self) -> Vec<f64> {
        self.sim().model.radii.clone()
    }

    /// Kinds: 0 interior, 1 bottom plate, 2 top plate.
    #[getter]
    fn kinds(&self) -> Vec<u32> {
        self.sim()
            .model
            .kinds
            .iter()
            .map(|&k| foam::simulation::outputs::typeid(k))
            .collect()
    }

    /// Overlapping pairs `(i, j)`, `i < j`, at the current state.
    #[getter]
    fn contacts(&self) -> Vec<(u32, u32)> {
        self.sim().model.inter.overlaps.clone()
    }

    /// Elastic energy `E` of the current state (units F0 ⟨R⟩).
    #[getter]
    fn energy(&self) -> f64 {
        self.sim().model.inter.energy
    }

    /// Shear stress `sigma_xy` of the current state (units F0/⟨R⟩).
    #[getter]
    fn stress_xy(&self) -> f64 {
        let sim = self.sim();
        sim.model.inter.stress_xy(&sim.model.bx)
    }

    /// Each bubble's elastic energy, half of each of its pairs' (units F0 ⟨R⟩).
    #[getter]
    fn bubble_energies(&self) -> Vec<f64> {
        let sim = self.sim();
        let m = &sim.model;
        let mut out = Vec::new();
        foam::model::forces::bubble_energies(
            &sim.state.pos,
            &m.radii,
            &m.bx,
            &m.inter.overlaps,
            &mut out,
        );
        out
    }

    /// Each bubble's non-affine power `F_i . (v_i - gamma_dot y_i x_hat)` (units F0
    /// ⟨R⟩/tau_d; 0 for plate bubbles).
    #[getter]
    fn power(&self) -> Vec<f64> {
        let sim = self.sim();
        let m = &sim.model;
        let mut out = Vec::new();
        foam::dynamics::nonaffine_power(
            &sim.state.pos,
            sim.velocity(),
            &m.inter.force,
            &m.kinds,
            m.shear(),
            &mut out,
        );
        out
    }

    /// `E_b = <E> / N_bub` over the measured part so far (0 before it).
    #[getter]
    fn e_b(&self) -> f64 {
        self.sim().e_b()
    }

    /// The energy drops so far: `(start_strain, end_strain, delta_e, n_changed, counted)`.
    #[getter]
    fn drops(&self) -> Vec<(f64, f64, f64, usize, bool)> {
        self.sim()
            .measurements
            .drops
            .drops()
            .iter()
            .map(|d| {
                (
                    d.start_strain,
                    d.end_strain,
                    d.delta_e,
                    d.n_changed,
                    d.counted,
                )
            })
            .collect()
    }

    /// Accepted and rejected steps and right-hand-side evaluations so far.
    #[getter]
    fn counters(&self) -> (u64, u64, u64) {
        let c = self.sim().counters();
        (c.accepted, c.rejected, c.rhs_evaluations)
    }
}

/// Panics with `message`: for the test that a Rust panic reaches Python as an exception,
/// never as an abort.
#[pyfunction]
fn _panic(message: &str) {
    panic!("{message}");
}

/// The Rust half of the `foam` package.
#[pymodule]
fn _foam(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(resolve_config, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(resume, m)?)?;
    m.add_function(wrap_pyfunction!(cli, m)?)?;
    m.add_function(wrap_pyfunction!(_panic, m)?)?;
    m.add_class::<PySimulation>()?;
    Ok(())
}
