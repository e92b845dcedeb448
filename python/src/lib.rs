//! `triax._triax`: the native half of the Python package. Each function here is one library call
//! of the triax crate (the same ones the CLI's commands make), with its arguments as Python types
//! and its errors as the package's exceptions (python/triax/errors.py, one per exit class of
//! `triax::error::Class`). The classes users see (Config, Sample, Run) are pure Python, in
//! python/triax/__init__.py.

use anyhow::Result;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};
use triax::config::Config;
use triax::engine::{BackendChoice, EngineRequest, EngineSpec, GpuPrecision};
use triax::error::Class;
use triax::measure::Invariants;
use triax::records::{self, StressPath};
use triax::run::{Earlier, Resume, RunTarget, ShearConfig};
use triax::study::StudyColumn;

mod experiment;
mod signals;

/// The Python exception of an error: its class's (`triax.errors`), with the CLI's message (the
/// whole chain, as `triax: error: …` prints it).
pub(crate) fn py_err(e: anyhow::Error) -> PyErr {
    let name = match triax::error::class_of(&e) {
        Class::BadInput => "ConfigError",
        Class::NoDevice => "DeviceError",
        Class::Physical => "PhysicsError",
        Class::Interrupted => "Interrupted",
        Class::Other => "TriaxError",
    };
    let message = format!("{e:#}");
    Python::attach(|py| {
        match py
            .import("triax.errors")
            .and_then(|m| m.getattr(name))
            .and_then(|cls| cls.call1((message.clone(),)))
        {
            Ok(exc) => PyErr::from_value(exc),
            Err(import_failed) => import_failed,
        }
    })
}

pub(crate) fn ours<T>(r: Result<T>) -> PyResult<T> {
    r.map_err(py_err)
}

/// The crate's version (the CLI's `triax --version`).
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

/// A config: the TOML file at `path` (None: the built-in paper config) with `sets` applied, as
/// `--config path --set k=v …` builds it.
fn config(path: Option<&str>, sets: &[String]) -> Result<Config> {
    Config::load(path.map(Path::new), sets)
}

/// Every key's value (`section.key`, its TOML text) and the config's warnings.
type Checked = (Vec<(String, String)>, Vec<String>);

/// Check a config (`path` and `sets` as for the CLI) and return every key's value as the run's
/// config.toml would name it, with the CLI's warnings.
#[pyfunction]
#[pyo3(signature = (path, sets))]
fn config_values(path: Option<&str>, sets: Vec<String>) -> PyResult<Checked> {
    let cfg = ours(config(path, &sets))?;
    let values = records::identity::config_keys(&cfg).into_iter().collect();
    Ok((values, cfg.warnings()))
}

/// The config as TOML text (what a run directory's config.toml holds).
#[pyfunction]
fn config_toml(path: Option<&str>, sets: Vec<String>) -> PyResult<String> {
    Ok(ours(config(path, &sets))?.to_toml())
}

/// `triax config KEY`: one key (or a section) explained.
#[pyfunction]
fn explain(key: &str) -> PyResult<String> {
    ours(triax::config::docs::explain(key).map_err(|e| triax::error::tag(e, Class::BadInput)))
}

/// The engine flags of a call: a `triax.Engine`'s attributes (python/triax/__init__.py), the
/// CLI's `--backend/--threads/--adapter/--gpu-precision`, decided by `spec` or `request`.
#[derive(FromPyObject)]
pub(crate) struct EngineArgs {
    #[pyo3(attribute)]
    backend: String,
    #[pyo3(attribute)]
    threads: usize,
    #[pyo3(attribute)]
    adapter: Option<String>,
    #[pyo3(attribute)]
    gpu_precision: Option<String>,
}

/// The engine of a command, decided once, as the CLI's engine flags decide it
/// (src/cli/common.rs: the thread count capped at the cores, `auto` resolved and said).
pub(crate) fn spec(engine: EngineArgs) -> Result<EngineSpec> {
    Ok(request(engine)?.resolve(&triax::run::log))
}

