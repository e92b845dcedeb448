//! The critical-state reading of a study (`configs/studies/critical_state.toml`): where a study
//! shears drained CTC runs to a large strain (|ε1| ≥ `LARGE_STRAIN`), `collect` takes each run's
//! critical state (the mean of e, p and q over its last `WINDOW` of ε1, with how much e and q/p
//! still drift there), fits the critical state line — e = Γ − λ ln(p/1 kPa) and q = M p, each with
//! its standard error — compares dense and loose samples at each pressure, and draws e–log p and
//! q–p with the constant-volume paths heading to the line: critical_state.md/.json,
//! critical_state_e_logp.png and critical_state_q_p.png.

use super::collect::write_tables;
use super::collect::StudyRow;
use super::files::task_dir;
use super::plan::{config_of, Plan};
use crate::measure::Invariants;
use crate::records::{self, Row, Status, StressPath};
use crate::report::stats::{fit_line, mean_sd, through_origin};
use crate::report::{Axis, Style, XyCurve};
use anyhow::Result;
use std::path::Path;

/// Runs that reach this |ε1| are read for their critical state.
pub const LARGE_STRAIN: f64 = 0.25;
/// The last stretch of ε1 whose mean state is the run's critical state.
pub const WINDOW: f64 = 0.05;

/// One drained run's critical state.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CriticalRun {
    pub task: usize,
    /// The sample's preparation friction (its density label) and seed.
    pub prepare_friction: f64,
    pub seed: u64,
    pub confining_pressure_kpa: f64,
    pub e0: f64,
    /// Means over the window (kPa for p and q).
    pub e: f64,
    pub p_kpa: f64,
    pub q_kpa: f64,
    /// Change over the window of the linear fits of e and of q/p against ε1: a run at its
    /// critical state has both near zero.
    pub e_drift: f64,
    pub ratio_drift: f64,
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
    /// Per pressure with both densities: the pressure (kPa) and e_loose − e_dense at the end
    /// (each the mean over its seeds).
    pub dense_loose_gap: Vec<(f64, f64)>,
    /// The largest |e| difference between two seeds of one density and pressure (NaN without
    /// such pairs): the seed scatter the gap is compared with.
    pub seed_scatter_e: f64,
    /// The pooled standard deviation of e over the seeds of one density and pressure (NaN
    /// without repeats): each run's own scatter about its group's mean.
    pub seed_sd_e: f64,
    /// Mean and standard deviation over the drained runs of the drifts over the window (Δe and
    /// Δ(q/p)): at a critical state both means are near zero against their spread.
    pub e_drift_mean_sd: (f64, f64),
    pub ratio_drift_mean_sd: (f64, f64),
}

/// A run's mean state over its last `WINDOW` of ε1 (Pa for p and q), and the drifts of e and q/p
/// there (the change of their linear fits against ε1 over the window).
#[derive(Clone, Copy, Debug)]
pub struct WindowState {
    pub e: f64,
    pub p: f64,
    pub q: f64,
    pub e_drift: f64,
    pub ratio_drift: f64,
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
    let drift = |f: &dyn Fn(&(&Row, Invariants)) -> f64| {
        let pts: Vec<(f64, f64)> = tail.iter().map(|t| (t.0.eps1.abs(), f(t))).collect();
        fit_line(&pts).slope * WINDOW
    };
    Some(WindowState {
        e: mean(&|t| t.0.void_ratio),
        p: mean(&|t| t.1.p),
        q: mean(&|t| t.1.q),
        e_drift: drift(&|t| t.0.void_ratio),
        ratio_drift: drift(&|t| t.1.q / t.1.p),
    })
}

/// The rows of every finished task of `path`, with its task id.
fn finished_rows(
    dir: &Path,
    plan: &Plan,
    rows: &[StudyRow],
    path: StressPath,
) -> Vec<(usize, Vec<Row>)> {
    plan.tasks
        .iter()
        .zip(rows)
        .filter(|(t, r)| t.path == path && r.status == Status::Ok.name())
        .filter_map(|(t, _)| {
            let f = std::fs::File::open(task_dir(dir, t.id).join(records::SERIES_FILE)).ok()?;
            Some((t.id, records::read_rows(f).ok()?))
        })
        .collect()
}

