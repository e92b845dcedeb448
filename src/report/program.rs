//! The readings of a program run (`triax report` of runs with stage sections): q and εv against
//! ε1 with a curve per stage, p at the end of each stage against the cycle for cyclic
//! programs, the probes' response envelope, and a table per run of its stages (stop, end state,
//! moduli, K0 beside Jaky's 1 − sin φ of a CTC run of the same report).

use super::plot::{write_xy_decorated, Axis, Decor, Style, XyCurve};
use super::series::Run;
use crate::protocol::program::signed_q;
use crate::records::StressPath;
use anyhow::Result;
use std::fmt::Write as _;
use std::path::Path;

/// Whether `run` is a program's (its summary has stage sections).
fn is_program(run: &Run) -> bool {
    run.summary.as_ref().is_some_and(|s| !s.stages.is_empty())
}

/// The curves of `f(row)` of each program run, one per stage.
fn by_stage(runs: &[&Run], f: &dyn Fn(&Run, usize) -> (f64, f64)) -> Vec<XyCurve> {
    let mut curves = Vec::new();
    for r in runs {
        let s = &r.series;
        let stages = &r.summary.as_ref().expect("a program").stages;
        for st in stages {
            let points = (0..s.len())
                .filter(|&k| s.stage[k] == st.stage)
                .map(|k| f(r, k))
                .collect();
            let label = format!("{} stage {} ({})", r.label, st.stage, st.path);
            curves.push(XyCurve::new(label, Style::Line, points));
        }
    }
    curves
}

/// The program figures of `runs` (none without a program run); their PNG names.
pub fn write_figures(runs: &[Run], decor: &Decor, out_dir: &Path) -> Result<Vec<String>> {
    let programs: Vec<&Run> = runs.iter().filter(|r| is_program(r)).collect();
    if programs.is_empty() {
        return Ok(Vec::new());
    }
    let q = |r: &Run, k: usize| {
        let s = &r.series;
        (
            100.0 * s.eps1[k],
            signed_q([s.s1[k], s.s2[k], s.s3[k]]) / 1e3,
        )
    };
    let ev = |r: &Run, k: usize| (100.0 * r.series.eps1[k], 100.0 * r.series.epsv[k]);
    let e1 = Axis::linear("axial strain ε1 (%)");
    let mut names = Vec::new();
    for (stem, title, y, curves) in [
        (
            "program_q",
            "Deviator q (signed along x1) against ε1, by stage",
            "q (kPa)",
            by_stage(&programs, &q),
        ),
        (
            "program_volume",
            "Volumetric strain against ε1, by stage",
            "εv (%)",
            by_stage(&programs, &ev),
        ),
    ] {
        let axes = (&e1, &Axis::linear(y));
        names.push(write_xy_decorated(
            out_dir,
            (stem, title),
            axes,
            curves,
            decor,
        )?);
    }
    let cycles: Vec<XyCurve> = programs.iter().filter_map(|r| p_by_cycle(r)).collect();
    if !cycles.is_empty() {
        let stem = "program_cycles";
        let axes = (
            &Axis::linear("cycle"),
            &Axis::linear("p at the stage's end (kPa)"),
        );
        let title = "Mean stress at the end of each stage against the cycle";
        names.push(write_xy_decorated(
            out_dir,
            (stem, title),
            axes,
            cycles,
            decor,
        )?);
    }
    if let Some(name) = envelope(&programs, decor, out_dir)? {
        names.push(name);
    }
    Ok(names)
}

/// p at the end of each stage of a cyclic run against its cycle (the first loading at 0).
fn p_by_cycle(r: &Run) -> Option<XyCurve> {
    let st = &r.summary.as_ref()?.stages;
    st.iter().any(|s| s.cycle.is_some()).then(|| {
        let points = st
            .iter()
            .map(|s| (s.cycle.unwrap_or(0) as f64, s.end.p / 1e3))
            .collect();
        XyCurve::new(r.label.clone(), Style::MarkedLine, points)
    })
}

/// The probes' stress increments (the response envelope), where a run has probes.
fn envelope(runs: &[&Run], decor: &Decor, out_dir: &Path) -> Result<Option<String>> {
    let curves: Vec<XyCurve> = runs
        .iter()
        .filter_map(|r| {
            let p = &r.summary.as_ref()?.probes;
            (!p.is_empty()).then(|| {
                let mut points: Vec<(f64, f64)> = p
                    .iter()
                    .map(|p| (2f64.sqrt() * p.dsig3 / 1e3, p.dsig1 / 1e3))
                    .collect();
                points.push(points[0]);
                XyCurve::new(r.label.clone(), Style::MarkedLine, points)
            })
        })
        .collect();
    if curves.is_empty() {
        return Ok(None);
    }
    let stem = "program_probes";
    let axes = (&Axis::linear("√2 Δσ3 (kPa)"), &Axis::linear("Δσ1 (kPa)"));
    let title = "Strain probes: stress response (Rendulic plane)";
    write_xy_decorated(out_dir, (stem, title), axes, curves, decor).map(Some)
}

/// The stage tables of the program runs (markdown; empty without one). K0 stages name Jaky's
/// 1 − sin φ of the peak φ of a CTC run in the same report, where there is one.
pub fn markdown(runs: &[Run]) -> String {
    let jaky = runs
        .iter()
        .filter(|r| r.path == StressPath::Ctc && !is_program(r))
        .find_map(|r| {
            r.summary
                .as_ref()
                .map(|s| 1.0 - s.peak.phi_deg.to_radians().sin())
        });
    let mut md = String::new();
    for r in runs.iter().filter(|r| is_program(r)) {
        let s = r.summary.as_ref().expect("a program");
        let _ = writeln!(
            md,
            "## Stages of {}\n\n| stage | cycle | path | until | stopped | end ε1 (%) | p (kPa) | q (kPa) \
             | Δq/Δε1 (MPa) | G (MPa) | K0 |\n|---|---|---|---|---|---|---|---|---|---|---|",
            r.label
        );
        for st in &s.stages {
            let k0 = st.k0.map_or("–".into(), |k| match jaky {
                Some(j) => format!("{k:.3} (Jaky {j:.3})"),
                None => format!("{k:.3}"),
            });
            let _ = writeln!(
                md,
                "| {} | {} | {} ({}) | {} | {} | {:.3} | {:.1} | {:.1} | {:.1} | {:.1} | {k0} |",
                st.stage,
                st.cycle.map_or("–".into(), |c| c.to_string()),
                st.path,
                st.axes,
                st.until,
                st.stopped,
                100.0 * st.end.eps1,
                st.end.p / 1e3,
                st.end.q / 1e3,
                st.secant_modulus / 1e6,
                st.shear_modulus / 1e6,
            );
        }
        md.push('\n');
    }
    md
}
