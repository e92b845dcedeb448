//! `collect`: every task's summary merged into DIR/study.csv (`study_csv`), the errors against
//! the study's reference task (`accuracy`), and the study's readings (`charts` and the readings'
//! own rooms).

mod accuracy;
mod charts;
mod study_csv;

use super::files::{read_plan, task_dir};
use super::plan::{overrides_text, Plan, Task};
use super::readings::Reading;
use crate::records::{self, Headline, Status, StressPath};
use accuracy::accuracy;
use anyhow::{Context as _, Result};
use charts::{envelope_chart, speed_accuracy_charts, varied_key};
use std::path::Path;
use study_csv::study_csv;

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
            Ok(None) if super::files::prep_failure(dir, t.prep).is_some() => {
                (None, PREP_FAILED.to_string())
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

/// `partial: N of M tasks finished[, K failed]; unfinished: …` where tasks of `rows` have not
/// ended (a failed task has, and is counted apart), for every reading written over the others
/// only. No parentheses inside: the figures' titles put the note in a pair of their own.
pub fn partial_note(rows: &[StudyRow]) -> Option<String> {
    let unfinished = unfinished(rows);
    (!unfinished.is_empty()).then(|| {
        format!(
            "partial: {}; unfinished: {}",
            ended_count(rows),
            unfinished_text(&unfinished)
        )
    })
}

/// `N of M tasks finished`, with `, K failed` where tasks failed: the count the study's last
/// line and a partial reading both give (a failed task has ended, but is no finished run).
pub fn ended_count(rows: &[StudyRow]) -> String {
    let count = |s: Status| rows.iter().filter(|r| r.status == s.name()).count();
    let failed = match count(Status::Failed) {
        0 => String::new(),
        k => format!(", {k} failed"),
    };
    format!(
        "{} of {} tasks finished{failed}",
        count(Status::Ok),
        rows.len()
    )
}

/// A reading's table's first line where it is over some tasks only (`partial_note`).
fn partial_head(note: Option<&str>) -> String {
    note.map_or(String::new(), |n| format!("**{n}**\n\n"))
}

/// A reading's numbers as DIR/STEM.json and its table as DIR/STEM.md, the table headed by `note`
/// where the reading is over some tasks only (`partial_head`).
pub(super) fn write_tables(
    dir: &Path,
    stem: &str,
    numbers: &impl serde::Serialize,
    table: &str,
    note: Option<&str>,
) -> Result<()> {
    let json = serde_json::to_string_pretty(numbers)?;
    crate::output::write_atomic(&dir.join(format!("{stem}.json")), json.as_bytes())?;
    crate::output::write_atomic(
        &dir.join(format!("{stem}.md")),
        (partial_head(note) + table).as_bytes(),
    )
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

/// `unfinished`'s tasks for a message, grouped by status in the order the statuses first come:
/// `1, 2 pending; 3 interrupted`, at most ten named.
pub fn unfinished_text(unfinished: &[(usize, &str)]) -> String {
    const NAMED: usize = 10;
    let mut groups: Vec<(&str, Vec<String>)> = Vec::new();
    for &(task, status) in unfinished.iter().take(NAMED) {
        match groups.iter_mut().find(|g| g.0 == status) {
            Some(g) => g.1.push(task.to_string()),
            None => groups.push((status, vec![task.to_string()])),
        }
    }
    let text: Vec<String> = groups
        .into_iter()
        .map(|(status, tasks)| format!("{} {status}", tasks.join(", ")))
        .collect();
    match unfinished.len().checked_sub(NAMED) {
        Some(more) if more > 0 => format!("{} and {more} more", text.join("; ")),
        _ => text.join("; "),
    }
}

/// study.csv's status of a task whose summary.json cannot be read.
pub const CORRUPT: &str = "corrupt";

/// study.csv's status of a task whose preparation failed (`files::prep_failure` says why).
pub const PREP_FAILED: &str = "prep-failed";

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
    fn a_failed_task_is_counted_as_failed_not_as_finished() {
        let plan = super::super::testing::plan("[grid]\n\"sample.seed\" = [1, 2, 3, 4]\n");
        let statuses = ["ok", "failed", "pending", "ok"];
        let rows: Vec<StudyRow> = plan
            .tasks
            .iter()
            .zip(statuses)
            .map(|(t, s)| StudyRow::of(t, s.into(), None))
            .collect();
        assert_eq!(ended_count(&rows), "2 of 4 tasks finished, 1 failed");
        assert_eq!(
            partial_note(&rows).unwrap(),
            "partial: 2 of 4 tasks finished, 1 failed; unfinished: 2 pending"
        );
        assert_eq!(ended_count(&rows[..1]), "1 of 1 tasks finished");
        let mixed = [(1, "pending"), (3, "interrupted"), (4, "pending")];
        assert_eq!(unfinished_text(&mixed), "1, 4 pending; 3 interrupted");
        let many: Vec<(usize, &str)> = (0..12).map(|t| (t, "pending")).collect();
        assert_eq!(
            unfinished_text(&many),
            "0, 1, 2, 3, 4, 5, 6, 7, 8, 9 pending and 2 more"
        );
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
                "partial: {last} of {} tasks finished; unfinished: {last} pending",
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
}
