//! The critical-state reading of a study (`configs/studies/critical_state.toml`): where a study
//! shears drained CTC runs to a large strain (|ε1| ≥ `LARGE_STRAIN`), `collect` takes each run's
//! critical state (the mean of e, p and q over its last `WINDOW` of ε1) with its stationarity
//! (`measure::stationary`, the criterion of the run's own summary, judged again from the series
//! so that runs of several builds are judged alike, with the drifts' standard errors), fits the critical state line — e = Γ − λ ln(p/1 kPa) and q = M p, each with its
//! standard error —, compares dense and loose samples at each pressure, says where each
//! constant-volume run ends against that line, and draws e–log p and q–p:
//! critical_state.md/.json, critical_state_e_logp.png and critical_state_q_p.png.

use super::collect::StudyRow;
use super::collect::{titled, write_tables};
use super::files::task_dir;
use super::plan::{config_of, Plan};
use crate::measure::Invariants;
use crate::records::{self, Row, Stationarity, Status, StressPath};
use crate::report::stats::{fit_line, mean_sd, through_origin};
use crate::report::{Axis, Style, XyCurve};
use anyhow::{Context, Result};
use std::path::Path;

/// Runs that reach this |ε1| are read for their critical state.
pub const LARGE_STRAIN: f64 = 0.25;
/// The last stretch of ε1 whose mean state is the run's critical state.
pub const WINDOW: f64 = 0.05;

/// What a run is: its sample's preparation friction (its density label), seed and pressure.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RunLabel {
    pub task: usize,
    pub prepare_friction: f64,
    pub seed: u64,
    pub confining_pressure_kpa: f64,
}

/// One drained run's critical state.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CriticalRun {
    #[serde(flatten)]
    pub label: RunLabel,
    pub e0: f64,
    /// Means over the window (kPa for p and q).
    pub e: f64,
    pub p_kpa: f64,
    pub q_kpa: f64,
    /// The change of q/p and e over its last `measure::stationary::WINDOW` of ε1, their
    /// standard errors and whether both are within their bounds (`measure::stationary::of_rows`).
    pub stationarity: Stationarity,
}

/// Where a constant-volume run ends against the critical state line (its mean over the last
/// `WINDOW`): on the line, q/p − M and e − (Γ − λ ln p) are both near zero.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CvEnd {
    #[serde(flatten)]
    pub label: RunLabel,
    pub eps1: f64,
    pub e: f64,
    pub p_kpa: f64,
    pub q_kpa: f64,
    pub ratio_minus_m: f64,
    pub e_minus_line: f64,
}

/// Dense against loose at one pressure (each the mean over its seeds): loose minus dense.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Gap {
    pub confining_pressure_kpa: f64,
    pub e: f64,
    pub ratio: f64,
}

/// What critical_state.json holds.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CriticalState {
    pub runs: Vec<CriticalRun>,
    /// e = Γ − λ ln(p/1 kPa): Γ, λ and their standard errors.
    pub gamma: f64,
    pub gamma_se: f64,
    pub lambda: f64,
    pub lambda_se: f64,
    /// q = M p through the origin, its standard error, and φ_cs = asin(3M/(6 + M)) (degrees).
    pub m: f64,
    pub m_se: f64,
    pub phi_cs_deg: f64,
    /// Per pressure with both densities: loose minus dense at the critical state.
    pub dense_loose_gap: Vec<Gap>,
    /// The largest |e| and |q/p| difference between two seeds of one density and pressure (NaN
    /// without such pairs): the seed scatter the gaps are compared with.
    pub seed_scatter_e: f64,
    pub seed_scatter_ratio: f64,
    /// The pooled standard deviation of e over the seeds of one density and pressure (NaN
    /// without repeats): each run's own scatter about its group's mean.
    pub seed_sd_e: f64,
    /// The drained runs judged stationary, and those judged at all (a run whose last
    /// `measure::stationary::WINDOW` reaches back to its peak is not).
    pub stationary_runs: usize,
    pub judged_runs: usize,
    /// Of the runs judged not stationary, those whose drift over its bound is beyond
    /// `measure::stationary::RESOLVED_SE` standard errors (`measure::stationary::drift_resolved`).
    pub resolved_drifts: usize,
    /// The constant-volume runs' ends against the line.
    pub cv_ends: Vec<CvEnd>,
}

