//! Loading one run directory (`series.csv` + `summary.json`) into plain vectors.

use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub use crate::protocol::Path as StressPath;

/// For a run without a summary: the stress path its directory's name mentions ("runs/PSC_dense").
fn path_in_dir_name(dir: &Path) -> Option<StressPath> {
    path_named(&dir.to_string_lossy())
}

fn path_named(text: &str) -> Option<StressPath> {
    let lower = text.to_ascii_lowercase();
    if lower.contains("psc") {
        Some(StressPath::Psc)
    } else if lower.contains("ctc") {
        Some(StressPath::Ctc)
    } else {
        None
    }
}

/// The columns of `series.csv` the report uses, one vector per column.
/// Strains are fractions (not %), compression positive.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    pub eps1: Vec<f64>,
    pub eps2: Vec<f64>,
    pub eps3: Vec<f64>,
    pub epsv: Vec<f64>,
    pub ratio: Vec<f64>,
    pub b: Vec<f64>,
    pub di: Vec<f64>,
    pub void_ratio: Vec<f64>,
    pub cn: Vec<f64>,
    pub sliding_fraction: Vec<f64>,
    pub h11: Vec<f64>,
    pub h33: Vec<f64>,
    pub hs11: Vec<f64>,
    pub hs33: Vec<f64>,
    pub hw11: Vec<f64>,
    pub hw33: Vec<f64>,
}

impl Series {
    pub fn len(&self) -> usize {
        self.eps1.len()
    }

    pub fn is_empty(&self) -> bool {
        self.eps1.is_empty()
    }

    /// Fabric anisotropy H11/H33 over all contacts.
    pub fn fabric_ratio(&self) -> Vec<f64> {
        elementwise_ratio(&self.h11, &self.h33)
    }

    /// Fabric anisotropy of the strong contacts, Hs11/Hs33.
    pub fn strong_fabric_ratio(&self) -> Vec<f64> {
        elementwise_ratio(&self.hs11, &self.hs33)
    }

    /// Fabric anisotropy of the weak contacts, Hw11/Hw33.
    pub fn weak_fabric_ratio(&self) -> Vec<f64> {
        elementwise_ratio(&self.hw11, &self.hw33)
    }
}

/// `a / b` per element; a zero denominator gives NaN so plots and checks skip it
/// instead of drawing an infinite spike.
pub fn elementwise_ratio(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| if y == 0.0 { f64::NAN } else { x / y })
        .collect()
}

/// One loaded run: its stress path, the series and the raw summary.
#[derive(Clone, Debug)]
pub struct Run {
    pub path: StressPath,
    pub dir: PathBuf,
    pub series: Series,
    /// `summary.json` as loose JSON, so missing optional keys never fail the load.
    pub summary: Value,
}

impl Run {
    /// A numeric summary key, if present and finite.
    pub fn summary_f64(&self, key: &str) -> Option<f64> {
        self.summary
            .get(key)
            .and_then(Value::as_f64)
            .filter(|v| v.is_finite())
    }

    pub fn summary_str(&self, key: &str) -> Option<&str> {
        self.summary.get(key).and_then(Value::as_str)
    }
}

/// Reads `DIR/series.csv` and `DIR/summary.json`; the stress path comes from the
/// summary's `"path"` and falls back to the directory name.
pub fn load_run(dir: &Path) -> Result<Run> {
    let summary = read_summary(&dir.join("summary.json"))?;
    let path = match summary.get("path").and_then(Value::as_str) {
        Some(name) => name
            .parse::<StressPath>()
            .with_context(|| format!("{}/summary.json", dir.display()))?,
        None => path_in_dir_name(dir)
            .with_context(|| format!("cannot tell whether {} is CTC or PSC", dir.display()))?,
    };
    let csv_path = dir.join("series.csv");
    let file = std::fs::File::open(&csv_path)
        .with_context(|| format!("opening {}", csv_path.display()))?;
    let series = parse_series(file).with_context(|| format!("reading {}", csv_path.display()))?;
    Ok(Run {
        path,
        dir: dir.to_path_buf(),
        series,
        summary,
    })
}

