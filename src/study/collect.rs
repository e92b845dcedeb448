//! `collect`: every task's summary merged into DIR/study.csv, the errors against the study's
//! reference task, and the study's figures.

use super::files::{read_plan, task_dir};
use super::plan::{config_of, overrides_text, Plan, Task};
use super::readings::Reading;
use super::units::unit_of;
use crate::measure;
use crate::records::{self, Headline, Row, Status, StressPath};
use crate::report::stats;
use crate::report::{Axis, Style, XyCurve};
use anyhow::{Context as _, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// One row of study.csv: the task, what its run's summary says (`records::Headline`), and what
/// `collect` reads of its series.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StudyRow {
    pub task: usize,
    pub prep: usize,
    pub path: StressPath,
    pub overrides: String,
    pub status: String,
    /// Its columns follow `status` in study.csv (`HEAD_COLUMNS`).
    pub run: Headline,
    /// Inertial number I = ε̇ d √(ρ/p) of the shear (ε̇ the axial strain rate, d the mean
    /// diameter, p the confining pressure).
    pub inertial_number: f64,
    /// Against the study's reference task (NaN without one): |peak/peak_ref − 1|, and the RMS
    /// differences of σ1/σ3 and εv over ε1 ≤ 3 % relative to the reference's range there.
    pub peak_error: f64,
    pub ratio_rms_error: f64,
    pub epsv_rms_error: f64,
    /// Largest kinetic energy over ε1 ≤ 3 %, relative to p·V of the sample (a quasi-static test
    /// keeps it far below 1e-4).
    pub kinetic_energy_max: f64,
}

/// study.csv's columns before `run`'s and after them: `StudyRow`'s own fields, in order (csv
/// names no nested struct's columns; `a_study_row_has_a_column_per_cell` holds them together).
pub(super) const HEAD_COLUMNS: [&str; 5] = ["task", "prep", "path", "overrides", "status"];
const TAIL_COLUMNS: [&str; 5] = [
    "inertial_number",
    "peak_error",
    "ratio_rms_error",
    "epsv_rms_error",
    "kinetic_energy_max",
];

impl StudyRow {
    /// A task's row: its run's numbers from `summary` where it has one (every other NaN).
    fn of(t: &Task, status: String, summary: Option<&records::Summary>) -> Self {
        let nan = f64::NAN;
        StudyRow {
            task: t.id,
            prep: t.prep,
            path: t.path,
            overrides: overrides_text(&t.overrides),
            status,
            run: summary.map_or_else(Headline::unknown, records::Summary::headline),
            inertial_number: nan,
            peak_error: nan,
            ratio_rms_error: nan,
            epsv_rms_error: nan,
            kinetic_energy_max: nan,
        }
    }

    /// study.csv's header of the rows.
    fn columns() -> Result<Vec<String>> {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(Headline::unknown())?;
        let text = w.into_inner()?;
        let mut r = csv::Reader::from_reader(text.as_slice());
        let run: Vec<String> = r.headers()?.iter().map(str::to_string).collect();
        let own = |c: &[&str]| c.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        Ok([own(&HEAD_COLUMNS), run, own(&TAIL_COLUMNS)].concat())
    }
}

/// Merge every task's summary into DIR/study.csv (unfinished tasks as rows with their status) and,
/// once every task has ended (`unfinished`), write the readings the study declares
/// (`readings::Reading`), each once its runs give it.
pub fn collect(dir: &Path) -> Result<Vec<StudyRow>> {
    Ok(collect_as(dir, false)?.rows)
}

/// What `collect_as` did: the study's rows, and the readings it wrote.
pub struct Collected {
    pub rows: Vec<StudyRow>,
    pub written: Vec<Reading>,
}