/// A run's mean state over its last `WINDOW` of ε1 (Pa for p and q).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowState {
    pub eps1: f64,
    pub e: f64,
    pub p: f64,
    pub q: f64,
}

/// The critical state of a run's rows; None if it does not reach `LARGE_STRAIN`.
pub fn critical_of(rows: &[Row]) -> Option<WindowState> {
    let end = rows.last()?.eps1.abs();
    if end < LARGE_STRAIN {
        return None;
    }
    let tail: Vec<(&Row, Invariants)> = rows
        .iter()
        .filter(|r| r.eps1.abs() >= end - WINDOW)
        .map(|r| (r, Invariants::of_row(r)))
        .collect();
    let n = tail.len() as f64;
    let mean = |f: &dyn Fn(&(&Row, Invariants)) -> f64| tail.iter().map(f).sum::<f64>() / n;
    Some(WindowState {
        eps1: end,
        e: mean(&|t| t.0.void_ratio),
        p: mean(&|t| t.1.p),
        q: mean(&|t| t.1.q),
    })
}

/// The rows of every finished task of `path`, with its task id; a finished task whose series
/// cannot be read (or is not its summary's) is an error naming it, not a run left out.
fn finished_rows(
    dir: &Path,
    plan: &Plan,
    rows: &[StudyRow],
    path: StressPath,
) -> Result<Vec<(usize, Vec<Row>)>> {
    plan.tasks
        .iter()
        .zip(rows)
        .filter(|(t, r)| t.path == path && r.status == Status::Ok.name())
        .map(|(t, _)| {
            let series = records::read_series_rows(&task_dir(dir, t.id))
                .with_context(|| format!("task {} is finished, but its series", t.id))?;
            Ok((t.id, series))
        })
        .collect()
}

/// A task's label (its density, seed and pressure, from its config).
fn label_of(plan: &Plan, id: usize) -> Result<RunLabel> {
    let cfg = config_of(&plan.base, &plan.tasks[id].overrides)?;
    Ok(RunLabel {
        task: id,
        prepare_friction: cfg.prepare.friction,
        seed: cfg.sample.seed,
        confining_pressure_kpa: cfg.shear.confining_pressure / 1e3,
    })
}

/// Read the study's critical state (a study that declares `critical_state`); None until three
/// CTC runs or more have reached `LARGE_STRAIN`.
pub fn reading(dir: &Path, plan: &Plan, rows: &[StudyRow]) -> Result<Option<CriticalState>> {
    let mut runs = Vec::new();
    for (id, series) in finished_rows(dir, plan, rows, StressPath::Ctc)? {
        let Some(w) = critical_of(&series) else {
            continue;
        };
        runs.push(CriticalRun {
            label: label_of(plan, id)?,
            e0: series[0].void_ratio,
            e: w.e,
            p_kpa: w.p / 1e3,
            q_kpa: w.q / 1e3,
            stationarity: crate::measure::stationary::of_rows(&series),
        });
    }
    if runs.len() < 3 {
        return Ok(None);
    }
    let csl = fit_line(&runs.iter().map(|r| (r.p_kpa.ln(), r.e)).collect::<Vec<_>>());
    let (m, m_se) = through_origin(&runs.iter().map(|r| (r.p_kpa, r.q_kpa)).collect::<Vec<_>>());
    let (gamma, lambda) = (csl.intercept, -csl.slope);
    let mut cv_ends = Vec::new();
    for (id, series) in finished_rows(dir, plan, rows, StressPath::Cv)? {
        if let Some(w) = critical_of(&series) {
            let p_kpa = w.p / 1e3;
            cv_ends.push(CvEnd {
                label: label_of(plan, id)?,
                eps1: w.eps1,
                e: w.e,
                p_kpa,
                q_kpa: w.q / 1e3,
                ratio_minus_m: w.q / w.p - m,
                e_minus_line: w.e - (gamma - lambda * p_kpa.ln()),
            });
        }
    }
    let judged = runs.iter().filter_map(|r| r.stationarity.stationary);
    Ok(Some(CriticalState {
        gamma,
        gamma_se: csl.intercept_se,
        lambda,
        lambda_se: csl.slope_se,
        m,
        m_se,
        phi_cs_deg: (3.0 * m / (6.0 + m)).asin().to_degrees(),
        dense_loose_gap: gaps(&runs),
        seed_scatter_e: seed_scatter(&runs, |r| r.e),
        seed_scatter_ratio: seed_scatter(&runs, |r| r.q_kpa / r.p_kpa),
        seed_sd_e: pooled_sd(&runs),
        stationary_runs: judged.clone().filter(|s| *s).count(),
        judged_runs: judged.count(),
        resolved_drifts: runs
            .iter()
            .filter(|r| crate::measure::stationary::drift_resolved(&r.stationarity))
            .count(),
        cv_ends,
        runs,
    }))
}

