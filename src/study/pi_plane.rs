//! The failure-surface reading of a study (`configs/studies/pi_plane.toml`): where a study runs
//! the true-triaxial path `tt` at several b, `collect` adds the friction angle against b, the peak
//! states in the π-plane with Mohr–Coulomb, Matsuoka–Nakai and Lade–Duncan fitted through the
//! b = 0 point, and where PSC (and CTC) fall against that surface: pi_plane.md, pi_plane.json,
//! pi_plane_phi_b.png and pi_plane.png.

use super::collect::StudyRow;
use super::collect::{titled, write_tables};
use super::plan::Plan;
use crate::failure::{self, Criterion};
use crate::records::{Status, StressPath};
use crate::report::stats::{interpolate, mean_sd};
use crate::report::{Axis, Style, XyCurve};
use anyhow::Result;
use std::path::Path;

/// The rows of the finished tasks of one stress path.
fn finished<'a>(
    plan: &'a Plan,
    rows: &'a [StudyRow],
    path: StressPath,
) -> impl Iterator<Item = &'a StudyRow> + 'a {
    plan.tasks
        .iter()
        .zip(rows)
        .filter(move |(t, r)| t.path == path && r.status == Status::Ok.name())
        .map(|(_, r)| r)
}

/// The seeds' statistics of one set of runs: a constant-b level, or CTC, or PSC.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Level {
    pub label: String,
    pub runs: usize,
    /// b held (the target for `tt`, the mean b at the peak for the others).
    pub b: f64,
    pub b_sd: f64,
    pub phi_peak_deg: f64,
    pub phi_peak_sd: f64,
    pub phi_end_deg: f64,
    pub phi_end_sd: f64,
    pub lode_at_peak_deg: f64,
    pub q_over_p_at_peak: f64,
}

impl Level {
    fn of(label: String, b_held: Option<f64>, rs: &[&StudyRow]) -> Level {
        let col = |f: fn(&StudyRow) -> f64| -> Vec<f64> {
            rs.iter().map(|r| f(r)).filter(|v| v.is_finite()).collect()
        };
        let (b, b_sd) = match b_held {
            Some(b) => (b, 0.0),
            None => mean_sd(&col(|r| r.run.b_at_peak)),
        };
        let (phi_peak_deg, phi_peak_sd) = mean_sd(&col(|r| r.run.phi_peak_deg));
        let (phi_end_deg, phi_end_sd) = mean_sd(&col(|r| r.run.phi_end_deg));
        Level {
            label,
            runs: rs.len(),
            b,
            b_sd,
            phi_peak_deg,
            phi_peak_sd,
            phi_end_deg,
            phi_end_sd,
            lode_at_peak_deg: mean_sd(&col(|r| r.run.lode_at_peak_deg)).0,
            q_over_p_at_peak: mean_sd(&col(|r| r.run.q_over_p_at_peak)).0,
        }
    }
}

/// A criterion fitted through the b = 0 level: its φ at each level's b and the RMS misfit.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Fit {
    pub criterion: Criterion,
    pub phi_at_levels_deg: Vec<f64>,
    pub rms_misfit_deg: f64,
    /// φ it gives at PSC's peak b (NaN without PSC runs).
    pub phi_at_psc_b_deg: f64,
}

/// What pi_plane.json holds.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PiPlane {
    /// The constant-b levels, b ascending.
    pub levels: Vec<Level>,
    pub ctc: Option<Level>,
    pub psc: Option<Level>,
    /// The b = 0 level's peak φ the criteria are fitted through (degrees), and the fits; NaN and
    /// empty without a b = 0 level.
    pub fit_through_deg: f64,
    pub fits: Vec<Fit>,
    /// The surface the constant-b peaks trace (their means joined linearly) at PSC's peak b,
    /// PSC's peak φ minus it, and the seed sd to compare with (PSC's and the nearest level's,
    /// in quadrature).
    pub surface_phi_at_psc_b_deg: f64,
    pub psc_minus_surface_deg: f64,
    pub psc_vs_surface_sd_deg: f64,
}