/// Read the study's critical state (a study that declares `critical_state`); None until three
/// CTC runs or more have reached `LARGE_STRAIN`.
pub fn reading(dir: &Path, plan: &Plan, rows: &[StudyRow]) -> Result<Option<CriticalState>> {
    let mut runs = Vec::new();
    for (id, series) in finished_rows(dir, plan, rows, StressPath::Ctc) {
        let Some(w) = critical_of(&series) else {
            continue;
        };
        let cfg = config_of(&plan.base, &plan.tasks[id].overrides)?;
        runs.push(CriticalRun {
            task: id,
            prepare_friction: cfg.prepare.friction,
            seed: cfg.sample.seed,
            confining_pressure_kpa: cfg.shear.confining_pressure / 1e3,
            e0: series[0].void_ratio,
            e: w.e,
            p_kpa: w.p / 1e3,
            q_kpa: w.q / 1e3,
            e_drift: w.e_drift,
            ratio_drift: w.ratio_drift,
        });
    }
    if runs.len() < 3 {
        return Ok(None);
    }
    let csl = fit_line(&runs.iter().map(|r| (r.p_kpa.ln(), r.e)).collect::<Vec<_>>());
    let (m, m_se) = through_origin(&runs.iter().map(|r| (r.p_kpa, r.q_kpa)).collect::<Vec<_>>());
    Ok(Some(CriticalState {
        gamma: csl.intercept,
        gamma_se: csl.intercept_se,
        lambda: -csl.slope,
        lambda_se: csl.slope_se,
        m,
        m_se,
        phi_cs_deg: (3.0 * m / (6.0 + m)).asin().to_degrees(),
        dense_loose_gap: gaps(&runs),
        seed_scatter_e: seed_scatter(&runs),
        seed_sd_e: pooled_sd(&runs),
        e_drift_mean_sd: mean_sd(&runs.iter().map(|r| r.e_drift).collect::<Vec<_>>()),
        ratio_drift_mean_sd: mean_sd(&runs.iter().map(|r| r.ratio_drift).collect::<Vec<_>>()),
        runs,
    }))
}

/// The e of the loosest minus the densest sample at each pressure that has both, each the mean
/// over its seeds.
fn gaps(runs: &[CriticalRun]) -> Vec<(f64, f64)> {
    let mut pressures: Vec<f64> = runs.iter().map(|r| r.confining_pressure_kpa).collect();
    pressures.sort_by(f64::total_cmp);
    pressures.dedup();
    let mean_e = |p: f64, friction: f64| {
        let e: Vec<f64> = runs
            .iter()
            .filter(|r| r.confining_pressure_kpa == p && r.prepare_friction == friction)
            .map(|r| r.e)
            .collect();
        e.iter().sum::<f64>() / e.len() as f64
    };
    pressures
        .into_iter()
        .filter_map(|p| {
            let at = runs.iter().filter(|r| r.confining_pressure_kpa == p);
            let dense = at.clone().map(|r| r.prepare_friction).reduce(f64::min)?;
            let loose = at.map(|r| r.prepare_friction).reduce(f64::max)?;
            (loose > dense).then(|| (p, mean_e(p, loose) - mean_e(p, dense)))
        })
        .collect()
}

