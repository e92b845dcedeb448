//! What was run, for the report's runs table and the caption under every figure: N, σ3, the
//! axial strain rate, dt, the engine, the strain reached, the keys set away from the built-in
//! paper config, and the triax that wrote the report; and whether the paper's checks apply in
//! full (`reduced`).

use super::plot::format_number;
use super::series::Run;
use super::stats;
use crate::config::Config;
use serde::Serialize;

/// The paper's sample and strain: a run of fewer spheres or a shorter shear makes the paper's
/// checks indicative only.
pub const PAPER_PARTICLES: usize = 8000;
pub const PAPER_STRAIN: f64 = 0.10;

/// One run's conditions (None where its files do not say).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Conditions {
    /// Spheres (the run's summary, else its config).
    pub particles: Option<usize>,
    /// σ3 = `shear.confining_pressure` (Pa).
    pub confining_pa: Option<f64>,
    /// Axial strain rate `shear.strain_per_step / run.dt` (1/s).
    pub strain_rate: Option<f64>,
    /// `run.dt` (s).
    pub dt: Option<f64>,
    /// The engine (cpu, gpu) and its device.
    pub engine: Option<String>,
    pub device: Option<String>,
    /// The largest |ε1| of the series, with its sign (–).
    pub eps1_reached: Option<f64>,
    /// "key=value" for every config key that differs from the built-in paper config.
    pub overrides: Vec<String>,
}

impl Conditions {
    pub fn of(run: &Run) -> Self {
        let cfg = run.config.as_ref();
        let summary = run.summary.as_ref();
        let known = |s: &str| Some(s.to_string()).filter(|s| !s.is_empty());
        Conditions {
            particles: summary
                .map(|s| s.particles)
                .filter(|&n| n > 0)
                .or(cfg.map(|c| c.sample.particles)),
            confining_pa: cfg.map(|c| c.shear.confining_pressure),
            strain_rate: cfg.map(|c| c.shear.strain_per_step / c.run.dt),
            dt: cfg.map(|c| c.run.dt),
            engine: summary.and_then(|s| known(&s.backend)),
            device: summary.and_then(|s| known(&s.device)),
            eps1_reached: stats::finite_range(&run.series.eps1)
                .map(|(lo, hi)| if -lo > hi { lo } else { hi }),
            overrides: cfg.map(overrides).unwrap_or_default(),
        }
    }

    /// "N = 1000 · σ3 = 100 kPa · ε̇1 = 0.2 /s · dt = 1 µs · cpu · to ε1 = 2 %": what is known.
    pub fn line(&self) -> String {
        let mut parts = Vec::new();
        if let Some(n) = self.particles {
            parts.push(format!("N = {n}"));
        }
        if let Some(p) = self.confining_pa {
            parts.push(format!("σ3 = {} kPa", format_number(p / 1e3)));
        }
        if let Some(r) = self.strain_rate {
            parts.push(format!("ε̇1 = {} /s", format_number(r)));
        }
        if let Some(dt) = self.dt {
            parts.push(format!("dt = {} µs", format_number(dt * 1e6)));
        }
        if let Some(e) = &self.engine {
            parts.push(e.clone());
        }
        if let Some(e) = self.eps1_reached {
            parts.push(format!("to ε1 = {} %", format_number(100.0 * e)));
        }
        parts.join(" · ")
    }

    /// Why the paper's checks are only indicative for this run, if they are.
    fn reduced(&self) -> Option<String> {
        let few = self.particles.filter(|&n| n < PAPER_PARTICLES);
        let short = self.eps1_reached.filter(|e| e.abs() < PAPER_STRAIN - 1e-9);
        let mut why = Vec::new();
        if let Some(n) = few {
            why.push(format!("N = {n} < {PAPER_PARTICLES}"));
        }
        if let Some(e) = short {
            why.push(format!(
                "ε1 = {} % < {} %",
                format_number(100.0 * e),
                format_number(100.0 * PAPER_STRAIN)
            ));
        }
        (!why.is_empty()).then(|| why.join(", "))
    }
}

/// The keys of `cfg` that differ from the built-in paper config, as "key=value" in file order.
pub fn overrides(cfg: &Config) -> Vec<String> {
    let (Ok(now), Ok(paper)) = (
        toml::Value::try_from(cfg),
        toml::Value::try_from(Config::default()),
    ) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    differ("", &now, &paper, &mut out);
    out
}

fn differ(prefix: &str, now: &toml::Value, paper: &toml::Value, out: &mut Vec<String>) {
    match (now, paper) {
        (toml::Value::Table(a), toml::Value::Table(b)) => {
            for (k, v) in a {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match b.get(k) {
                    Some(w) => differ(&key, v, w, out),
                    None => out.push(format!("{key}={v}")),
                }
            }
        }
        (a, b) if a != b => out.push(format!("{prefix}={a}")),
        _ => {}
    }
}

/// The triax that writes the report.
pub fn version() -> String {
    format!("triax {}", env!("CARGO_PKG_VERSION"))
}

/// The caption under a figure of `runs` labelled `labels`: their conditions (one line where they
/// agree, one per run where not), the keys set, and the triax that drew it.
pub fn caption(runs: &[(&Run, &str)]) -> Vec<String> {
    /// Characters a caption line holds at the figures' width.
    const WIDTH: usize = 120;
    let all: Vec<Conditions> = runs.iter().map(|(r, _)| Conditions::of(r)).collect();
    let mut lines = Vec::new();
    let first = all.first().map(Conditions::line).unwrap_or_default();
    if all.iter().all(|c| c.line() == first) {
        lines.push(first);
    } else {
        for ((_, label), c) in runs.iter().zip(&all) {
            lines.push(format!("{label}: {}", c.line()));
        }
    }
    if let Some(set) = sets_line(runs, &all) {
        lines.push(set);
    }
    if let Some(last) = lines.last_mut() {
        *last = format!("{last} · {}", version());
    } else {
        lines.push(version());
    }
    lines.into_iter().map(|l| clip(l, WIDTH)).collect()
}