/// Loose minus dense at each pressure that has both, each the mean over its seeds.
fn gaps(runs: &[CriticalRun]) -> Vec<Gap> {
    let mut pressures: Vec<f64> = runs
        .iter()
        .map(|r| r.label.confining_pressure_kpa)
        .collect();
    pressures.sort_by(f64::total_cmp);
    pressures.dedup();
    let mean = |p: f64, friction: f64, f: fn(&CriticalRun) -> f64| {
        let v: Vec<f64> = runs
            .iter()
            .filter(|r| r.label.confining_pressure_kpa == p && r.label.prepare_friction == friction)
            .map(f)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    pressures
        .into_iter()
        .filter_map(|p| {
            let at = runs.iter().filter(|r| r.label.confining_pressure_kpa == p);
            let dense = at
                .clone()
                .map(|r| r.label.prepare_friction)
                .reduce(f64::min)?;
            let loose = at.map(|r| r.label.prepare_friction).reduce(f64::max)?;
            let gap = |f: fn(&CriticalRun) -> f64| mean(p, loose, f) - mean(p, dense, f);
            (loose > dense).then(|| Gap {
                confining_pressure_kpa: p,
                e: gap(|r| r.e),
                ratio: gap(|r| r.q_kpa / r.p_kpa),
            })
        })
        .collect()
}

/// The largest difference of `f` between two seeds of one density and pressure (NaN without).
fn seed_scatter(runs: &[CriticalRun], f: fn(&CriticalRun) -> f64) -> f64 {
    let mut worst = f64::NAN;
    for (i, a) in runs.iter().enumerate() {
        for b in &runs[i + 1..] {
            let (la, lb) = (&a.label, &b.label);
            let same = la.prepare_friction == lb.prepare_friction
                && la.confining_pressure_kpa == lb.confining_pressure_kpa
                && la.seed != lb.seed;
            if same {
                // `f64::max` ignores the NaN `worst` starts as.
                worst = (f(a) - f(b)).abs().max(worst);
            }
        }
    }
    worst
}

/// The pooled standard deviation of e within the groups (one density, one pressure) of two or
/// more seeds: √(Σ (e − ē_group)² / Σ (n_group − 1)).
fn pooled_sd(runs: &[CriticalRun]) -> f64 {
    let mut groups: Vec<Vec<f64>> = Vec::new();
    let mut keys: Vec<(f64, f64)> = Vec::new();
    for r in runs {
        let key = (r.label.prepare_friction, r.label.confining_pressure_kpa);
        match keys.iter().position(|k| *k == key) {
            Some(g) => groups[g].push(r.e),
            None => {
                keys.push(key);
                groups.push(vec![r.e]);
            }
        }
    }
    let (mut ss, mut dof) = (0.0, 0usize);
    for g in groups.iter().filter(|g| g.len() > 1) {
        let (m, _) = mean_sd(g);
        ss += g.iter().map(|e| (e - m).powi(2)).sum::<f64>();
        dof += g.len() - 1;
    }
    (ss / dof as f64).sqrt()
}

/// Write the reading's table and figures into `dir`; false (nothing written) until it can be read.
/// `note` (`collect::partial_note`) heads the table where the reading is over some tasks only.
pub fn write(dir: &Path, plan: &Plan, rows: &[StudyRow], note: Option<&str>) -> Result<bool> {
    let Some(cs) = reading(dir, plan, rows)? else {
        return Ok(false);
    };
    write_tables(dir, "critical_state", &cs, &markdown(&cs), note)?;
    figures(dir, plan, rows, &cs, note)?;
    Ok(true)
}

fn markdown(cs: &CriticalState) -> String {
    let mut s = format!(
        "| task | μ_prep | seed | σ3 (kPa) | e0 | e_cs | p_cs (kPa) | q_cs (kPa) | q/p | Δ(q/p) ± se, Δe ± se over the last {:.0} % | stationary |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
        100.0 * crate::measure::stationary::WINDOW
    );
    for r in &cs.runs {
        let (l, st) = (&r.label, &r.stationarity);
        s += &format!(
            "| {} | {} | {} | {} | {:.4} | {:.4} | {:.1} | {:.1} | {:.3} | {}, {} | {} |\n",
            l.task,
            l.prepare_friction,
            l.seed,
            l.confining_pressure_kpa,
            r.e0,
            r.e,
            r.p_kpa,
            r.q_kpa,
            r.q_kpa / r.p_kpa,
            change(st.qp_change, st.qp_change_se, 3),
            change(st.e_change, st.e_change_se, 4),
            verdict(st)
        );
    }
    s += &format!(
        "\nCritical state line: e = Γ − λ ln(p/1 kPa), Γ = {:.4} ± {:.4}, λ = {:.4} ± {:.4}; \
         q = M p, M = {:.3} ± {:.3} (φ_cs = {:.1}°).\n",
        cs.gamma, cs.gamma_se, cs.lambda, cs.lambda_se, cs.m, cs.m_se, cs.phi_cs_deg
    );
    s += &stationary_text(cs);
    for g in &cs.dense_loose_gap {
        s += &format!(
            "\nAt σ3 = {} kPa, loose − dense at the critical state (means over the seeds): e {:+.4} ({}), q/p {:+.3} ({})",
            g.confining_pressure_kpa,
            g.e,
            against_scatter(g.e, cs.seed_scatter_e),
            g.ratio,
            against_scatter(g.ratio, cs.seed_scatter_ratio)
        );
    }
    s += &match cs.seed_scatter_e.is_nan() {
        true => "\n\nSeed scatter at the critical state: one seed per density and pressure, none to read\n".to_string(),
        false => format!(
            "\n\nSeed scatter at the critical state (largest difference of two seeds): e {:.4}, q/p {:.3}; \
             pooled standard deviation of one run's e_cs about its group's mean: {:.4}\n",
            cs.seed_scatter_e, cs.seed_scatter_ratio, cs.seed_sd_e
        ),
    };
    s + &cv_markdown(&cs.cv_ends)
}

/// How many drained runs are stationary, by which criterion, and how the others drift: one
/// sentence each, none inside another's parentheses.
fn stationary_text(cs: &CriticalState) -> String {
    use crate::measure::stationary::{E_CHANGE_MAX, QP_CHANGE_MAX, RESOLVED_SE, WINDOW};
    let window = 100.0 * WINDOW;
    let unjudged = match cs.runs.len() - cs.judged_runs {
        0 => String::new(),
        n => format!(
            "; {n} more are not judged, their last {window:.0} % of ε1 reaching back to the peak"
        ),
    };
    format!(
        "\nStationary: {} of the {} runs judged{unjudged}. A run is stationary where, over the last \
         {window:.0} % of ε1, |Δ(q/p)| ≤ {QP_CHANGE_MAX} and |Δe| ≤ {E_CHANGE_MAX}, each drift being \
         the least-squares slope times the window and its standard error counted over the window's \
         independent stretches. Of the {} not stationary, {} drift by more than {RESOLVED_SE} \
         standard errors; the others drift within their own fluctuation.\n",
        cs.stationary_runs,
        cs.judged_runs,
        cs.judged_runs - cs.stationary_runs,
        cs.resolved_drifts,
    )
}

/// A drift and its standard error in a table cell, signed to `digits` ("–" where the run's
/// window was not read).
fn change(x: f64, se: f64, digits: usize) -> String {
    match (x.is_finite(), se.is_finite()) {
        (true, true) => format!("{x:+.digits$} ± {se:.digits$}"),
        (true, false) => format!("{x:+.digits$}"),
        _ => "–".into(),
    }
}

/// A run's stationarity in a table cell: a "no" says whether its drift is resolved from its
/// fluctuation (`measure::stationary::drift_resolved`).
fn verdict(st: &Stationarity) -> String {
    use crate::measure::stationary::{drift_resolved, RESOLVED_SE};
    match st.stationary {
        Some(true) => "yes".into(),
        Some(false) if drift_resolved(st) => "no".into(),
        Some(false) => format!("no (drift within {RESOLVED_SE} se)"),
        None => "not judged".into(),
    }
}

/// How a dense–loose gap compares with the seed scatter (NaN: one seed, nothing to compare).
fn against_scatter(gap: f64, scatter: f64) -> &'static str {
    if scatter.is_nan() {
        "one seed: no seed scatter to compare with"
    } else if gap.abs() <= scatter {
        "within the seed scatter"
    } else {
        "outside the seed scatter"
    }
}