/// The largest e difference between two seeds of one density and pressure.
fn seed_scatter(runs: &[CriticalRun]) -> f64 {
    let mut worst = f64::NAN;
    for (i, a) in runs.iter().enumerate() {
        for b in &runs[i + 1..] {
            let same = a.prepare_friction == b.prepare_friction
                && a.confining_pressure_kpa == b.confining_pressure_kpa
                && a.seed != b.seed;
            if same {
                worst = (a.e - b.e)
                    .abs()
                    .max(if worst.is_nan() { 0.0 } else { worst });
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
        let key = (r.prepare_friction, r.confining_pressure_kpa);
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
    figures(dir, plan, rows, &cs)?;
    Ok(true)
}

fn markdown(cs: &CriticalState) -> String {
    let mut s = String::from(
        "| task | μ_prep | seed | σ3 (kPa) | e0 | e_cs | p_cs (kPa) | q_cs (kPa) | q/p | Δe over the window | Δ(q/p) over the window |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in &cs.runs {
        s += &format!(
            "| {} | {} | {} | {} | {:.4} | {:.4} | {:.1} | {:.1} | {:.3} | {:+.4} | {:+.3} |\n",
            r.task,
            r.prepare_friction,
            r.seed,
            r.confining_pressure_kpa,
            r.e0,
            r.e,
            r.p_kpa,
            r.q_kpa,
            r.q_kpa / r.p_kpa,
            r.e_drift,
            r.ratio_drift
        );
    }
    s += &format!(
        "\nCritical state line: e = Γ − λ ln(p/1 kPa), Γ = {:.4} ± {:.4}, λ = {:.4} ± {:.4}; \
         q = M p, M = {:.3} ± {:.3} (φ_cs = {:.1}°).\n",
        cs.gamma, cs.gamma_se, cs.lambda, cs.lambda_se, cs.m, cs.m_se, cs.phi_cs_deg
    );
    for (p, gap) in &cs.dense_loose_gap {
        let verdict = match gap.abs() < cs.seed_scatter_e {
            true => "within",
            false => "outside",
        };
        s += &format!(
            "\nAt σ3 = {p} kPa: e_loose − e_dense at the critical state = {gap:+.4} \
             (means over the seeds; {verdict} the seed scatter)"
        );
    }
    s += &format!(
        "\n\nSeed scatter of e_cs (largest difference of two seeds): {:.4}; pooled standard \
         deviation of one run's e_cs about its group's mean: {:.4}\n",
        cs.seed_scatter_e, cs.seed_sd_e
    );
    let ((em, es), (rm, rs)) = (cs.e_drift_mean_sd, cs.ratio_drift_mean_sd);
    s += &format!(
        "\nDrift over the last {:.0} % of ε1, mean ± sd over the drained runs: Δe {em:+.4} ± \
         {es:.4}, Δ(q/p) {rm:+.3} ± {rs:.3}\n",
        100.0 * WINDOW
    );
    s
}

/// critical_state_e_logp.png (e against p on a log axis: each drained run's path, its critical
/// state, the line) and critical_state_q_p.png (q against p: the drained and constant-volume
/// paths, the critical states, q = M p).
fn figures(dir: &Path, plan: &Plan, rows: &[StudyRow], cs: &CriticalState) -> Result<()> {
    let path_of = |rows: &[Row], f: fn(&Invariants, &Row) -> (f64, f64)| -> Vec<(f64, f64)> {
        rows.iter()
            .filter(|r| r.eps1 > 0.0)
            .map(|r| f(&Invariants::of_row(r), r))
            .collect()
    };
    let (mut e_p, mut q_p) = fitted(cs);
    let line = |label: String, points| XyCurve::new(label, Style::Line, points);
    for (id, series) in finished_rows(dir, plan, rows, StressPath::Ctc) {
        if cs.runs.iter().any(|r| r.task == id) {
            let label = run_label(plan, id, "CTC")?;
            e_p.push(line(
                label.clone(),
                path_of(&series, |v, r| (v.p / 1e3, r.void_ratio)),
            ));
            q_p.push(line(label, path_of(&series, |v, _| (v.p / 1e3, v.q / 1e3))));
        }
    }
    for (id, series) in finished_rows(dir, plan, rows, StressPath::Cv) {
        let label = run_label(plan, id, "CV")?;
        q_p.push(line(label, path_of(&series, |v, _| (v.p / 1e3, v.q / 1e3))));
    }
    crate::report::write_xy(
        dir,
        "critical_state_e_logp",
        "e against p: drained CTC and the critical state line",
        &Axis::log("mean stress p (kPa)"),
        &Axis::linear("void ratio e (–)"),
        e_p,
    )?;
    crate::report::write_xy(
        dir,
        "critical_state_q_p",
        "q against p: drained CTC, constant volume (CV), q = M p",
        // Constant-volume paths span decades: dense ones dilate to MPa, loose ones towards zero.
        &Axis::log("mean stress p (kPa)"),
        &Axis::log("deviator stress q (kPa)"),
        q_p,
    )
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
    let e_p = vec![
        line(
            "critical states".into(),
            Style::Markers,
            cs.runs.iter().map(|r| (r.p_kpa, r.e)).collect(),
        ),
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
        line(
            "critical states".into(),
            Style::Markers,
            cs.runs.iter().map(|r| (r.p_kpa, r.q_kpa)).collect(),
        ),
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
    fn the_critical_state_is_the_mean_of_the_last_window_and_its_drift() {
        // e falling linearly by 0.01 per unit ε1, q/p steady at 1.2 (σ1 = 2.2, σ3 = 1 … p = 1.4,
        // q = 1.2: ratio 6/7): the window's mean and drift are exact.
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
        let WindowState {
            e,
            p,
            q,
            e_drift,
            ratio_drift,
        } = critical_of(&rows).unwrap();
        assert!((e - (0.6 - 0.01 * 0.275)).abs() < 1e-12, "{e}");
        assert!((p - 1.4e5).abs() < 1e-6 && (q - 1.2e5).abs() < 1e-6);
        assert!((e_drift + 0.01 * WINDOW).abs() < 1e-12 && ratio_drift.abs() < 1e-12);
        assert!(
            critical_of(&rows[..200]).is_none(),
            "20 % is not large enough"
        );
    }

    #[test]
    fn seeds_pool_their_scatter_and_densities_compare_by_their_means() {
        let run = |friction: f64, seed: u64, p: f64, e: f64| CriticalRun {
            task: 0,
            prepare_friction: friction,
            seed,
            confining_pressure_kpa: p,
            e0: f64::NAN,
            e,
            p_kpa: p,
            q_kpa: p,
            e_drift: 0.0,
            ratio_drift: 0.0,
        };
        let runs = [
            run(0.0, 1, 100.0, 1.0),
            run(0.0, 2, 100.0, 3.0),
            run(0.5, 1, 100.0, 2.0),
            run(0.5, 2, 100.0, 4.0),
            run(0.5, 3, 100.0, 6.0),
            run(0.0, 1, 400.0, 9.0),
        ];
        // Groups {1, 3} and {2, 4, 6}: squares 2 + 8 over 1 + 2 degrees of freedom.
        assert!((pooled_sd(&runs) - (10.0f64 / 3.0).sqrt()).abs() < 1e-12);
        // 100 kPa: loose mean 4 − dense mean 2; 400 kPa has one density only.
        assert_eq!(gaps(&runs), vec![(100.0, 2.0)]);
        assert_eq!(seed_scatter(&runs), 4.0);
    }
}