/// Read the study's failure surface (a study that declares `pi_plane`); None until `tt` runs at
/// two b values or more have finished.
pub fn reading(plan: &Plan, rows: &[StudyRow]) -> Option<PiPlane> {
    let mut by_b: Vec<(f64, Vec<&StudyRow>)> = Vec::new();
    for r in finished(plan, rows, StressPath::Tt) {
        match by_b.iter_mut().find(|(b, _)| *b == r.run.b_target) {
            Some((_, v)) => v.push(r),
            None => by_b.push((r.run.b_target, vec![r])),
        }
    }
    if by_b.len() < 2 {
        return None;
    }
    by_b.sort_by(|a, b| a.0.total_cmp(&b.0));
    let levels: Vec<Level> = by_b
        .iter()
        .map(|(b, rs)| Level::of(format!("TT b = {b}"), Some(*b), rs))
        .collect();
    let other = |path: StressPath| {
        let rs: Vec<&StudyRow> = finished(plan, rows, path).collect();
        (!rs.is_empty()).then(|| Level::of(path.label().to_string(), None, &rs))
    };
    let (ctc, psc) = (other(StressPath::Ctc), other(StressPath::Psc));
    let psc_b = psc.as_ref().map_or(f64::NAN, |p| p.b);
    let fit_through_deg = levels
        .iter()
        .find(|l| l.b == 0.0)
        .map_or(f64::NAN, |l| l.phi_peak_deg);
    let fits = fits(&levels, fit_through_deg, psc_b);
    let traced: Vec<(f64, f64)> = levels.iter().map(|l| (l.b, l.phi_peak_deg)).collect();
    let surface = interpolate(&traced, psc_b).unwrap_or(f64::NAN);
    let (diff, sd) = match &psc {
        Some(p) => {
            let near = levels
                .iter()
                .min_by(|a, b| (a.b - psc_b).abs().total_cmp(&(b.b - psc_b).abs()))
                .unwrap();
            (
                p.phi_peak_deg - surface,
                p.phi_peak_sd.hypot(near.phi_peak_sd),
            )
        }
        None => (f64::NAN, f64::NAN),
    };
    Some(PiPlane {
        levels,
        ctc,
        psc,
        fit_through_deg,
        fits,
        surface_phi_at_psc_b_deg: surface,
        psc_minus_surface_deg: diff,
        psc_vs_surface_sd_deg: sd,
    })
}

/// Each criterion through `through_deg`, the b = 0 level's peak φ (none where it is NaN).
fn fits(levels: &[Level], through_deg: f64, psc_b: f64) -> Vec<Fit> {
    if through_deg.is_nan() {
        return Vec::new();
    }
    Criterion::ALL
        .iter()
        .map(|&criterion| {
            let at = |b: f64| criterion.phi_at(through_deg, b);
            let phi: Vec<f64> = levels.iter().map(|l| at(l.b)).collect();
            let sq: f64 = levels
                .iter()
                .zip(&phi)
                .map(|(l, p)| (l.phi_peak_deg - p).powi(2))
                .sum();
            Fit {
                criterion,
                rms_misfit_deg: (sq / levels.len() as f64).sqrt(),
                phi_at_psc_b_deg: if psc_b.is_finite() {
                    at(psc_b)
                } else {
                    f64::NAN
                },
                phi_at_levels_deg: phi,
            }
        })
        .collect()
}

/// Write the reading's table and figures into `dir`; false (nothing written) until it can be read.
/// `note` (`collect::partial_note`) heads the table where the reading is over some tasks only.
pub fn write(dir: &Path, plan: &Plan, rows: &[StudyRow], note: Option<&str>) -> Result<bool> {
    let Some(pi) = reading(plan, rows) else {
        return Ok(false);
    };
    write_tables(dir, "pi_plane", &pi, &markdown(&pi), note)?;
    phi_against_b(dir, &pi, note)?;
    pi_plane_figure(dir, &pi, note)?;
    Ok(true)
}

