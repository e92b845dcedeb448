//! `triax._triax.Experiment`: a shear into its run directory advanced from Python, on the crate's
//! shear session (`protocol::Session`, through `run::shear_driven_to`, which writes the run
//! directory as `triax shear` does). The session borrows its sample, config and outputs for as
//! long as it lives, so it lives on a thread of its own that owns them; each Python call is a
//! command sent to that thread and waited for with the GIL released (and the CLI's stop handler
//! installed: Ctrl-C stops the run at its next restart boundary with a checkpoint).

use crate::{ours, py_err, signals, EngineArgs, ShearArgs};
use anyhow::{anyhow, Result};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Mutex;
use std::thread::JoinHandle;
use triax::config::Config;
use triax::engine::{EngineSpec, State};
use triax::error::{class_of, tag, Class};
use triax::protocol::paths::Loading;
use triax::protocol::program::{Bound as Crossing, Quantity, Until};
use triax::protocol::Session;
use triax::records::{Row, StressPath, Summary};
use triax::run::{Earlier, RunTarget};
use triax::stress_path::Control;

/// What the Python side asks the session's thread.
enum Ask {
    /// Advance by `Some(Δε1)` (–) along the current path's driven direction, or to the run's end.
    Strain(Option<f64>),
    /// Advance one series row.
    Row,
    /// Go on along another loading from the next interval, as a new stage.
    Path(Loading),
    /// The particles now.
    State,
    /// Stop at the next restart boundary with a checkpoint (as a stop signal does).
    Checkpoint,
    /// End the run at its newest row.
    Finish,
}

/// What the session's thread answers.
enum Answer {
    Opened,
    Rows(Vec<Row>),
    State(Box<State>),
    Done,
}

/// What the thread knows of where its run stands.
struct Where {
    eps1: f64,
    step: u64,
    loading: Loading,
}

/// An error sent to Python while the thread's own copy ends the run (its summary says why).
fn twin(e: &anyhow::Error) -> anyhow::Error {
    tag(anyhow!("{e:#}"), class_of(e))
}

/// Serve the asks of `rx` on `session` until `Finish` (or until Python has gone).
fn serve(
    session: &mut Session,
    rx: &Receiver<Ask>,
    tx: &Sender<Result<Answer>>,
    mut at: Where,
) -> Result<()> {
    let _ = tx.send(Ok(Answer::Opened));
    while let Ok(ask) = rx.recv() {
        let answer = match ask {
            Ask::Finish => break,
            Ask::Path(loading) => {
                let stage = session.stage(0).stage + 1;
                session.set_path(loading, stage);
                at.loading = loading;
                Ok(Answer::Done)
            }
            Ask::State => session.state(0).map(|s| Answer::State(Box::new(s))),
            Ask::Checkpoint => {
                // The stop a signal asks for: the run goes on to its next restart boundary,
                // writes its checkpoint there and ends interrupted (a run that reaches its end
                // first ends finished).
                triax::stop::request(libc::SIGUSR1);
                reply(tx, advance(session, &Until::End, &mut at))?;
                break;
            }
            Ask::Strain(by) => advance(session, &until_strain(&at, by), &mut at),
            Ask::Row => {
                let mark = session.stage(0);
                let steps = at.step.saturating_sub(mark.start_step) as f64;
                let until = Until::Reach {
                    quantity: Quantity::Steps,
                    bound: Crossing::Above,
                    value: steps + 1.0,
                };
                advance(session, &until, &mut at)
            }
        };
        reply(tx, answer)?;
    }
    Ok(())
}

/// Send `answer` to Python; an error ends the run too (returned: its summary says why).
fn reply(tx: &Sender<Result<Answer>>, answer: Result<Answer>) -> Result<()> {
    match answer {
        Ok(a) => {
            let _ = tx.send(Ok(a));
            Ok(())
        }
        Err(e) => {
            let _ = tx.send(Err(twin(&e)));
            Err(e)
        }
    }
}

/// `Δε1 = by` past the newest row in the direction the path drives x1 (down when it extends),
/// or the run's end.
fn until_strain(at: &Where, by: Option<f64>) -> Until {
    let Some(by) = by else {
        return Until::End;
    };
    let down = at.loading.axes.controls()[0] == Control::Extend;
    Until::Reach {
        quantity: Quantity::Eps1,
        bound: if down {
            Crossing::Below
        } else {
            Crossing::Above
        },
        value: if down { at.eps1 - by } else { at.eps1 + by },
    }
}

fn advance(session: &mut Session, until: &Until, at: &mut Where) -> Result<Answer> {
    let rows = session.advance(until)?.remove(0);
    if let Some(last) = rows.last() {
        at.eps1 = last.eps1;
        at.step = last.step;
    }
    Ok(Answer::Rows(rows))
}