/// What the engine flags ask for, before `auto` is decided (`spec`; a Slurm study decides it
/// at submission).
fn request(engine: EngineArgs) -> Result<EngineRequest> {
    let backend: BackendChoice = engine.backend.parse().map_err(anyhow::Error::from)?;
    let given = engine
        .gpu_precision
        .map(|p| p.parse::<GpuPrecision>().map_err(anyhow::Error::from))
        .transpose()?;
    let gpu_precision = GpuPrecision::given_or_env(given)?;
    let cores = triax::engine::cpu::cores();
    let (threads, cut) = triax::engine::cpu::capped_threads(engine.threads, cores);
    if let Some(warning) = cut {
        triax::run::log(&format!("warning: {warning}"));
    }
    Ok(EngineRequest {
        backend,
        threads,
        adapter: engine.adapter,
        gpu_precision,
    })
}

/// What a shear starts from, as `_shear_inputs` (python/triax/__init__.py) packs it: whether a
/// config is given, its file, the `--set` arguments, the sample file and the stress path (None:
/// a `[program]`'s).
#[derive(FromPyObject)]
pub(crate) struct ShearArgs(bool, Option<String>, Vec<String>, PathBuf, Option<String>);

/// The sample, stress path and config of a shear: without a config given, the sample's own with
/// the sets, as the CLI's without `--config`; with one, its file (None: the built-in paper
/// config, as `--config configs/paper.toml`); the path given or the `[program]`'s, as the CLI
/// decides it (`run::shear_path`).
pub(crate) fn shear_inputs(
    args: ShearArgs,
) -> Result<(triax::sample::SampleFile, StressPath, Config)> {
    let ShearArgs(use_config, config_path, sets, sample, path) = args;
    let loaded = triax::sample::load(&sample)?;
    let path: Option<StressPath> = path.map(|p| p.parse()).transpose()?;
    let source = match use_config {
        true => ShearConfig::File(config_path.as_deref().map(Path::new)),
        false => ShearConfig::Sample,
    };
    let cfg = triax::run::shear_config(source, &sets, &loaded)?;
    let path = triax::run::shear_path(&cfg, path, "path")?;
    Ok((loaded, path, cfg))
}

pub(crate) fn earlier(
    resume: bool,
    required: bool,
    overwrite: bool,
    engine_change: bool,
) -> Earlier {
    Earlier {
        resume: match (resume, required) {
            (false, _) => Resume::No,
            (true, true) => Resume::Required,
            (true, false) => Resume::IfAny,
        },
        overwrite,
        engine_change,
        // Python has no extension of a finished run: its refusals name another out or overwrite.
        can_extend: false,
    }
}

/// `triax prepare --out out [--config path] [--set …]`: prepare and save a sample at `out` (a
/// .bin file). The GIL is released while the engine runs; a stop signal checkpoints it
/// (`triax.Interrupted`).
#[pyfunction]
#[pyo3(signature = (path, sets, out, engine, resume, overwrite))]
fn prepare(
    py: Python<'_>,
    path: Option<&str>,
    sets: Vec<String>,
    out: PathBuf,
    engine: EngineArgs,
    resume: bool,
    overwrite: bool,
) -> PyResult<()> {
    let cfg = ours(config(path, &sets))?;
    triax::run::log_warnings("", &cfg);
    let spec = ours(spec(engine))?;
    let earlier = earlier(resume, true, overwrite, false);
    signals::stoppable(py, || {
        triax::run::prepare_to(&cfg, &spec, &out, earlier).map(|_| ())
    })
    .map_err(py_err)
}