/// `collect`; with `partial`, the readings are also written while tasks are unfinished, over the
/// tasks that ended only, each of their tables saying so (`partial_note`).
pub fn collect_as(dir: &Path, partial: bool) -> Result<Collected> {
    let plan = read_plan(dir)?;
    super::files::Runs::new(dir, &plan).check_all()?;
    let mut rows = Vec::new();
    for t in &plan.tasks {
        // A summary cut off while it was written is `corrupt` (the study runs the task again).
        let (outcome, status) = match records::read_outcome(&task_dir(dir, t.id)) {
            Ok(Some(o)) => {
                let status = o.status().to_string();
                (Some(o), status)
            }
            Ok(None) => (None, "pending".to_string()),
            Err(e) => {
                crate::run::log(&format!("study collect: task {}: {e:#}", t.id));
                (None, CORRUPT.to_string())
            }
        };
        let row = StudyRow::of(t, status, outcome.as_ref().and_then(|o| o.summary()));
        rows.push(row);
    }
    accuracy(dir, &plan, &mut rows)?;
    crate::output::write_atomic(&dir.join("study.csv"), &study_csv(&plan, &rows)?)?;
    // A reading is a mean or a fit over the tasks: over fewer of them it would be another
    // study's, written as if it were this one's.
    let unfinished = unfinished(&rows);
    if !unfinished.is_empty() && !partial {
        withhold_readings(dir, &plan, &unfinished)?;
        return Ok(Collected {
            rows,
            written: Vec::new(),
        });
    }
    let note = partial_note(&rows);
    // An interrupted task's summary holds a shorter run's numbers: the readings see none of it.
    let ended: Vec<StudyRow> = (plan.tasks.iter().zip(&rows))
        .map(|(t, r)| match unfinished.iter().any(|u| u.0 == r.task) {
            true => StudyRow::of(t, r.status.clone(), None),
            false => r.clone(),
        })
        .collect();
    let failed: Vec<String> = rows
        .iter()
        .filter(|r| r.status == Status::Failed.name())
        .map(|r| r.task.to_string())
        .collect();
    if !failed.is_empty() && !plan.readings.is_empty() {
        crate::run::log(&format!(
            "study collect: the readings leave out the failed task(s) {} (study.csv marks them)",
            failed.join(", ")
        ));
    }
    let mut written = Vec::new();
    let note = note.as_deref();
    for &reading in &plan.readings {
        let read = match reading {
            Reading::Envelope => envelope_chart(dir, &plan, &ended, note)?,
            Reading::SpeedAccuracy => {
                speed_accuracy_charts(dir, &plan, &ended, note).map(|_| true)?
            }
            Reading::PiPlane => super::pi_plane::write(dir, &plan, &ended, note)?,
            Reading::CriticalState => super::critical_state::write(dir, &plan, &ended, note)?,
        };
        if read {
            written.push(reading);
        }
        // A study that varies no numeric key has no envelope to wait for.
        let moot = reading == Reading::Envelope && varied_key(&plan).is_none();
        if !read && !moot {
            crate::run::log(&format!(
                "study collect: {reading}: not written yet: it needs {}",
                reading.needs()
            ));
        }
    }
    Ok(Collected { rows, written })
}

/// The readings of a study whose tasks `unfinished` have not ended: none written, each said why,
/// and an earlier collect's removed.
fn withhold_readings(dir: &Path, plan: &Plan, unfinished: &[(usize, &str)]) -> Result<()> {
    let moot = |r: Reading| r == Reading::Envelope && varied_key(plan).is_none();
    for &reading in plan.readings.iter().filter(|r| !moot(**r)) {
        crate::run::log(&format!(
            "study collect: {reading}: not written: it is read over every task, and task(s) {} \
             are not finished",
            unfinished_text(unfinished)
        ));
    }
    remove_earlier_readings(dir, &plan.readings)
}

