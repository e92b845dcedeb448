//! How well each task ran: its inertial number, its kinetic energy, and its errors against the
//! study's reference task.

use super::StudyRow;
use crate::measure;
use crate::records::{self, Row, Status};
use crate::report::stats;
use crate::study::files::task_dir;
use crate::study::plan::{config_of, Plan};
use anyhow::{Context, Result};
use std::path::Path;

/// ε1 up to which the series are compared with the reference.
const COMPARE_TO: f64 = 0.03;

/// The series of the finished task `id` in `dir`: None where it has none (a summary alone: no
/// errors to compute), an error naming the task where one is there but cannot be read or is not
/// its summary's, never a task quietly left without its errors.
fn finished_series(dir: &Path, id: usize) -> Result<Option<Vec<Row>>> {
    if !dir.join(records::SERIES_FILE).exists() {
        return Ok(None);
    }
    records::read_series_rows(dir)
        .map(Some)
        .with_context(|| format!("task {id} is finished, but its series"))
}

/// RMS of (a − b) over the finite pairs, relative to the range of b.
fn rms_rel(a: &[f64], b: &[f64]) -> f64 {
    let pairs: Vec<(f64, f64)> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| (*x, *y))
        .collect();
    let (lo, hi) = pairs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            (l.min(p.1), h.max(p.1))
        });
    if pairs.is_empty() || hi <= lo {
        return f64::NAN;
    }
    (pairs.iter().map(|(x, y)| (x - y).powi(2)).sum::<f64>() / pairs.len() as f64).sqrt()
        / (hi - lo)
}

/// The inertial number, the kinetic energy, and with a reference the errors of every task.
pub(super) fn accuracy(dir: &Path, plan: &Plan, rows: &mut [StudyRow]) -> Result<()> {
    let series: Vec<Option<Vec<Row>>> = plan
        .tasks
        .iter()
        .zip(rows.iter())
        .map(|(t, r)| match r.status == Status::Ok.name() {
            true => finished_series(&task_dir(dir, t.id), t.id),
            false => Ok(None),
        })
        .collect::<Result<_>>()?;
    for (k, t) in plan.tasks.iter().enumerate() {
        let cfg = config_of(&plan.base, &t.overrides)?;
        rows[k].inertial_number = measure::inertial_number(&cfg);
        if let Some(s) = &series[k] {
            // p·V of the sample at its first row.
            let pv = measure::pressure_volume(&cfg, s[0].void_ratio);
            rows[k].kinetic_energy_max = s
                .iter()
                .filter(|r| r.eps1 <= COMPARE_TO)
                .map(|r| r.kinetic_energy)
                .fold(0.0, f64::max)
                / pv;
        }
    }
    let Some(reference) = plan.reference else {
        return Ok(());
    };
    let Some(Some(ref_rows)) = series.get(reference) else {
        return Ok(());
    };
    let within: Vec<&Row> = ref_rows.iter().filter(|r| r.eps1 <= COMPARE_TO).collect();
    let x: Vec<f64> = within.iter().map(|r| r.eps1).collect();
    let ref_ratio: Vec<f64> = within.iter().map(|r| r.ratio).collect();
    let ref_epsv: Vec<f64> = within.iter().map(|r| r.epsv).collect();
    let ref_peak = rows[reference].run.peak_ratio;
    for (k, s) in series.iter().enumerate() {
        let Some(s) = s else { continue };
        let at = |f: fn(&Row) -> f64| -> Vec<f64> {
            let pairs: Vec<(f64, f64)> = s.iter().map(|r| (r.eps1, f(r))).collect();
            x.iter()
                .map(|&e| stats::interpolate(&pairs, e).unwrap_or(f64::NAN))
                .collect()
        };
        rows[k].ratio_rms_error = rms_rel(&at(|r| r.ratio), &ref_ratio);
        rows[k].epsv_rms_error = rms_rel(&at(|r| r.epsv), &ref_epsv);
        rows[k].peak_error = (rows[k].run.peak_ratio / ref_peak - 1.0).abs();
    }
    Ok(())
}