/// `triax shear --sample sample --path path --out out [--config path] [--set …]`, the config as
/// `shear_inputs` takes it.
#[pyfunction]
#[pyo3(signature = (inputs, out, engine, resume, overwrite))]
fn shear(
    py: Python<'_>,
    inputs: ShearArgs,
    out: PathBuf,
    engine: EngineArgs,
    resume: bool,
    overwrite: bool,
) -> PyResult<()> {
    let (loaded, path, cfg) = ours(shear_inputs(inputs))?;
    let spec = ours(spec(engine))?;
    let earlier = earlier(resume, true, overwrite, false);
    let target = RunTarget {
        cfg: &cfg,
        sample: &loaded,
        path,
        out,
    };
    signals::stoppable(py, || {
        triax::run::shear_runs_to(&spec, &[target], None, earlier).map(|_| ())
    })
    .map_err(py_err)
}

fn vec3s<'py>(py: Python<'py>, v: &[[f64; 3]]) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = v.iter().flatten().copied().collect();
    Ok(PyArray1::from_vec(py, flat)
        .reshape([v.len(), 3])?
        .into_any())
}

/// A sample file's state as arrays (SI units, `state_dict`), its embedded config as TOML text
/// and its sidecar (`PrepareInfo`) as JSON text.
#[pyfunction]
fn load_sample<'py>(py: Python<'py>, file: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let loaded = ours(triax::sample::load(&file))?;
    let d = state_dict(py, &loaded.state)?;
    d.set_item("config", loaded.config.to_toml())?;
    let info = records::read_prepare_info(&file)
        .ok()
        .map(|i| serde_json::to_string(&i).expect("PrepareInfo serialises"));
    d.set_item("sidecar", info)?;
    Ok(d)
}

/// The particles of `s` as arrays (SI units): positions (m) and reduced positions, radii,
/// velocities, angular velocities, contacts (i, j) with their tangential forces (N), the cell.
pub(crate) fn state_dict<'py>(
    py: Python<'py>,
    s: &triax::engine::State,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let length = s.cell.length;
    let real: Vec<[f64; 3]> = s
        .pos
        .iter()
        .map(|p| [0, 1, 2].map(|k| length[k] * p[k]))
        .collect();
    d.set_item("positions", vec3s(py, &real)?)?;
    d.set_item("reduced_positions", vec3s(py, &s.pos)?)?;
    d.set_item("radii", PyArray1::from_slice(py, &s.radius))?;
    d.set_item("velocities", vec3s(py, &s.vel)?)?;
    d.set_item("angular_velocities", vec3s(py, &s.omega)?)?;
    let pairs: Vec<u64> = s
        .contacts
        .iter()
        .flat_map(|c| [c.i as u64, c.j as u64])
        .collect();
    let n = s.contacts.len();
    d.set_item("contacts", PyArray1::from_vec(py, pairs).reshape([n, 2])?)?;
    let ft: Vec<[f64; 3]> = s.contacts.iter().map(|c| c.ft).collect();
    d.set_item("tangential_forces", vec3s(py, &ft)?)?;
    d.set_item("cell", s.cell.length.to_vec())?;
    Ok(d)
}

/// A run directory through `triax::records`: its series as columns (name → numpy array), its
/// summary.json as JSON text (None while the run has none) and its config.toml's text.
#[pyfunction]
fn read_run<'py>(py: Python<'py>, dir: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let series = ours(records::read_series(&dir))?;
    let d = series_dict(py, &series)?;
    let outcome = ours(records::read_outcome(&dir))?.map(|o| outcome_json(&o).to_string());
    d.set_item("summary", outcome)?;
    d.set_item(
        "config",
        ours(records::read_config(&dir))?.map(|c| c.to_toml()),
    )?;
    Ok(d)
}