/// The constant-volume runs' ends against the critical state line.
fn cv_markdown(ends: &[CvEnd]) -> String {
    if ends.is_empty() {
        return String::new();
    }
    let mut s = format!(
        "\nConstant-volume runs at their end (means over the last {:.0} % of ε1) against the line:\n\n\
         | task | μ_prep | seed | σ3 (kPa) | ε1 | e | p (kPa) | q (kPa) | q/p − M | e − (Γ − λ ln p) |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
        100.0 * WINDOW
    );
    for c in ends {
        let l = &c.label;
        s += &format!(
            "| {} | {} | {} | {} | {:.3} | {:.4} | {:.1} | {:.1} | {:+.3} | {:+.4} |\n",
            l.task,
            l.prepare_friction,
            l.seed,
            l.confining_pressure_kpa,
            c.eps1,
            c.e,
            c.p_kpa,
            c.q_kpa,
            c.ratio_minus_m,
            c.e_minus_line
        );
    }
    s
}

/// critical_state_e_logp.png (e against p on a log axis: each drained run's path, its critical
/// state, the line) and critical_state_q_p.png (q against p: the drained and constant-volume
/// paths, the critical states, q = M p); titled with `note` where there is one.
fn figures(
    dir: &Path,
    plan: &Plan,
    rows: &[StudyRow],
    cs: &CriticalState,
    note: Option<&str>,
) -> Result<()> {
    let path_of = |rows: &[Row], f: fn(&Invariants, &Row) -> (f64, f64)| -> Vec<(f64, f64)> {
        rows.iter()
            .filter(|r| r.eps1 > 0.0)
            .map(|r| f(&Invariants::of_row(r), r))
            .collect()
    };
    let (mut e_p, mut q_p) = fitted(cs);
    let line = |label: String, points| XyCurve::new(label, Style::Line, points);
    for (id, series) in finished_rows(dir, plan, rows, StressPath::Ctc)? {
        if cs.runs.iter().any(|r| r.label.task == id) {
            let label = run_label(plan, id, "CTC")?;
            e_p.push(line(
                label.clone(),
                path_of(&series, |v, r| (v.p / 1e3, r.void_ratio)),
            ));
            q_p.push(line(label, path_of(&series, |v, _| (v.p / 1e3, v.q / 1e3))));
        }
    }
    for (id, series) in finished_rows(dir, plan, rows, StressPath::Cv)? {
        let label = run_label(plan, id, "CV")?;
        q_p.push(line(label, path_of(&series, |v, _| (v.p / 1e3, v.q / 1e3))));
    }
    // Both against p on a log axis: constant-volume paths span decades (dense ones dilate to
    // MPa, loose ones towards zero).
    let p = Axis::log("mean stress p (kPa)");
    let title = titled("e against p: drained CTC and the critical state line", note);
    let e = Axis::linear("void ratio e (–)");
    crate::report::write_xy(dir, ("critical_state_e_logp", &title), (&p, &e), e_p)?;
    let title = titled(
        "q against p: drained CTC, constant volume (CV), q = M p",
        note,
    );
    let q = Axis::log("deviator stress q (kPa)");
    crate::report::write_xy(dir, ("critical_state_q_p", &title), (&p, &q), q_p)
}

