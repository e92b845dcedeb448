//! The console: log lines and progress on stderr. On a terminal each phase has a bar (a spinner
//! where its length is not known) and log lines print above the bars; without one (a pipe, a
//! Slurm log) a phase writes a plain progress line every 5 % of it or every 60 s, whichever
//! comes first. Everything written to stderr while work runs goes through here, so that a log
//! line never lands inside a bar.

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};

/// All progress bars share one terminal area, so CTC and PSC running side by side do not fight.
fn bars() -> &'static MultiProgress {
    static BARS: std::sync::OnceLock<MultiProgress> = std::sync::OnceLock::new();
    BARS.get_or_init(MultiProgress::new)
}

/// Whether stderr is a terminal (bars) or not (plain progress lines), decided once.
fn terminal() -> bool {
    static TERMINAL: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *TERMINAL.get_or_init(|| std::io::stderr().is_terminal())
}

static VERBOSE: AtomicBool = AtomicBool::new(false);

/// `--verbose`: also the lines for developers (where an engine's step time went).
pub fn set_verbose(on: bool) {
    VERBOSE.store(on, Ordering::Relaxed);
}

pub fn verbose() -> bool {
    VERBOSE.load(Ordering::Relaxed)
}

/// A log line on stderr, `[triax] ...`, above any progress bars.
pub fn log(msg: &str) {
    bars().suspend(|| eprintln!("[triax] {msg}"));
}

/// Where a phase stands: what its progress bar or progress line shows.
#[derive(Clone, Debug, PartialEq)]
pub struct Tick {
    /// The phase, e.g. "shear ctc" or "prepare stage 2/3 (rest at 100 kPa)": a new name is a new
    /// bar.
    pub phase: String,
    /// Fraction of the phase done (0–1), where it is known.
    pub fraction: Option<f64>,
    /// Steps counted by the phase (its rate, steps/s, is taken from them).
    pub step: u64,
    /// What the phase reads now, e.g. "ε1 0.12 %, σ1/σ3 (axes) 2.310".
    pub detail: String,
}

/// A plain progress line at least this often (and at every 5 % of a phase of known length).
const LINE_EVERY: Duration = Duration::from_secs(60);

/// Progress lines per phase of known length (every 5 %).
const LINES_PER_PHASE: f64 = 20.0;

/// A phase's ETA is shown once this much of it has passed since its first tick (before, the
/// estimate is noise).
const ETA_AFTER: f64 = 0.01;

/// One phase's progress: its bar (on a terminal) and what the rate and ETA are counted from.
struct Phase {
    name: String,
    bar: Option<ProgressBar>,
    started: Instant,
    /// Step and fraction at the phase's first tick (a resumed phase starts part-way).
    step0: u64,
    fraction0: f64,
    /// When the last plain line was written, and the 5 % slot it was in (None before the first).
    last_line: Instant,
    last_slot: Option<i64>,
}

impl Phase {
    fn new(t: &Tick) -> Self {
        let bar = terminal().then(|| {
            let pb = match t.fraction {
                Some(_) => {
                    let pb = ProgressBar::new(1000);
                    pb.set_style(
                        ProgressStyle::with_template("{prefix} [{bar:30}] {percent:>3}% {msg}")
                            .expect("a valid template")
                            .progress_chars("=> "),
                    );
                    pb
                }
                None => {
                    let pb = ProgressBar::new_spinner();
                    pb.set_style(
                        ProgressStyle::with_template("{prefix} {spinner} {elapsed} {msg}")
                            .expect("a valid template"),
                    );
                    pb.enable_steady_tick(Duration::from_millis(250));
                    pb
                }
            };
            pb.set_prefix(t.phase.clone());
            bars().add(pb)
        });
        let fraction0 = t.fraction.unwrap_or(0.0);
        Phase {
            name: t.phase.clone(),
            bar,
            started: Instant::now(),
            step0: t.step,
            fraction0,
            last_line: Instant::now(),
            last_slot: None,
        }
    }

    /// Steps a second since the phase's first tick (None before a second has passed).
    fn rate(&self, t: &Tick) -> Option<f64> {
        let s = self.started.elapsed().as_secs_f64();
        (s >= 1.0).then(|| t.step.saturating_sub(self.step0) as f64 / s)
    }