/// A series as `series` (its columns: name → numpy array), `invariants` (`invariants`) and
/// `columns` (the names in file order).
fn series_dict<'py>(py: Python<'py>, series: &records::Series) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let columns = PyDict::new(py);
    for (name, column) in series.columns() {
        match column {
            records::Column::Real(v) => columns.set_item(name, PyArray1::from_slice(py, v))?,
            records::Column::Count(v) => columns.set_item(name, PyArray1::from_slice(py, v))?,
        }
    }
    d.set_item("series", columns)?;
    d.set_item("invariants", invariants(py, series)?)?;
    d.set_item("columns", records::Row::COLUMNS.to_vec())?;
    Ok(d)
}

/// Rows (an `Experiment`'s) as `series_dict` gives a run's series.
pub(crate) fn rows_dict<'py>(
    py: Python<'py>,
    rows: &[records::Row],
) -> PyResult<Bound<'py, PyDict>> {
    let mut series = records::Series::default();
    for r in rows {
        series.push(r);
    }
    series_dict(py, &series)
}

/// Each row's stress and strain invariants (`measure::Invariants`, the one formula the summary
/// and the reports use): p, q (Pa), q/p, εq (–), φ and the Lode angle (degrees); and Rowe's
/// dilatancy rate D = 1 − dεv/dε1 (`measure::dilatancy::rate`, the stress–dilatancy figure's).
fn invariants<'py>(py: Python<'py>, s: &records::Series) -> PyResult<Bound<'py, PyDict>> {
    let rows: Vec<Invariants> = (0..s.len())
        .map(|k| {
            Invariants::of(
                [s.s1[k], s.s2[k], s.s3[k]],
                [s.eps1[k], s.eps2[k], s.eps3[k]],
                s.epsv[k],
            )
        })
        .collect();
    let d = PyDict::new(py);
    let column = |f: fn(&Invariants) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    d.set_item("p", PyArray1::from_vec(py, column(|v| v.p)))?;
    d.set_item("q", PyArray1::from_vec(py, column(|v| v.q)))?;
    d.set_item("q_over_p", PyArray1::from_vec(py, column(|v| v.q / v.p)))?;
    d.set_item("eps_q", PyArray1::from_vec(py, column(|v| v.eps_q)))?;
    d.set_item("phi_deg", PyArray1::from_vec(py, column(|v| v.phi_deg)))?;
    d.set_item("lode_deg", PyArray1::from_vec(py, column(|v| v.lode_deg)))?;
    let rate = s.di.iter().map(|&di| triax::measure::dilatancy::rate(di));
    d.set_item("dilatancy_rate", PyArray1::from_vec(py, rate.collect()))?;
    Ok(d)
}

/// summary.json's content: the outcome's body with its status.
fn outcome_json(o: &records::Outcome) -> serde_json::Value {
    let mut v = match o {
        records::Outcome::Ok(s) => serde_json::to_value(s),
        records::Outcome::Failed(f) | records::Outcome::Interrupted(f) => serde_json::to_value(f),
    }
    .expect("summaries serialise");
    v["status"] = serde_json::to_value(o.status()).expect("statuses serialise");
    v
}

/// `triax paper --out out [--config path] [--sample sample] [--set …]` (`triax::run::paper`):
/// the sample (given or prepared), CTC and PSC from it into out/ctc and out/psc, the report.
/// Returns the report's summary (report.json's content) as JSON text.
#[pyfunction]
#[pyo3(signature = (path, sets, out, sample, engine, resume, overwrite))]
#[allow(clippy::too_many_arguments)]
fn paper(
    py: Python<'_>,
    path: Option<&str>,
    sets: Vec<String>,
    out: PathBuf,
    sample: Option<PathBuf>,
    engine: EngineArgs,
    resume: bool,
    overwrite: bool,
) -> PyResult<String> {
    let cfg = ours(config(path, &sets))?;
    triax::run::log_warnings("", &cfg);
    let spec = ours(spec(engine))?;
    // `triax paper --resume` keeps or continues whatever it finds, and starts what it does not.
    let earlier = earlier(resume, false, overwrite, false);
    let done = signals::stoppable(py, || {
        triax::run::paper(&cfg, &spec, &out, sample.as_deref(), earlier, None)
    })
    .map_err(py_err)?;
    Ok(serde_json::to_string(&done.report).expect("reports serialise"))
}

