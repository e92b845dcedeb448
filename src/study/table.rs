//! study.csv read back as typed columns (`read_study`): what a table reader (the Python package's
//! `read_study`) gets instead of parsing the file by its column names.

use super::collect::HEAD_COLUMNS;
use crate::config::keys::{self, Kind};
use crate::error::{Class, ResultExt};
use anyhow::{anyhow, Context, Result};
use std::path::Path;

/// One column of study.csv, in the type of what it holds.
#[derive(Clone, Debug, PartialEq)]
pub enum StudyColumn {
    /// Numbers; an empty cell (a task without a summary) is NaN.
    Real(Vec<f64>),
    /// Whole numbers: the task and preparation ids, the sphere count, an integer key's values.
    Int(Vec<i64>),
    /// Names and text: the path, the overrides, the status, a name key's values, `backend`.
    Text(Vec<String>),
}

/// One named column with its unit (SI, as config.toml and summary.json write them; "–" for a
/// pure number).
#[derive(Clone, Debug, PartialEq)]
pub struct StudyField {
    pub name: String,
    pub unit: String,
    pub column: StudyColumn,
}

/// study.csv's columns in the file's order: one row per task (`collect::StudyRow`) and, after
/// `overrides`, one column per key the tasks vary.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyTable {
    pub fields: Vec<StudyField>,
    pub rows: usize,
}

/// The columns of a row of study.csv that are whole numbers (`StudyRow`'s and `Headline`'s
/// `usize` fields).
const INT_COLUMNS: [&str; 3] = ["task", "prep", "particles"];

/// What a column holds: the own columns by `StudyRow`'s field types; a varied key by its kind in
/// the key table (`backend` and lists as text).
fn kind_of(name: &str) -> Holds {
    if INT_COLUMNS.contains(&name) {
        return Holds::Int;
    }
    if HEAD_COLUMNS.contains(&name) || name == "backend" {
        return Holds::Text;
    }
    match keys::find(name).map(|k| k.kind) {
        Some(Kind::Int) => Holds::Int,
        Some(Kind::Float) | None => Holds::Real,
        Some(Kind::Floats | Kind::Choice(_)) => Holds::Text,
    }
}

/// What a column's cells are.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Holds {
    Real,
    Int,
    Text,
}

/// A column's unit: a varied key's from the key table; an own column's by its name's ending
/// (`_deg` degrees, `_pa` Pa, `wall_seconds` s, `per_second` 1/s), else a pure number.
fn unit_of(name: &str) -> String {
    if let Some(k) = keys::find(name) {
        return k.unit.to_string();
    }
    let unit = if name.ends_with("_deg") {
        "deg"
    } else if name.ends_with("_pa") {
        "Pa"
    } else if name.ends_with("per_second") {
        "1/s"
    } else if name.ends_with("_seconds") {
        "s"
    } else {
        "–"
    };
    unit.to_string()
}

/// DIR/study.csv (written by `collect`) as typed columns. A missing file is bad input naming
/// the remedy (`triax study collect DIR`).
pub fn read_study(dir: &Path) -> Result<StudyTable> {
    let file = dir.join("study.csv");
    let text = std::fs::read_to_string(&file)
        .with_context(|| {
            format!(
                "cannot read {}: run the study, or `triax study collect {}`",
                file.display(),
                dir.display()
            )
        })
        .class(Class::BadInput)?;
    parse(&text).with_context(|| format!("{} is not a study.csv", file.display()))
}

fn parse(text: &str) -> Result<StudyTable> {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let head: Vec<String> = r.headers()?.iter().map(str::to_string).collect();
    let records: Vec<csv::StringRecord> = r.records().collect::<Result<_, _>>()?;
    let fields = head
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let cells = records.iter().map(|rec| rec.get(c).unwrap_or(""));
            let column = column(kind_of(name), cells)
                .with_context(|| format!("column {name}"))
                .class(Class::BadInput)?;
            Ok(StudyField {
                name: name.clone(),
                unit: unit_of(name),
                column,
            })
        })
        .collect::<Result<_>>()?;
    Ok(StudyTable {
        fields,
        rows: records.len(),
    })
}