/// The critical states and the fitted lines: of e against p (the critical state line) and of q
/// against p (q = M p).
fn fitted(cs: &CriticalState) -> (Vec<XyCurve>, Vec<XyCurve>) {
    let line = XyCurve::new;
    let (p_lo, p_hi) = cs.runs.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), r| {
        (lo.min(r.p_kpa), hi.max(r.p_kpa))
    });
    let ps: Vec<f64> = (0..=20)
        .map(|k| p_lo * 0.7 * (p_hi * 1.4 / (p_lo * 0.7)).powf(k as f64 / 20.0))
        .collect();
    let states = |y: fn(&CriticalRun) -> f64| {
        let points = cs.runs.iter().map(|r| (r.p_kpa, y(r))).collect();
        line("critical states".into(), Style::Markers, points)
    };
    let e_p = vec![
        states(|r| r.e),
        line(
            format!(
                "e = {:.3} {} {:.4} ln p",
                cs.gamma,
                if cs.lambda < 0.0 { "+" } else { "−" },
                cs.lambda.abs()
            ),
            Style::Line,
            ps.iter()
                .map(|&p| (p, cs.gamma - cs.lambda * p.ln()))
                .collect(),
        ),
    ];
    let q_p = vec![
        states(|r| r.q_kpa),
        line(
            format!("q = {:.3} p", cs.m),
            Style::Line,
            // Across the constant-volume paths' decades too.
            [p_lo / 100.0, p_hi * 10.0]
                .iter()
                .map(|&p| (p, cs.m * p))
                .collect(),
        ),
    ];
    (e_p, q_p)
}