/// `triax study FILE --out out [--runner r] [--jobs n] [--threads t] [--tasks ids] [--dry-run]
/// [--set …]` (`Loaded::run`), the runner's jobs children of `exe`, a triax CLI, each on
/// `engine.threads` threads.
#[pyfunction]
#[pyo3(signature = (file, sets, out, runner, exe, jobs, engine, only, dry_run))]
#[allow(clippy::too_many_arguments)]
fn study(
    py: Python<'_>,
    file: PathBuf,
    sets: Vec<String>,
    out: PathBuf,
    runner: &str,
    exe: PathBuf,
    jobs: Option<usize>,
    engine: EngineArgs,
    only: Option<String>,
    dry_run: bool,
) -> PyResult<()> {
    let runner: triax::study::StudyRunner = ours(runner.parse().map_err(anyhow::Error::from))?;
    let loaded = ours(triax::study::load_study(&file, &sets))?;
    let how = triax::study::HowToRun {
        runner,
        jobs,
        threads: engine.threads,
        only: only.as_deref(),
        dry_run,
    };
    let request = ours(request(engine))?;
    signals::stoppable(py, || loaded.run(&out, &how, &exe, &request)).map_err(py_err)
}

/// DIR/study.csv through `triax::study::read_study`: each column as (name, unit, values), the
/// values a numpy array (float64 or int64) or, for text, a list of str.
#[pyfunction]
fn read_study(py: Python<'_>, dir: PathBuf) -> PyResult<Vec<(String, String, Py<PyAny>)>> {
    let table = ours(triax::study::read_study(&dir))?;
    table
        .fields
        .into_iter()
        .map(|f| {
            let values = match f.column {
                StudyColumn::Real(v) => PyArray1::from_vec(py, v).into_any().unbind(),
                StudyColumn::Int(v) => PyArray1::from_vec(py, v).into_any().unbind(),
                StudyColumn::Text(v) => v.into_pyobject(py)?.into_any().unbind(),
            };
            Ok((f.name, f.unit, values))
        })
        .collect()
}

/// Where the runs' progress goes (`triax::console::set_sink`): `callback(run, phase, fraction,
/// step, detail)` for each tick (`phase` None: that run is over), called with the GIL from the
/// engine's thread; None: nowhere (silent). Errors of the callback are reported as unraisable
/// and the run goes on.
#[pyfunction]
#[pyo3(signature = (callback))]
fn progress_to(callback: Option<Py<PyAny>>) {
    let sink: triax::console::Sink = match callback {
        None => Box::new(|_, _| {}),
        Some(cb) => Box::new(move |run, tick| {
            Python::attach(|py| {
                let called = match tick {
                    Some(t) => cb.call1(
                        py,
                        (run, t.phase.as_str(), t.fraction, t.step, t.detail.as_str()),
                    ),
                    None => cb.call1(py, (run, py.None(), py.None(), 0u64, "")),
                };
                if let Err(e) = called {
                    e.write_unraisable(py, Some(cb.bind(py)));
                }
            })
        }),
    };
    triax::console::set_sink(Some(sink));
}

/// The native half of the triax package (python/triax/__init__.py wraps it): the library's
/// calls, `Experiment`, and `COLUMNS` (series.csv's column names, in file order).
#[pymodule]
mod _triax {
    use pyo3::prelude::*;

    #[pymodule_export]
    use super::experiment::Experiment;
    #[pymodule_export]
    use super::{
        config_toml, config_values, explain, load_sample, paper, prepare, progress_to, read_run,
        read_study, shear, study, version,
    };

    #[pymodule_init]
    fn init(m: &Bound<'_, PyModule>) -> PyResult<()> {
        m.add("COLUMNS", triax::records::Row::COLUMNS.to_vec())
    }
}