fn markdown(pi: &PiPlane) -> String {
    let mut s = String::from(
        "| run | n | b | peak φ (°) | φ at end (°) | Lode θ at peak (°) | q/p at peak |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for l in pi.levels.iter().chain(&pi.ctc).chain(&pi.psc) {
        s += &format!(
            "| {} | {} | {:.3} ± {:.3} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.1} | {:.3} |\n",
            l.label,
            l.runs,
            l.b,
            l.b_sd,
            l.phi_peak_deg,
            l.phi_peak_sd,
            l.phi_end_deg,
            l.phi_end_sd,
            l.lode_at_peak_deg,
            l.q_over_p_at_peak
        );
    }
    if !pi.fits.is_empty() {
        s += "\n| criterion (through b = 0) | RMS misfit (°) | φ at PSC's b (°) |\n|---|---|---|\n";
        for f in &pi.fits {
            s += &format!(
                "| {} | {:.2} | {:.2} |\n",
                f.criterion.label(),
                f.rms_misfit_deg,
                f.phi_at_psc_b_deg
            );
        }
    }
    if let Some(p) = &pi.psc {
        s += &format!(
            "\nPSC peak φ {:.2}° at b = {:.3}; the constant-b surface there {:.2}°: PSC − surface = {:+.2}° \
             against a seed sd of {:.2}°.\n",
            p.phi_peak_deg,
            p.b,
            pi.surface_phi_at_psc_b_deg,
            pi.psc_minus_surface_deg,
            pi.psc_vs_surface_sd_deg
        );
    }
    s
}

/// pi_plane_phi_b.png: peak and end φ against b (seed mean ± sd), CTC and PSC at their b, and
/// each criterion's curve; titled with `note` where there is one.
fn phi_against_b(dir: &Path, pi: &PiPlane, note: Option<&str>) -> Result<()> {
    let pts = |f: fn(&Level) -> (f64, f64, f64)| pi.levels.iter().map(f).collect::<Vec<_>>();
    let mut series = vec![
        (
            "TT peak".to_string(),
            pts(|l| (l.b, l.phi_peak_deg, l.phi_peak_sd)),
        ),
        (
            "TT end".to_string(),
            pts(|l| (l.b, l.phi_end_deg, l.phi_end_sd)),
        ),
    ];
    for l in pi.ctc.iter().chain(&pi.psc) {
        series.push((
            format!("{} peak", l.label),
            vec![(l.b, l.phi_peak_deg, l.phi_peak_sd)],
        ));
    }
    let lines = pi
        .fits
        .iter()
        .map(|f| XyCurve {
            label: format!("{} through b = 0", f.criterion.label()),
            style: Style::Line,
            points: (0..=40)
                .map(|k| {
                    let b = k as f64 / 40.0;
                    (b, f.criterion.phi_at(pi.fit_through_deg, b))
                })
                .collect(),
            tags: Vec::new(),
        })
        .collect();
    let title = titled(
        "Friction angle against b at constant p, mean ± sd over seeds",
        note,
    );
    let b = Axis::linear("b = (σ2 − σ3)/(σ1 − σ3) (–)");
    let phi = Axis::linear("mobilised friction angle φ (°)");
    crate::report::write_errorbars(dir, ("pi_plane_phi_b", &title), (&b, &phi), series, lines)
}

