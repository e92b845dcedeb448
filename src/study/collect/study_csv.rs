//! study.csv: the study's rows, with a typed column per key the tasks vary.

use super::StudyRow;
use crate::study::plan::{config_of, Plan};
use anyhow::Result;

/// study.csv: one row per task, its columns `StudyRow`'s with, after `overrides`, one column per
/// key the tasks vary (`varied_columns`), so that a table reader groups by a key's value without
/// parsing the overrides.
pub(super) fn study_csv(plan: &Plan, rows: &[StudyRow]) -> Result<Vec<u8>> {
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

#[cfg(test)]
mod tests {
    use crate::study::collect::collect;
    use crate::study::testing::written;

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