/// A reading written by an earlier collect over another set of finished tasks (before a task was
/// run again, or tasks were added) would stand beside this study.csv as if it were its reading.
fn remove_earlier_readings(dir: &Path, readings: &[Reading]) -> Result<()> {
    for &reading in readings {
        let earlier: Vec<&str> = (reading.outputs().iter().copied())
            .filter(|f| dir.join(f).exists())
            .collect();
        for f in &earlier {
            std::fs::remove_file(dir.join(f))
                .with_context(|| format!("removing {}", dir.join(f).display()))?;
        }
        if !earlier.is_empty() {
            crate::run::log(&format!(
                "study collect: {reading}: removed the earlier {} (read over tasks that are not all finished now)",
                earlier.join(", ")
            ));
        }
    }
    Ok(())
}

/// `partial: N of M tasks finished (unfinished: …)` where tasks of `rows` have not ended (a
/// failed task has), for every reading written over the others only.
pub fn partial_note(rows: &[StudyRow]) -> Option<String> {
    let unfinished = unfinished(rows);
    (!unfinished.is_empty()).then(|| {
        format!(
            "partial: {} of {} tasks finished (unfinished: {})",
            rows.len() - unfinished.len(),
            rows.len(),
            unfinished_text(&unfinished)
        )
    })
}

/// A reading's table's first line where it is over some tasks only (`partial_note`).
pub(super) fn partial_head(note: Option<&str>) -> String {
    note.map_or(String::new(), |n| format!("**{n}**\n\n"))
}

/// `title`, followed by `note` where there is one.
pub(super) fn titled(title: &str, note: Option<&str>) -> String {
    match note {
        Some(n) => format!("{title} ({n})"),
        None => title.to_string(),
    }
}

/// The tasks of `rows` that have not ended (`pending`, `interrupted` or `corrupt`: running the
/// study again finishes them), with their status; a failed task has ended.
pub fn unfinished(rows: &[StudyRow]) -> Vec<(usize, &str)> {
    let ended = [Status::Ok.name(), Status::Failed.name()];
    rows.iter()
        .filter(|r| !ended.contains(&r.status.as_str()))
        .map(|r| (r.task, r.status.as_str()))
        .collect()
}

/// `unfinished`'s tasks for a message: `1 (pending), 3 (interrupted)`, at most ten named.
pub fn unfinished_text(unfinished: &[(usize, &str)]) -> String {
    const NAMED: usize = 10;
    let mut parts: Vec<String> = unfinished
        .iter()
        .take(NAMED)
        .map(|(t, s)| format!("{t} ({s})"))
        .collect();
    if unfinished.len() > NAMED {
        parts.push(format!("and {} more", unfinished.len() - NAMED));
    }
    parts.join(", ")
}

/// study.csv: one row per task, its columns `StudyRow`'s with, after `overrides`, one column per
/// key the tasks vary (`varied_columns`), so that a table reader groups by a key's value without
/// parsing the overrides.
fn study_csv(plan: &Plan, rows: &[StudyRow]) -> Result<Vec<u8>> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(StudyRow::columns()?)?;
    for r in rows {
        w.serialize(r)?;
    }
    let plain = w.into_inner()?;
    let (keys, values) = varied_columns(plan)?;
    let mut r = csv::Reader::from_reader(plain.as_slice());
    let head = r.headers()?.clone();
    let at = head
        .iter()
        .position(|h| h == "overrides")
        .map_or(head.len(), |k| k + 1);
    let spliced = |record: &csv::StringRecord, extra: &[String]| -> csv::StringRecord {
        let mut out: Vec<&str> = record.iter().take(at).collect();
        out.extend(extra.iter().map(String::as_str));
        out.extend(record.iter().skip(at));
        csv::StringRecord::from(out)
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(&spliced(&head, &keys))?;
    for (record, extra) in r.records().zip(&values) {
        w.write_record(&spliced(&record?, extra))?;
    }
    Ok(w.into_inner()?)
}