/// pi_plane.png: the peak states in the π-plane (radius q/p at the Lode angle from the σ1 axis),
/// CTC and PSC, and each criterion's whole surface; titled with `note` where there is one.
fn pi_plane_figure(dir: &Path, pi: &PiPlane, note: Option<&str>) -> Result<()> {
    let point = |l: &Level| failure::pi_point(l.q_over_p_at_peak, l.lode_at_peak_deg);
    let marked = XyCurve::new;
    let mut curves = vec![marked(
        "TT peaks, b = 0 … 1".to_string(),
        Style::MarkedLine,
        pi.levels.iter().map(point).collect(),
    )];
    for l in pi.ctc.iter().chain(&pi.psc) {
        curves.push(marked(
            format!("{} peak", l.label),
            Style::Markers,
            vec![point(l)],
        ));
    }
    for f in &pi.fits {
        let label = f.criterion.label().to_string();
        curves.push(marked(
            label,
            Style::Line,
            surface(f.criterion, pi.fit_through_deg),
        ));
    }
    let title = titled(
        "Peak states in the π-plane (q/p at the Lode angle θ from σ1)",
        note,
    );
    let axes = (&Axis::linear("(q/p) sin θ"), &Axis::linear("(q/p) cos θ"));
    crate::report::write_xy(dir, ("pi_plane", &title), axes, curves)
}

/// A criterion's whole failure surface in the π-plane through `phi_c_deg` in compression: the
/// sextant θ = 0–60° mirrored about each principal axis.
fn surface(c: Criterion, phi_c_deg: f64) -> Vec<(f64, f64)> {
    (0..=360)
        .map(|deg| {
            let a = (deg % 120) as f64;
            let theta = if a > 60.0 { 120.0 - a } else { a };
            let s = c.failure_state(phi_c_deg, failure::b_of_lode(theta));
            let inv = crate::measure::Invariants::of(s, [0.0; 3], 0.0);
            let t = (deg as f64).to_radians();
            (inv.q / inv.p * t.sin(), inv.q / inv.p * t.cos())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_partial_readings_figures_say_so_in_their_titles() {
        let level = |b: f64, phi: f64| Level {
            label: format!("TT b = {b}"),
            runs: 1,
            b,
            b_sd: 0.0,
            phi_peak_deg: phi,
            phi_peak_sd: 0.0,
            phi_end_deg: phi - 5.0,
            phi_end_sd: 0.0,
            lode_at_peak_deg: 30.0 * b,
            q_over_p_at_peak: 1.2,
        };
        let levels = vec![level(0.0, 35.0), level(0.5, 38.0)];
        let pi = PiPlane {
            fits: fits(&levels, 35.0, f64::NAN),
            levels,
            ctc: None,
            psc: None,
            fit_through_deg: 35.0,
            surface_phi_at_psc_b_deg: f64::NAN,
            psc_minus_surface_deg: f64::NAN,
            psc_vs_surface_sd_deg: f64::NAN,
        };
        let dir = std::env::temp_dir().join(format!("triax-pi-note-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let note = "partial: 2 of 3 tasks finished; unfinished: 2 pending";
        phi_against_b(&dir, &pi, Some(note)).unwrap();
        pi_plane_figure(&dir, &pi, Some(note)).unwrap();
        for stem in ["pi_plane_phi_b", "pi_plane"] {
            let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
            // The title's lines, one text each (a long title is wrapped), read as one.
            let texts: Vec<&str> = svg
                .split("</text>")
                .filter_map(|t| t.rsplit_once('>').map(|(_, text)| text.trim()))
                .collect();
            assert!(texts.join(" ").contains(note), "{stem}: {svg:.2000}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_surface_closes_and_meets_the_compression_point() {
        for &c in Criterion::ALL {
            let s = surface(c, 35.0);
            let (first, last) = (s[0], s[360]);
            assert!((first.0 - last.0).abs() < 1e-9 && (first.1 - last.1).abs() < 1e-9);
            // θ = 0 is on the σ1 axis at q/p = 6 sin φ/(3 − sin φ).
            let sin = 35f64.to_radians().sin();
            assert!(
                (first.1 - 6.0 * sin / (3.0 - sin)).abs() < 1e-9,
                "{c}: {first:?}"
            );
        }
    }
}
