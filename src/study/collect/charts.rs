//! The study's own figures: the peak friction angle's envelope and the speed–accuracy charts.

use super::{titled, StudyRow};
use crate::records::StressPath;
use crate::report::stats;
use crate::report::{Axis, Style, XyCurve};
use crate::study::plan::{Plan, Task};
use crate::study::units::unit_of;
use anyhow::Result;
use std::collections::BTreeMap;
use std::path::Path;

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
pub(super) fn speed_accuracy_charts(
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
    let charts = [
        (
            "speed_accuracy",
            "Peak σ1/σ3 error against wall time, per lever",
            Axis::log("wall time (s)"),
            pareto,
        ),
        (
            "error_vs_inertial_number",
            "Peak σ1/σ3 error against the inertial number",
            Axis::log("inertial number I (–)"),
            vs_i,
        ),
    ];
    for (stem, title, x, curves) in charts {
        crate::report::write_xy(dir, (stem, &titled(title, note)), (&x, &error), curves)?;
    }
    Ok(())
}

/// study_friction_angle.png: the peak friction angle against the key the study varies
/// (`varied_key`) in its unit, one line per path, mean ± standard deviation over the rest.
pub(super) fn envelope_chart(
    dir: &Path,
    plan: &Plan,
    rows: &[StudyRow],
    note: Option<&str>,
) -> Result<bool> {
    let Some(key) = varied_key(plan) else {
        return Ok(false);
    };
    let unit = unit_of(&key);
    let curves = angle_curves(plan, rows, &key, unit.factor);
    if curves.iter().all(|c| c.1.is_empty()) {
        return Ok(false);
    }
    let title = titled(
        &format!("{}: peak friction angle, mean ± sd", plan.name),
        note,
    );
    let axes = (&unit.axis(), &Axis::linear("peak φ (degrees)"));
    crate::report::write_errorbars(dir, ("study_friction_angle", &title), axes, curves, vec![])?;
    Ok(true)
}

/// The key the tasks vary with numeric values, other than the seed: the shear's confining
/// pressure where it is one (an envelope is drawn against σ3, whatever the preparation followed it
/// with), else the first.
pub(super) fn varied_key(plan: &Plan) -> Option<String> {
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
    use super::*;
    use crate::records::{self, Row};
    use crate::study::collect::collect;
    use crate::study::files::task_dir;
    use crate::study::readings::Reading;
    use crate::study::testing::{leave, plan, written};

    #[test]
    fn an_envelope_is_drawn_against_the_confining_pressure() {
        let p = plan(
            "[[list]]\n\"prepare.pressure\" = 50e3\n\"shear.confining_pressure\" = 50e3\n\
             [[list]]\n\"prepare.pressure\" = 1e5\n\"shear.confining_pressure\" = 1e5\n",
        );
        assert_eq!(varied_key(&p).as_deref(), Some("shear.confining_pressure"));
        let p =
            plan("[[list]]\n\"material.friction\" = 0.3\n[[list]]\n\"material.friction\" = 0.5\n");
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

    /// A finished task whose series cannot be read is an error naming the task, never a task
    /// left without its errors.
    #[test]
    fn a_finished_task_without_its_series_is_an_error_naming_it() {
        let text = "name = \"speed_accuracy\"\nreference_task = 0\n[[list]]\n\n\
                    [[list]]\n\"shear.strain_per_step\" = 4e-7\n";
        let w = written("study-unread", text);
        std::fs::write(w.dir.join("study.toml"), text).unwrap();
        for t in &w.plan.tasks {
            let s = records::Summary {
                particles: 1000,
                wall_seconds: 1.0,
                peak_ratio: 3.0,
                ..records::Summary::unknown(t.path)
            };
            leave(&w.dir, t.id, records::Outcome::Ok(Box::new(s)));
        }
        leave_series(&w.dir, 0, 3.0);
        let bad = "eps1,ratio\nnot,a number\n";
        std::fs::write(task_dir(&w.dir, 1).join(records::SERIES_FILE), bad).unwrap();
        let e = collect(&w.dir).expect_err("an unreadable series is an error");
        assert!(
            format!("{e:#}").contains("task 1 is finished, but its series"),
            "{e:#}"
        );
    }
}