    /// Seconds left, once enough of the phase has passed to tell.
    fn eta(&self, t: &Tick) -> Option<f64> {
        let f = t.fraction?;
        let done = f - self.fraction0;
        let s = self.started.elapsed().as_secs_f64();
        (done >= ETA_AFTER && s >= 1.0 && f < 1.0).then(|| s * (1.0 - f) / done)
    }

    /// The detail, rate and ETA of `t`, as a bar's message or the tail of a plain line.
    fn message(&self, t: &Tick) -> String {
        let mut m = t.detail.clone();
        let mut add = |part: String| {
            if !m.is_empty() {
                m += ", ";
            }
            m += &part;
        };
        if let Some(r) = self.rate(t) {
            add(format!("{r:.0} steps/s"));
        }
        if let Some(e) = self.eta(t) {
            add(format!("eta {}", duration(e)));
        }
        m
    }

    fn tick(&mut self, t: &Tick) {
        match &self.bar {
            Some(pb) => {
                if let Some(f) = t.fraction {
                    pb.set_position((f.clamp(0.0, 1.0) * 1000.0) as u64);
                }
                pb.set_message(self.message(t));
            }
            None => {
                // The phase's first tick has a line (where it starts: a resumed run part-way),
                // then every new 5 % slot or LINE_EVERY.
                let s = t.fraction.map(slot);
                let due = match self.last_slot {
                    None => true,
                    Some(last) => s > Some(last) || self.last_line.elapsed() >= LINE_EVERY,
                };
                if due {
                    self.last_slot = s.or(self.last_slot).or(Some(0));
                    self.last_line = Instant::now();
                    log(&plain_line(t, &self.message(t)));
                }
            }
        }
    }

    fn finish(&self) {
        if let Some(pb) = &self.bar {
            pb.finish_and_clear();
            bars().remove(pb);
        }
    }
}

/// The 5 % slot a fraction is in.
fn slot(f: f64) -> i64 {
    // A hair of slack, so that the row that lands on 5 % in f64 rounding counts as 5 %.
    (f * LINES_PER_PHASE + 1e-9).floor() as i64
}

/// A plain progress line: "shear ctc: 35 % (ε1 0.70 %, σ1/σ3 (axes) 2.412, 1234 steps/s, eta 1m 20s)".
fn plain_line(t: &Tick, message: &str) -> String {
    let tail = if message.is_empty() {
        String::new()
    } else {
        format!(" ({message})")
    };
    match t.fraction {
        Some(f) => format!("{}: {:.0} %{tail}", t.phase, 100.0 * f),
        None => format!("{}: step {}{tail}", t.phase, t.step),
    }
}

/// "45s", "3m 05s", "1h 02m".
fn duration(s: f64) -> String {
    let s = s.round() as u64;
    match s {
        0 => "<1s".to_string(),
        1..60 => format!("{s}s"),
        60..3600 => format!("{}m {:02}s", s / 60, s % 60),
        _ => format!("{}h {:02}m", s / 3600, (s % 3600) / 60),
    }
}

/// Where progress goes instead of the console's bars and lines (the Python package's tqdm bars):
/// each tick of each run, the run numbered by its `Progress` (`id`), and None when that run is
/// over (possibly more than once).
pub type Sink = Box<dyn Fn(usize, Option<&Tick>) + Send + Sync>;

fn sink() -> &'static RwLock<Option<Arc<Sink>>> {
    static SINK: RwLock<Option<Arc<Sink>>> = RwLock::new(None);
    &SINK
}

/// Send every run's progress to `to` from now on (None: back to the console's bars and lines).
pub fn set_sink(to: Option<Sink>) {
    *sink().write().unwrap_or_else(|e| e.into_inner()) = to.map(Arc::new);
}

fn current_sink() -> Option<Arc<Sink>> {
    sink().read().unwrap_or_else(|e| e.into_inner()).clone()
}

/// The progress of one run (a preparation, a shear): one bar for each of its phases in turn, a
/// new one when a tick names a new phase. Shared by reference with the code that ticks it.
pub struct Progress {
    phase: Mutex<Option<Phase>>,
    /// This run's number, for a sink (`set_sink`).
    id: usize,
}

impl Default for Progress {
    fn default() -> Self {
        Self::new()
    }
}

impl Progress {
    pub fn new() -> Self {
        static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        Progress {
            phase: Mutex::new(None),
            id: NEXT.fetch_add(1, Ordering::Relaxed),
        }
    }