/// The keys the tasks vary, in the order the tasks' overrides first list them (a config key
/// whose value differs between two tasks' configs, and `backend` where the tasks name different
/// engines), and each task's value of each as a CSV cell: the value the task ran with (the
/// base's where the task does not set the key), a string without its quotes, empty where the
/// config has none.
fn varied_columns(plan: &Plan) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let mut keys: Vec<String> = Vec::new();
    for t in &plan.tasks {
        for (k, _) in &t.overrides {
            if !keys.contains(k) {
                keys.push(k.clone());
            }
        }
    }
    let configs: Vec<toml::Value> = plan
        .tasks
        .iter()
        .map(|t| Ok(toml::Value::try_from(config_of(&plan.base, &t.overrides)?)?))
        .collect::<Result<_>>()?;
    let cell = |cfg: &toml::Value, key: &str| -> String {
        let v = key.split('.').try_fold(cfg, |v, part| v.get(part));
        match v {
            Some(toml::Value::String(s)) => s.clone(),
            Some(v) => v.to_string(),
            None => String::new(),
        }
    };
    let mut columns: Vec<(String, Vec<String>)> = keys
        .into_iter()
        .map(|k| {
            let cells = configs.iter().map(|c| cell(c, &k)).collect();
            (k, cells)
        })
        .filter(|(_, cells): &(String, Vec<String>)| cells.iter().any(|c| *c != cells[0]))
        .collect();
    let backends: Vec<String> = plan
        .tasks
        .iter()
        .map(|t| t.backend.map_or(String::new(), |b| b.name().to_string()))
        .collect();
    if backends.iter().any(|b| *b != backends[0]) {
        columns.push(("backend".to_string(), backends));
    }
    let keys = columns.iter().map(|(k, _)| k.clone()).collect();
    let values = (0..plan.tasks.len())
        .map(|t| columns.iter().map(|(_, cells)| cells[t].clone()).collect())
        .collect();
    Ok((keys, values))
}

/// study.csv's status of a task whose summary.json cannot be read.
pub const CORRUPT: &str = "corrupt";

/// ε1 up to which the series are compared with the reference.
const COMPARE_TO: f64 = 0.03;