/// The loading of `path` with `[shear]`'s settings of `cfg`, and any of them replaced.
pub fn loading(
    cfg: &Config,
    path: StressPath,
    rate: Option<f64>,
    confining: Option<f64>,
    b: Option<f64>,
) -> Result<Loading> {
    let b = b.or(cfg.shear.b);
    let axes = path.definition(cfg.shear.path, b)?;
    let mut l = Loading::of(&cfg.shear, axes);
    l.b = b;
    if let Some(r) = rate {
        l.rate = [r; 3];
    }
    if let Some(c) = confining {
        l.confining = c;
        l.held = c;
    }
    Ok(l)
}

struct Channel {
    tx: Sender<Ask>,
    rx: Receiver<Result<Answer>>,
    thread: Option<JoinHandle<Result<Summary>>>,
}

/// A shear under way, advanced from Python (`triax.Experiment` wraps it).
#[pyclass(module = "triax._triax")]
pub struct Experiment {
    inner: Mutex<Channel>,
    cfg: Config,
}

impl Experiment {
    /// Ask the thread and wait for its answer (GIL released, stop handler on). A thread that has
    /// ended answers with how it ended.
    fn ask(&self, py: Python<'_>, ask: Ask) -> PyResult<Answer> {
        let mut guard = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let ch: &mut Channel = &mut guard;
        let (waited, unanswered) = signals::stoppable_noting(py, move || {
            if ch.tx.send(ask).is_ok() {
                match ch.rx.recv() {
                    Ok(Ok(answer)) => return Ok(answer),
                    Ok(Err(e)) => {
                        // The run ends with it: its summary is written before Python hears.
                        if let Some(t) = ch.thread.take() {
                            let _ = t.join();
                        }
                        return Err(e);
                    }
                    Err(_) => {}
                }
            }
            match ch.thread.take().map(|t| t.join()) {
                Some(Ok(Err(e))) => Err(e),
                _ => Err(tag(
                    anyhow!("the experiment has ended; make a new one"),
                    Class::BadInput,
                )),
            }
        });
        let answer = waited.map_err(py_err)?;
        if unanswered {
            return Err(pyo3::exceptions::PyKeyboardInterrupt::new_err(
                "stopped between restart boundaries: the experiment is still open where it was (checkpoint() saves it, finish() ends it)",
            ));
        }
        Ok(answer)
    }
}

fn rows_out(a: Answer) -> Vec<Row> {
    match a {
        Answer::Rows(r) => r,
        _ => Vec::new(),
    }
}

#[pymethods]
impl Experiment {
    /// Open the run directory `out` (identity.json, config.toml, series.csv: `triax shear`'s) and
    /// the session of `sample` along `path`, with the config as `shear` takes it.
    #[new]
    #[pyo3(signature = (inputs, out, engine, overwrite))]
    fn new(
        py: Python<'_>,
        inputs: ShearArgs,
        out: PathBuf,
        engine: EngineArgs,
        overwrite: bool,
    ) -> PyResult<Self> {
        let (loaded, path, cfg) = ours(crate::shear_inputs(inputs))?;
        let first = ours(loading(&cfg, path, None, None, None))?;
        let spec = ours(crate::spec(engine))?;
        let earlier = crate::earlier(false, true, overwrite, false);
        let (ask_tx, ask_rx) = channel::<Ask>();
        let (answer_tx, answer_rx) = channel::<Result<Answer>>();
        let thread_cfg = cfg.clone();
        let thread = std::thread::spawn(move || {
            run(
                spec, thread_cfg, loaded, path, out, earlier, first, ask_rx, answer_tx,
            )
        });
        let e = Experiment {
            inner: Mutex::new(Channel {
                tx: ask_tx,
                rx: answer_rx,
                thread: Some(thread),
            }),
            cfg,
        };
        // Wait for the session to be open (or for why it is not).
        let opened = {
            let mut guard = e.inner.lock().unwrap_or_else(|e| e.into_inner());
            let ch: &mut Channel = &mut guard;
            signals::stoppable(py, move || {
                match ch.rx.recv() {
                Ok(a) => a.map(|_| ()),
                Err(_) => match ch.thread.take().map(|t| t.join()) {
                    Some(Ok(Err(err))) => Err(err),
                    _ => Err(tag(
                        anyhow!("the run in this directory is finished already: pass overwrite=True to run it again, or read it with triax.read_run"),
                        Class::BadInput,
                    )),
                },
            }
            })
        };
        opened.map_err(py_err)?;
        Ok(e)
    }