/// A run's curve label: `kind` (CTC, CV), its density, pressure and (other than 1) seed.
fn run_label(plan: &Plan, id: usize, kind: &str) -> Result<String> {
    let cfg = config_of(&plan.base, &plan.tasks[id].overrides)?;
    let density = if cfg.prepare.friction > 0.0 {
        "loose"
    } else {
        "dense"
    };
    let seed = match cfg.sample.seed {
        1 => String::new(),
        k => format!(", seed {k}"),
    };
    let kpa = cfg.shear.confining_pressure / 1e3;
    Ok(format!("{kind} {density} {kpa} kPa{seed}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_critical_state_is_the_mean_of_the_last_window() {
        // e falling linearly by 0.01 per unit ε1, q/p steady at 1.2 (σ1 = 2.2, σ3 = 1 … p = 1.4,
        // q = 1.2: ratio 6/7): the window's mean is exact.
        let rows: Vec<Row> = (0..=300)
            .map(|k| {
                let eps1 = k as f64 * 1e-3;
                Row {
                    eps1,
                    void_ratio: 0.6 - 0.01 * eps1,
                    s1: 2.2e5,
                    s2: 1e5,
                    s3: 1e5,
                    ..Row::default()
                }
            })
            .collect();
        let WindowState { eps1, e, p, q } = critical_of(&rows).unwrap();
        assert!((eps1 - 0.3).abs() < 1e-12);
        assert!((e - (0.6 - 0.01 * 0.275)).abs() < 1e-12, "{e}");
        assert!((p - 1.4e5).abs() < 1e-6 && (q - 1.2e5).abs() < 1e-6);
        assert!(
            critical_of(&rows[..200]).is_none(),
            "20 % is not large enough"
        );
    }

    fn run(friction: f64, seed: u64, p: f64, e: f64, ratio: f64) -> CriticalRun {
        CriticalRun {
            label: RunLabel {
                task: 0,
                prepare_friction: friction,
                seed,
                confining_pressure_kpa: p,
            },
            e0: 0.7,
            e,
            p_kpa: p,
            q_kpa: ratio * p,
            stationarity: Stationarity::default(),
        }
    }

    #[test]
    fn seeds_pool_their_scatter_and_densities_compare_by_their_means() {
        let runs = [
            run(0.0, 1, 100.0, 1.0, 0.70),
            run(0.0, 2, 100.0, 3.0, 0.74),
            run(0.5, 1, 100.0, 2.0, 0.75),
            run(0.5, 2, 100.0, 4.0, 0.75),
            run(0.5, 3, 100.0, 6.0, 0.78),
            run(0.0, 1, 400.0, 9.0, 0.70),
        ];
        // Groups {1, 3} and {2, 4, 6}: squares 2 + 8 over 1 + 2 degrees of freedom.
        assert!((pooled_sd(&runs) - (10.0f64 / 3.0).sqrt()).abs() < 1e-12);
        // 100 kPa: loose mean 4 − dense mean 2 (q/p 0.76 − 0.72); 400 kPa has one density only.
        let g = gaps(&runs);
        assert_eq!(g.len(), 1);
        assert_eq!((g[0].confining_pressure_kpa, g[0].e), (100.0, 2.0));
        assert!((g[0].ratio - 0.04).abs() < 1e-12, "{g:?}");
        assert_eq!(seed_scatter(&runs, |r| r.e), 4.0);
        assert!((seed_scatter(&runs, |r| r.q_kpa / r.p_kpa) - 0.04).abs() < 1e-12);
    }

    #[test]
    fn one_seed_has_no_scatter_to_be_within_or_outside_of() {
        let runs = [
            run(0.0, 1, 100.0, 0.70, 0.74),
            run(0.5, 1, 100.0, 0.71, 0.75),
        ];
        let scatter = seed_scatter(&runs, |r| r.e);
        assert!(scatter.is_nan());
        assert_eq!(
            against_scatter(0.01, scatter),
            "one seed: no seed scatter to compare with"
        );
        assert_eq!(against_scatter(0.01, 0.02), "within the seed scatter");
        assert_eq!(against_scatter(-0.03, 0.02), "outside the seed scatter");
        let cs = CriticalState {
            gamma: 0.7,
            gamma_se: 0.0,
            lambda: 0.0,
            lambda_se: 0.0,
            m: 0.75,
            m_se: 0.0,
            phi_cs_deg: 19.4,
            dense_loose_gap: gaps(&runs),
            seed_scatter_e: scatter,
            seed_scatter_ratio: seed_scatter(&runs, |r| r.q_kpa / r.p_kpa),
            seed_sd_e: pooled_sd(&runs),
            stationary_runs: 0,
            resolved_drifts: 0,
            judged_runs: 0,
            cv_ends: Vec::new(),
            runs: runs.to_vec(),
        };
        let md = markdown(&cs);
        assert!(!md.contains("NaN"), "{md}");
        assert!(md.contains("one seed per density and pressure"), "{md}");
        // Each sentence reads once: no parentheses inside parentheses, no count said twice.
        let cs = CriticalState {
            stationary_runs: 1,
            judged_runs: 1,
            ..cs
        };
        let md = markdown(&cs);
        for line in md.lines() {
            let depth = line.chars().fold((0i32, 0i32), |(d, max), c| match c {
                '(' => (d + 1, max.max(d + 1)),
                ')' => (d - 1, max),
                _ => (d, max),
            });
            assert!(depth.1 <= 1, "nested parentheses: {line}");
        }
        assert!(
            md.contains("Stationary: 1 of the 1 runs judged; 1 more are not judged"),
            "{md}"
        );
    }
}