/// The keys set: those every run set once, then each run's others under its label, so that a key
/// two runs set apart (`shear.max_axial_strain` 0.01 and 0.02) is never read as set in both.
fn sets_line(runs: &[(&Run, &str)], all: &[Conditions]) -> Option<String> {
    let common: Vec<&String> = all.first().map_or(vec![], |c| {
        let in_all = |o: &&String| all.iter().all(|c| c.overrides.contains(o));
        c.overrides.iter().filter(in_all).collect()
    });
    let mut parts = vec![common
        .iter()
        .map(|o| o.as_str())
        .collect::<Vec<_>>()
        .join(", ")];
    for ((_, label), c) in runs.iter().zip(all) {
        let own: Vec<&str> = c
            .overrides
            .iter()
            .filter(|o| !common.contains(o))
            .map(|o| o.as_str())
            .collect();
        if !own.is_empty() {
            parts.push(format!("{label}: {}", own.join(", ")));
        }
    }
    parts.retain(|p| !p.is_empty());
    (!parts.is_empty()).then(|| format!("set: {}", parts.join("; ")))
}

/// `text` cut to `width` characters, an ellipsis marking the cut.
fn clip(text: String, width: usize) -> String {
    if text.chars().count() <= width {
        return text;
    }
    let mut cut: String = text.chars().take(width - 1).collect();
    cut.push('…');
    cut
}

/// Why the paper's checks on `runs` are only indicative ("N = 1000 < 8000, ε1 = 2 % < 10 %"),
/// if they are: a run of fewer spheres than the paper's or one short of its 10 %.
pub fn reduced(runs: &[&Run]) -> Option<String> {
    let mut why: Vec<String> = Vec::new();
    for r in runs {
        if let Some(w) = Conditions::of(r).reduced() {
            if !why.contains(&w) {
                why.push(w);
            }
        }
    }
    (!why.is_empty()).then(|| why.join("; "))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::{Series, StressPath, Summary};

    fn run(sets: &[&str], eps1_end: f64, particles: usize) -> Run {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Run {
            path: StressPath::Ctc,
            label: "CTC".into(),
            dir: "ctc".into(),
            series: Series {
                eps1: vec![0.0, eps1_end / 2.0, eps1_end],
                ..Series::default()
            },
            summary: Some(Summary {
                particles,
                backend: "cpu".into(),
                ..Summary::unknown(StressPath::Ctc)
            }),
            config: Some(Config::from_toml("", &sets).unwrap()),
        }
    }

    #[test]
    fn a_run_says_its_size_stress_rate_step_engine_and_strain() {
        let r = run(&["shear.max_axial_strain=0.02"], 0.02, 1000);
        let c = Conditions::of(&r);
        assert_eq!(
            c.line(),
            "N = 1000 · σ3 = 100 kPa · ε̇1 = 0.2 /s · dt = 1 µs · cpu · to ε1 = 2 %"
        );
        assert_eq!(c.overrides, ["shear.max_axial_strain=0.02"]);
        let lines = caption(&[(&r, "CTC"), (&r, "CTC again")]);
        assert_eq!(lines.len(), 2, "{lines:?}");
        assert!(lines[1].starts_with("set: shear.max_axial_strain=0.02 · triax "));
    }

    #[test]
    fn runs_of_different_conditions_get_a_line_each() {
        let a = run(&[], 0.1, 8000);
        let b = run(&["shear.confining_pressure=200000.0"], 0.1, 8000);
        let lines = caption(&[(&a, "low"), (&b, "high")]);
        assert!(
            lines[0].starts_with("low: N = 8000 · σ3 = 100 kPa"),
            "{lines:?}"
        );
        assert!(
            lines[1].starts_with("high: N = 8000 · σ3 = 200 kPa"),
            "{lines:?}"
        );
        assert_eq!(
            lines[2],
            format!(
                "set: high: shear.confining_pressure=200000.0 · {}",
                version()
            )
        );
    }

    /// Runs that set one key apart: the caption said "set: …=0.01, …=0.02", as if both were set
    /// in each run; now what all set, then each run's own.
    #[test]
    fn a_key_set_apart_is_said_per_run() {
        let common = "sample.particles=1000";
        let a = run(&[common, "shear.max_axial_strain=0.01"], 0.01, 1000);
        let b = run(&[common, "shear.max_axial_strain=0.02"], 0.02, 1000);
        let lines = caption(&[(&a, "TT"), (&b, "CTC")]);
        let want = "set: sample.particles=1000; TT: shear.max_axial_strain=0.01; \
                    CTC: shear.max_axial_strain=0.02 · ";
        assert!(lines.last().unwrap().starts_with(want), "{lines:?}");
    }

    #[test]
    fn the_checks_are_indicative_below_the_papers_size_or_strain() {
        assert_eq!(reduced(&[&run(&[], 0.1, 8000)]), None);
        assert_eq!(
            reduced(&[&run(&[], 0.02, 1000)]).as_deref(),
            Some("N = 1000 < 8000, ε1 = 2 % < 10 %")
        );
        assert_eq!(
            reduced(&[&run(&[], 0.1, 8000), &run(&[], 0.05, 8000)]).as_deref(),
            Some("ε1 = 5 % < 10 %")
        );
    }
}