/// A missing summary is tolerated (empty object) because every value taken
/// from it has a fallback computed from the series.
fn read_summary(path: &Path) -> Result<Value> {
    match std::fs::read_to_string(path) {
        Ok(text) => {
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Value::Object(Default::default())),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Parses the CSV by header name, so column order and extra columns do not matter.
pub fn parse_series<R: std::io::Read>(reader: R) -> Result<Series> {
    let mut csv = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(reader);
    let index: HashMap<String, usize> = csv
        .headers()?
        .iter()
        .enumerate()
        .map(|(i, name)| (name.to_string(), i))
        .collect();
    let names = [
        "eps1",
        "eps2",
        "eps3",
        "epsv",
        "ratio",
        "b",
        "di",
        "void_ratio",
        "cn",
        "sliding_fraction",
        "h11",
        "h33",
        "hs11",
        "hs33",
        "hw11",
        "hw33",
    ];
    let mut columns: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let positions = names
        .iter()
        .map(|n| {
            index
                .get(*n)
                .copied()
                .with_context(|| format!("missing column {n}"))
        })
        .collect::<Result<Vec<_>>>()?;
    for (row_no, record) in csv.records().enumerate() {
        let record = record?;
        for (column, &pos) in columns.iter_mut().zip(&positions) {
            column.push(parse_cell(record.get(pos).unwrap_or(""), row_no)?);
        }
    }
    let mut it = columns.into_iter();
    let mut next = || it.next().unwrap_or_default();
    Ok(Series {
        eps1: next(),
        eps2: next(),
        eps3: next(),
        epsv: next(),
        ratio: next(),
        b: next(),
        di: next(),
        void_ratio: next(),
        cn: next(),
        sliding_fraction: next(),
        h11: next(),
        h33: next(),
        hs11: next(),
        hs33: next(),
        hw11: next(),
        hw33: next(),
    })
}

/// Empty cells count as missing (NaN) like the writer's explicit `NaN`.
fn parse_cell(cell: &str, row_no: usize) -> Result<f64> {
    if cell.is_empty() {
        return Ok(f64::NAN);
    }
    match cell.parse::<f64>() {
        Ok(v) => Ok(v),
        Err(_) => bail!("row {}: not a number: {cell:?}", row_no + 1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "step,time,eps1,eps2,eps3,epsv,s1,s2,s3,ratio,b,di,void_ratio,cn,n_contacts,sliding_fraction,h11,h22,h33,hs11,hs22,hs33,hw11,hw22,hw33,kinetic_energy,unbalanced";

    #[test]
    fn parses_nan_and_columns_by_name() {
        let text = format!(
            "{HEADER}\n0,0,0,0,0,0,1e5,1e5,1e5,1,NaN,NaN,0.6,5.9,100,0,0.33,0.33,0.33,0.15,0.15,0.15,0.18,0.18,0.18,0,0\n\
             1,1,0.01,-0.005,-0.005,0.001,2e5,1e5,1e5,2,0,0.5,0.6,5.5,90,0.1,0.36,0.32,0.32,0.2,0.15,0.1,0.16,0.17,0.22,0,0\n"
        );
        let s = parse_series(text.as_bytes()).unwrap();
        assert_eq!(s.len(), 2);
        assert!(s.b[0].is_nan());
        assert_eq!(s.b[1], 0.0);
        assert_eq!(s.eps1[1], 0.01);
        assert_eq!(s.cn, vec![5.9, 5.5]);
        assert!((s.strong_fabric_ratio()[1] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn missing_column_is_an_error() {
        let text = "eps1,ratio\n0,1\n";
        assert!(parse_series(text.as_bytes()).is_err());
    }

    #[test]
    fn path_from_text() {
        assert_eq!(path_named("runs/PSC_dense"), Some(StressPath::Psc));
        assert_eq!(path_named("ctc"), Some(StressPath::Ctc));
        assert_eq!(path_named("iso"), None);
    }

    #[test]
    fn zero_denominator_gives_nan() {
        let r = elementwise_ratio(&[1.0, 2.0], &[0.0, 4.0]);
        assert!(r[0].is_nan());
        assert_eq!(r[1], 0.5);
    }
}