fn column<'a>(kind: Holds, cells: impl Iterator<Item = &'a str>) -> Result<StudyColumn> {
    Ok(match kind {
        Holds::Text => StudyColumn::Text(cells.map(str::to_string).collect()),
        Holds::Real => StudyColumn::Real(
            cells
                .map(|c| match c {
                    "" => Ok(f64::NAN),
                    c => c.parse().map_err(|_| anyhow!("'{c}' is not a number")),
                })
                .collect::<Result<_>>()?,
        ),
        Holds::Int => StudyColumn::Int(
            cells
                .map(|c| c.parse().map_err(|_| anyhow!("'{c}' is not an integer")))
                .collect::<Result<_>>()?,
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::super::collect::collect;
    use super::super::testing::{leave, written};
    use super::*;
    use crate::records;

    #[test]
    fn study_csv_reads_back_as_the_rows_collect_wrote() {
        let w = written(
            "study-table",
            "[grid]\npath = [\"ctc\", \"psc\"]\n\
             [[list]]\n\"shear.confining_pressure\" = 50e3\n\"prepare.method\" = \"damped\"\n\
             [[list]]\n\"shear.confining_pressure\" = 100e3\n\"sample.seed\" = 3\n",
        );
        let t = &w.plan.tasks[0];
        let s = records::Summary {
            particles: 1000,
            peak_ratio: 3.0,
            ..records::Summary::unknown(t.path)
        };
        leave(&w.dir, t.id, records::Outcome::Ok(Box::new(s)));
        let rows = collect(&w.dir).unwrap();
        let table = read_study(&w.dir).unwrap();
        assert_eq!(table.rows, rows.len());
        let get = |name: &str| {
            let f = table.fields.iter().find(|f| f.name == name);
            f.unwrap_or_else(|| panic!("{name}")).clone()
        };
        let ids: Vec<i64> = rows.iter().map(|r| r.task as i64).collect();
        assert_eq!(get("task").column, StudyColumn::Int(ids));
        let paths: Vec<String> = rows.iter().map(|r| r.path.name().to_string()).collect();
        assert_eq!(get("path").column, StudyColumn::Text(paths));
        let StudyColumn::Real(peak) = get("peak_ratio").column else {
            panic!("peak_ratio is a number");
        };
        assert_eq!(peak[0], 3.0);
        assert!(peak[1].is_nan(), "a task without a summary has NaN");
        // The varied keys: typed by the key table, in the key's unit.
        let p = get("shear.confining_pressure");
        assert_eq!(p.unit, "Pa");
        assert_eq!(p.column, StudyColumn::Real(vec![50e3, 50e3, 100e3, 100e3]));
        assert!(matches!(get("sample.seed").column, StudyColumn::Int(_)));
        assert!(matches!(get("prepare.method").column, StudyColumn::Text(_)));
        assert_eq!(get("phi_peak_deg").unit, "deg");
        assert_eq!(get("particles").column, {
            let n: Vec<i64> = rows.iter().map(|r| r.run.particles as i64).collect();
            StudyColumn::Int(n)
        });
        assert_eq!(
            get("status").column,
            StudyColumn::Text(rows.iter().map(|r| r.status.clone()).collect())
        );
    }

    #[test]
    fn a_study_without_its_csv_is_bad_input_naming_collect() {
        let dir = std::env::temp_dir().join(format!("triax-no-study-{}", std::process::id()));
        let e = read_study(&dir).unwrap_err();
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        assert!(format!("{e:#}").contains("triax study collect"), "{e:#}");
    }

    #[test]
    fn a_cell_of_the_wrong_type_is_named() {
        let e = parse("task,prep\n0,x\n").unwrap_err();
        assert!(
            format!("{e:#}").contains("column prep: 'x' is not an integer"),
            "{e:#}"
        );
    }
}