/// The rows of the run in `dir`; None if its series cannot be read (the task has no errors then).
fn read_rows(dir: &Path) -> Option<Vec<Row>> {
    let file = std::fs::File::open(dir.join(records::SERIES_FILE)).ok()?;
    records::read_rows(file).ok()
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
fn accuracy(dir: &Path, plan: &Plan, rows: &mut [StudyRow]) -> Result<()> {
    let series: Vec<Option<Vec<Row>>> = plan
        .tasks
        .iter()
        .zip(rows.iter())
        .map(|(t, r)| {
            (r.status == Status::Ok.name())
                .then(|| read_rows(&task_dir(dir, t.id)))
                .flatten()
        })
        .collect();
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

/// What a task varies, for chart legends: its first override other than the seed, else its
/// engine, else the seed, else `reference` (nothing varied).
fn lever(t: &Task) -> (String, String) {
    let first = t.overrides.iter().find(|(k, _)| k != "sample.seed");
    if let Some((k, v)) = first {
        return (k.clone(), v.clone());
    }
    if let Some(b) = t.backend {
        return ("backend".into(), b.name().to_string());
    }
    match t.overrides.first() {
        Some((k, v)) => (k.clone(), v.clone()),
        None => ("reference".into(), String::new()),
    }
}

/// One measured point of the speed–accuracy charts: wall time (s), |peak/peak_ref − 1| (–), the
/// inertial number (–), and the lever's value as the legend's unit reads it.
type Measured = (f64, f64, f64, String);

/// speed_accuracy.png (peak error against wall time) and error_vs_inertial_number.png, on log
/// axes: one curve per lever, a marker on every task, each tagged with its lever's value.
fn speed_accuracy_charts(
    dir: &Path,
    plan: &Plan,
    rows: &[StudyRow],
    note: Option<&str>,
) -> Result<()> {
    let mut by_lever: BTreeMap<String, Vec<Measured>> = BTreeMap::new();
    for (t, r) in plan.tasks.iter().zip(rows) {
        // A perfect match (the reference itself) has no place on a log axis: left out, not drawn
        // as a legend entry without points.
        if r.peak_error.is_finite() && r.peak_error > 0.0 && r.run.wall_seconds > 0.0 {
            let (key, value) = lever(t);
            let tag = unit_of(&key).value(&value);
            let point = (r.run.wall_seconds, r.peak_error, r.inertial_number, tag);
            by_lever.entry(key).or_default().push(point);
        }
    }
    let mut pareto = Vec::new();
    let mut vs_i = Vec::new();
    for (key, mut pts) in by_lever {
        let label = unit_of(&key).label();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let tags: Vec<String> = pts.iter().map(|p| p.3.clone()).collect();
        pareto.push(XyCurve {
            label: label.clone(),
            style: Style::MarkedLine,
            points: pts.iter().map(|p| (p.0, p.1)).collect(),
            tags: tags.clone(),
        });
        // Many levers share the reference's I: markers alone (a line would run straight up), and
        // tags only where the lever moves I (stacked, they would cover each other).
        let moves_i = pts.iter().any(|p| p.2 != pts[0].2);
        vs_i.push(XyCurve {
            label,
            style: Style::Markers,
            points: pts.iter().map(|p| (p.2, p.1)).collect(),
            tags: if moves_i { tags } else { Vec::new() },
        });
    }
    let error = Axis::log("|peak/peak_ref − 1| (–)");
    crate::report::write_xy(
        dir,
        "speed_accuracy",
        &titled("Peak σ1/σ3 error against wall time, per lever", note),
        &Axis::log("wall time (s)"),
        &error,
        pareto,
    )?;
    crate::report::write_xy(
        dir,
        "error_vs_inertial_number",
        &titled("Peak σ1/σ3 error against the inertial number", note),
        &Axis::log("inertial number I (–)"),
        &error,
        vs_i,
    )
}

/// study_friction_angle.png: the peak friction angle against the key the study varies
/// (`varied_key`) in its unit, one line per path, mean ± standard deviation over the rest.
fn envelope_chart(dir: &Path, plan: &Plan, rows: &[StudyRow], note: Option<&str>) -> Result<bool> {
    let Some(key) = varied_key(plan) else {
        return Ok(false);
    };
    let unit = unit_of(&key);
    let curves = angle_curves(plan, rows, &key, unit.factor);
    if curves.iter().all(|c| c.1.is_empty()) {
        return Ok(false);
    }
    crate::report::write_errorbars(
        dir,
        "study_friction_angle",
        &titled(
            &format!("{}: peak friction angle, mean ± sd", plan.name),
            note,
        ),
        &unit.axis(),
        &Axis::linear("peak φ (degrees)"),
        curves,
        Vec::new(),
    )?;
    Ok(true)
}

/// The key the tasks vary with numeric values, other than the seed: the shear's confining
/// pressure where it is one (an envelope is drawn against σ3, whatever the preparation followed it
/// with), else the first.
fn varied_key(plan: &Plan) -> Option<String> {
    let mut values: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    let mut order = Vec::new();
    for t in &plan.tasks {
        for (k, v) in &t.overrides {
            if !values.contains_key(k.as_str()) {
                order.push(k.as_str());
            }
            let e = values.entry(k.as_str()).or_default();
            if !e.contains(&v.as_str()) {
                e.push(v.as_str());
            }
        }
    }
    let varied: Vec<&str> = order
        .into_iter()
        .filter(|k| *k != "sample.seed")
        .filter(|k| {
            let v = &values[k];
            v.len() > 1 && v.iter().all(|x| x.parse::<f64>().is_ok())
        })
        .collect();
    let preferred = varied.iter().find(|k| **k == "shear.confining_pressure");
    preferred.or(varied.first()).map(|k| k.to_string())
}

/// Per path: (x, mean, sd) of the peak friction angle (degrees) over the tasks at each value of
/// `key`, x that value times `factor` (the axis' unit per config unit).
fn angle_curves(
    plan: &Plan,
    rows: &[StudyRow],
    key: &str,
    factor: f64,
) -> Vec<crate::report::ErrorSeries> {
    let mut out = Vec::new();
    for &path in StressPath::ALL {
        let mut at: BTreeMap<u64, (f64, Vec<f64>)> = BTreeMap::new();
        for (t, r) in plan.tasks.iter().zip(rows) {
            if t.path != path || !r.run.phi_peak_deg.is_finite() {
                continue;
            }
            let Some(x) = t
                .overrides
                .iter()
                .find(|(k, _)| k == key)
                .and_then(|(_, v)| v.parse::<f64>().ok())
            else {
                continue;
            };
            at.entry(x.to_bits())
                .or_insert((x, Vec::new()))
                .1
                .push(r.run.phi_peak_deg);
        }
        let mut pts: Vec<(f64, f64, f64)> = at
            .values()
            .map(|(x, v)| {
                let (m, sd) = stats::mean_sd(v);
                (x * factor, m, sd)
            })
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        if !pts.is_empty() {
            out.push((path.label().to_string(), pts));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::testing::{leave, written};
    use super::*;

    #[test]
    fn a_study_row_has_a_column_per_cell() {
        let t = super::super::testing::plan("[grid]\npath = [\"ctc\"]\n").tasks[0].clone();
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        w.serialize(StudyRow::of(&t, "pending".into(), None))
            .unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let columns = StudyRow::columns().unwrap();
        assert_eq!(text.trim_end().split(',').count(), columns.len());
        let at = |c: &str| columns.iter().position(|k| k == c).unwrap();
        // The summary's columns between the task's and collect's own.
        assert_eq!(at("status") + 1, at("particles"));
        assert_eq!(at("particle_steps_per_second") + 1, at("inertial_number"));
    }

    #[test]
    fn collect_merges_summaries_and_draws_the_envelope() {
        let w = written(
            "study-coll",
            "[grid]\npath = [\"ctc\", \"psc\"]\n\"shear.confining_pressure\" = [50e3, 100e3]\n\"sample.seed\" = [1, 2]\n",
        );
        // Synthetic summaries: PSC stronger than CTC, and one task left unfinished.
        for t in &w.plan.tasks[..w.plan.tasks.len() - 1] {
            let ratio = match t.path {
                StressPath::Psc => 4.0,
                _ => 3.0,
            } + 0.01 * t.id as f64;
            let s = records::Summary {
                particles: 1000,
                wall_seconds: 1.0,
                e0: 0.55,
                peak_ratio: ratio,
                ratio_at_end: ratio - 0.5,
                b_at_end: 0.3,
                ..records::Summary::unknown(t.path)
            };
            leave(&w.dir, t.id, records::Outcome::Ok(Box::new(s)));
        }
        let rows = collect(&w.dir).unwrap();
        assert_eq!(rows.len(), w.plan.tasks.len());
        assert_eq!(rows.last().unwrap().status, "pending");
        let r0 = &rows[0];
        assert!(
            (r0.run.phi_peak_deg - 30.0).abs() < 1e-9,
            "σ1/σ3 = 3 is φ = 30°"
        );
        assert!(r0.run.b_at_peak.is_nan());
        let text = std::fs::read_to_string(w.dir.join("study.csv")).unwrap();
        assert_eq!(text.lines().count(), w.plan.tasks.len() + 1);
        // The envelope's means wait for the last task: over three of four it would be another
        // study's.
        let last = w.plan.tasks.len() - 1;
        assert_eq!(unfinished(&rows), [(last, "pending")]);
        assert!(!w.dir.join("study_friction_angle.png").exists());
        // Asked for over the ended tasks, it is drawn, and every table heads with the note.
        let partial = collect_as(&w.dir, true).unwrap();
        assert_eq!(partial.written, [Reading::Envelope]);
        assert!(w.dir.join("study_friction_angle.png").exists());
        let note = partial_note(&partial.rows).unwrap();
        assert_eq!(
            note,
            format!(
                "partial: {last} of {} tasks finished (unfinished: {last} (pending))",
                last + 1
            )
        );
        assert!(partial_head(Some(&note)).starts_with(&format!("**{note}**")));
        assert_eq!(partial_head(None), "");
        let t = &w.plan.tasks[last];
        let s = records::Summary {
            peak_ratio: 3.5,
            ..records::Summary::unknown(t.path)
        };
        leave(&w.dir, t.id, records::Outcome::Ok(Box::new(s)));
        assert!(unfinished(&collect(&w.dir).unwrap()).is_empty());
        for f in Reading::Envelope.outputs() {
            assert!(w.dir.join(f).exists(), "{f}");
        }
        // The last task run again: the complete collect's envelope is not left beside it.
        std::fs::remove_file(task_dir(&w.dir, t.id).join(records::SUMMARY_FILE)).unwrap();
        assert_eq!(unfinished(&collect(&w.dir).unwrap()), [(last, "pending")]);
        assert!(!w.dir.join("study_friction_angle.png").exists());
        assert!(!w.dir.join("study_friction_angle.svg").exists());
        assert_eq!(
            varied_key(&w.plan).as_deref(),
            Some("shear.confining_pressure")
        );
    }

    #[test]
    fn an_envelope_is_drawn_against_the_confining_pressure() {
        let p = super::super::testing::plan(
            "[[list]]\n\"prepare.pressure\" = 50e3\n\"shear.confining_pressure\" = 50e3\n\
             [[list]]\n\"prepare.pressure\" = 1e5\n\"shear.confining_pressure\" = 1e5\n",
        );
        assert_eq!(varied_key(&p).as_deref(), Some("shear.confining_pressure"));
        let p = super::super::testing::plan(
            "[[list]]\n\"material.friction\" = 0.3\n[[list]]\n\"material.friction\" = 0.5\n",
        );
        assert_eq!(varied_key(&p).as_deref(), Some("material.friction"));
    }

    /// series.csv of a run whose σ1/σ3 rises to `peak` over 5 rows (every other column 0, the
    /// void ratio 0.55).
    fn leave_series(dir: &Path, task: usize, peak: f64) {
        let mut text = Row::COLUMNS.join(",") + "\n";
        for i in 0..5 {
            let value = |c: &&str| match *c {
                "eps1" => format!("{}", 0.005 * i as f64),
                "ratio" => format!("{}", 1.0 + (peak - 1.0) * i as f64 / 4.0),
                "void_ratio" => "0.55".into(),
                _ => "0".into(),
            };
            text += &(Row::COLUMNS.iter().map(value).collect::<Vec<_>>().join(",") + "\n");
        }
        std::fs::write(task_dir(dir, task).join(records::SERIES_FILE), text).unwrap();
    }

    #[test]
    fn speed_accuracy_charts_draw_every_lever() {
        // The shape of docs/studies/speed_accuracy: (settings, wall time s, peak error).
        let tasks: [(&str, f64, f64); 14] = [
            ("", 260.0, 0.0),
            ("\"shear.strain_per_step\" = 4e-7", 133.0, 0.0072),
            ("\"shear.strain_per_step\" = 1e-6", 54.0, 0.027),
            ("\"shear.strain_per_step\" = 6e-6", 9.1, 0.117),
            ("\"shear.strain_per_step\" = 1e-5", 3.2, 0.158),
            (
                "\"sample.particles\" = 1000\n\"sample.seed\" = 1",
                29.0,
                0.009,
            ),
            (
                "\"sample.particles\" = 1000\n\"sample.seed\" = 2",
                24.0,
                0.021,
            ),
            ("\"sample.seed\" = 2", 250.0, 0.004),
            (
                "\"run.dt\" = 5e-7\n\"shear.strain_per_step\" = 1e-7",
                410.0,
                0.0025,
            ),
            (
                "\"run.dt\" = 2e-6\n\"shear.strain_per_step\" = 4e-7",
                100.0,
                0.001,
            ),
            ("\"run.servo_interval\" = 1", 360.0, 0.00056),
            ("\"run.servo_interval\" = 20", 117.0, 0.0014),
            ("\"run.servo_interval\" = 50", 118.0, 0.0013),
            ("backend = \"gpu\"", 20.0, 0.002),
        ];
        let lists: String = tasks
            .iter()
            .map(|t| format!("[[list]]\n{}\n", t.0))
            .collect();
        let text = format!("name = \"speed_accuracy\"\nreference_task = 0\n{lists}");
        let w = written("study-sa", &text);
        // `written` leaves study.toml empty; collect reads the reference task there.
        std::fs::write(w.dir.join("study.toml"), &text).unwrap();
        for (t, &(_, wall, error)) in w.plan.tasks.iter().zip(&tasks) {
            let s = records::Summary {
                particles: 1000,
                wall_seconds: wall,
                peak_ratio: 3.0 * (1.0 + error),
                ..records::Summary::unknown(t.path)
            };
            leave(&w.dir, t.id, records::Outcome::Ok(Box::new(s)));
            leave_series(&w.dir, t.id, 3.0 * (1.0 + error));
        }
        let rows = collect(&w.dir).unwrap();
        for (r, t) in rows.iter().zip(&tasks) {
            assert!((r.peak_error - t.2).abs() < 1e-12, "task {}: {r:?}", r.task);
        }
        assert_eq!(lever(&w.plan.tasks[8]).0, "run.dt");
        assert_eq!(lever(&w.plan.tasks[7]).0, "sample.seed");
        assert_eq!(lever(&w.plan.tasks[13]), ("backend".into(), "gpu".into()));
        assert_eq!(lever(&w.plan.tasks[0]).0, "reference");
        for f in Reading::SpeedAccuracy.outputs() {
            assert!(w.dir.join(f).exists(), "{f}");
        }
    }

    #[test]
    fn study_csv_has_a_typed_column_per_varied_key() {
        let w = written(
            "study-columns",
            "[grid]\npath = [\"ctc\", \"psc\"]\nbackend = [\"cpu\"]\n\
             [[list]]\n\"prepare.pressure\" = 50e3\n\"prepare.method\" = \"damped\"\n\
             [[list]]\n\"prepare.pressure\" = 100e3\n\"sample.seed\" = 3\n",
        );
        collect(&w.dir).unwrap();
        let text = std::fs::read_to_string(w.dir.join("study.csv")).unwrap();
        let mut r = csv::Reader::from_reader(text.as_bytes());
        let head: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        let at = |h: &str| {
            head.iter()
                .position(|x| x == h)
                .unwrap_or_else(|| panic!("{h}: {head:?}"))
        };
        // Beside the overrides, in the order the tasks' overrides list them; backend is not
        // varied.
        let o = at("overrides");
        let beside = &head[o + 1..o + 4];
        assert_eq!(
            beside,
            ["prepare.method", "prepare.pressure", "sample.seed"],
            "{head:?}"
        );
        assert!(!head.contains(&"backend".to_string()), "{head:?}");
        let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
        assert_eq!(rows.len(), 4);
        let pressure: Vec<f64> = rows
            .iter()
            .map(|x| x[at("prepare.pressure")].parse().unwrap())
            .collect();
        assert_eq!(pressure, [50000.0, 50000.0, 100000.0, 100000.0]);
        // Where a task leaves a key alone, the value it ran with: the base's.
        let method: Vec<&str> = rows.iter().map(|x| &x[at("prepare.method")]).collect();
        assert_eq!(method, ["damped", "damped", "fire", "fire"]);
        let seed: Vec<&str> = rows.iter().map(|x| &x[at("sample.seed")]).collect();
        assert_eq!(seed[2], "3");
        assert_ne!(seed[0], "3");
        // The overrides string is still there, and the columns after it in their place.
        assert!(rows[0][at("overrides")].contains("prepare.pressure=50000.0"));
        assert_eq!(&rows[0][at("overrides") + 4], "pending", "{head:?}");
    }
}