    pub fn tick(&self, t: &Tick) {
        if let Some(to) = current_sink() {
            return to(self.id, Some(t));
        }
        let mut phase = self.phase.lock().unwrap_or_else(|e| e.into_inner());
        if phase.as_ref().is_none_or(|p| p.name != t.phase) {
            if let Some(p) = phase.take() {
                p.finish();
            }
            *phase = Some(Phase::new(t));
        }
        phase.as_mut().expect("a phase").tick(t);
    }

    /// The run is over: its bar goes.
    pub fn finish(&self) {
        if let Some(to) = current_sink() {
            to(self.id, None);
        }
        let mut phase = self.phase.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = phase.take() {
            p.finish();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tick(fraction: Option<f64>, step: u64) -> Tick {
        Tick {
            phase: "shear ctc".into(),
            fraction,
            step,
            detail: "ε1 0.10 %, σ1/σ3 2.000".into(),
        }
    }

    #[test]
    fn a_sink_gets_each_runs_ticks_and_its_end() {
        type Got = Vec<(usize, Option<Tick>)>;
        let got: Arc<Mutex<Got>> = Arc::default();
        let into = got.clone();
        set_sink(Some(Box::new(move |id, t| {
            into.lock().unwrap().push((id, t.cloned()))
        })));
        let (a, b) = (Progress::new(), Progress::new());
        a.tick(&tick(Some(0.5), 5));
        b.tick(&tick(Some(0.1), 1));
        a.finish();
        set_sink(None);
        let got = got.lock().unwrap();
        let of = |p: &Progress| -> Vec<Option<Tick>> {
            got.iter()
                .filter(|(id, _)| *id == p.id)
                .map(|(_, t)| t.clone())
                .collect()
        };
        assert_ne!(a.id, b.id);
        assert_eq!(of(&a), vec![Some(tick(Some(0.5), 5)), None]);
        assert_eq!(of(&b), vec![Some(tick(Some(0.1), 1))]);
        // With a sink, the console makes no bar of its own.
        assert!(b.phase.lock().unwrap().is_none());
    }

    #[test]
    fn a_line_says_the_phase_its_share_and_what_it_reads() {
        let t = tick(Some(0.35), 10);
        assert_eq!(
            plain_line(&t, "ε1 0.10 %, σ1/σ3 2.000, 12 steps/s"),
            "shear ctc: 35 % (ε1 0.10 %, σ1/σ3 2.000, 12 steps/s)"
        );
        let t = tick(None, 1200);
        assert_eq!(plain_line(&t, ""), "shear ctc: step 1200");
    }

    #[test]
    fn no_eta_or_rate_before_they_are_known() {
        let p = Phase::new(&tick(Some(0.0), 0));
        // Just started: neither a rate nor an ETA (the old bar said "0% eta 0s").
        let m = p.message(&tick(Some(0.5), 500));
        assert_eq!(m, "ε1 0.10 %, σ1/σ3 2.000");
        let late = Phase {
            started: Instant::now() - Duration::from_secs(10),
            ..Phase::new(&tick(Some(0.0), 0))
        };
        let m = late.message(&tick(Some(0.5), 500));
        assert!(m.contains("50 steps/s") && m.contains("eta 10s"), "{m}");
        // A resumed phase counts its rate and ETA from where it resumed.
        let resumed = Phase {
            started: Instant::now() - Duration::from_secs(10),
            ..Phase::new(&tick(Some(0.5), 500))
        };
        let m = resumed.message(&tick(Some(0.75), 750));
        assert!(m.contains("25 steps/s") && m.contains("eta 10s"), "{m}");
    }

    #[test]
    fn a_phase_of_known_length_has_twenty_slots() {
        let slots: Vec<i64> = (0..=100).map(|k| slot(k as f64 / 100.0)).collect();
        let mut distinct = slots.clone();
        distinct.dedup();
        assert_eq!(distinct, (0..=20).collect::<Vec<_>>());
        // 1/20 in f64 rounding from a step count still counts as 5 %.
        assert_eq!(slot(1000.0 / 20000.0), 1);
        assert_eq!(slot(0.1 * 3.0 / 6.0), 1);
    }

    #[test]
    fn durations_read_as_a_clock() {
        assert_eq!(duration(45.2), "45s");
        assert_eq!(duration(185.0), "3m 05s");
        assert_eq!(duration(3720.0), "1h 02m");
    }
}