    /// Advance by `strain` (Δε1, –) along the current path (ε1 falls where it extends), or to the
    /// run's end; the series rows taken, each as (columns, invariants) (`crate::columns`).
    #[pyo3(signature = (strain=None))]
    fn advance<'py>(
        &self,
        py: Python<'py>,
        strain: Option<f64>,
    ) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let rows = rows_out(self.ask(py, Ask::Strain(strain))?);
        crate::rows_dict(py, &rows)
    }

    /// Advance one series row.
    fn next_row<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let rows = rows_out(self.ask(py, Ask::Row)?);
        crate::rows_dict(py, &rows)
    }

    /// Go on along `path` from the next interval, as a new stage of the run: `rate` strain per
    /// step of the driven axes (–, > 0; default `shear.strain_per_step`), `confining` (Pa;
    /// default `shear.confining_pressure`), `b` (–, for a b path).
    #[pyo3(signature = (path, rate=None, confining=None, b=None))]
    fn set_path(
        &self,
        py: Python<'_>,
        path: &str,
        rate: Option<f64>,
        confining: Option<f64>,
        b: Option<f64>,
    ) -> PyResult<()> {
        let path: StressPath = ours(path.parse().map_err(anyhow::Error::from))?;
        if rate.is_some_and(|r| !(r > 0.0 && r.is_finite())) {
            return Err(py_err(tag(
                anyhow!("rate {rate:?}: a strain per step must be a positive number (the path says which way it drives)"),
                Class::BadInput,
            )));
        }
        let l = ours(loading(&self.cfg, path, rate, confining, b))?;
        self.ask(py, Ask::Path(l)).map(|_| ())
    }

    /// The particles now, as `load_sample` gives a sample's.
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        match self.ask(py, Ask::State)? {
            Answer::State(s) => crate::state_dict(py, &s),
            _ => unreachable!("a state is answered with a state"),
        }
    }

    /// Stop at the next restart boundary with a checkpoint, as Ctrl-C stops a shear: the run
    /// ends interrupted there (summary.json says so) and `triax shear --resume` (or `shear(…,
    /// resume=True)`) continues it to the bits of a run never stopped. A run that reaches its
    /// end first ends finished. A run whose path was changed is refused (it goes on).
    fn checkpoint(&self, py: Python<'_>) -> PyResult<()> {
        let mut guard = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let ch: &mut Channel = &mut guard;
        let interrupted = |e: &anyhow::Error| class_of(e) == Class::Interrupted;
        signals::stoppable(py, move || {
            if ch.tx.send(Ask::Checkpoint).is_ok() {
                match ch.rx.recv() {
                    Ok(Err(e)) if !interrupted(&e) => return Err(e),
                    _ => {}
                }
            }
            match ch.thread.take().map(|t| t.join()) {
                Some(Ok(Ok(_))) => Ok(()),
                Some(Ok(Err(e))) if interrupted(&e) => Ok(()),
                Some(Ok(Err(e))) => Err(e),
                _ => Err(tag(
                    anyhow!("the experiment has ended already"),
                    Class::BadInput,
                )),
            }
        })
        .map_err(py_err)
    }

    /// End the run at its newest row: its summary written (summary.json), as JSON text.
    fn finish(&self, py: Python<'_>) -> PyResult<String> {
        let mut ch = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let _ = ch.tx.send(Ask::Finish);
        let Some(thread) = ch.thread.take() else {
            return Err(py_err(tag(
                anyhow!("the experiment has ended already"),
                Class::BadInput,
            )));
        };
        let summary = signals::stoppable(py, || {
            thread
                .join()
                .unwrap_or_else(|_| Err(anyhow!("the experiment's thread panicked")))
        })
        .map_err(py_err)?;
        Ok(serde_json::to_string(&summary).expect("summaries serialise"))
    }
}

impl Drop for Experiment {
    /// An experiment dropped unfinished ends at its newest row, as `finish` would end it.
    fn drop(&mut self) {
        let ch = self.inner.get_mut().unwrap_or_else(|e| e.into_inner());
        let _ = ch.tx.send(Ask::Finish);
        if let Some(t) = ch.thread.take() {
            // Without the GIL: the run's last progress tick takes it.
            Python::attach(|py| py.detach(|| drop(t.join())));
        }
    }
}

/// The session's thread: the run directory opened and its session served, then the run ended.
#[allow(clippy::too_many_arguments)]
fn run(
    spec: EngineSpec,
    cfg: Config,
    sample: triax::sample::SampleFile,
    path: StressPath,
    out: PathBuf,
    earlier: Earlier,
    loading: Loading,
    rx: Receiver<Ask>,
    tx: Sender<Result<Answer>>,
) -> Result<Summary> {
    let target = RunTarget {
        cfg: &cfg,
        sample: &sample,
        path,
        out,
    };
    let mut drive = |s: &mut Session| {
        let at = Where {
            eps1: 0.0,
            step: 0,
            loading,
        };
        serve(s, &rx, &tx, at)
    };
    triax::run::shear_driven_to(&spec, &target, earlier, &mut drive)
}
