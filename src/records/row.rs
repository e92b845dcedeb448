//! series.csv: the one series schema. `schema!` below lists the columns once; the row a run
//! writes (`Row`), the columns a report reads (`Series`) and the column names all come from it,
//! and the csv crate writes and reads it by those names.

use crate::cell::Cell;
use crate::engine::Sums;
use crate::measure::micro::{self, Micro};
use crate::measure::{self, Reference};
use anyhow::{Context, Result};
use std::path::Path;

/// Declares `Row` (one series row) and `Series` (the same columns as vectors) from one list.
macro_rules! schema {
    ($( $(#[$doc:meta])* $name:ident: $ty:ty ),+ $(,)?) => {
        /// One row of series.csv (SI units, compression positive, engineering strains from the
        /// start of shear).
        #[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize, PartialEq)]
        pub struct Row {
            $( $(#[$doc])* pub $name: $ty, )+
        }

        /// The rows of a series as one vector per column (what figures and checks read).
        #[derive(Clone, Debug, Default, PartialEq)]
        pub struct Series {
            $( pub $name: Vec<$ty>, )+
        }

        impl Row {
            /// The column names, in file order.
            pub const COLUMNS: &'static [&'static str] = &[$(stringify!($name)),+];
        }

        impl Series {
            pub fn push(&mut self, r: &Row) {
                $( self.$name.push(r.$name); )+
            }

            /// Every column by name, in file order (the Python package's DataFrame).
            pub fn columns(&self) -> Vec<(&'static str, Column<'_>)> {
                vec![$( (stringify!($name), Column::from(self.$name.as_slice())) ),+]
            }
        }
    };
}

/// One column of a `Series`, as numbers of its own type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Column<'a> {
    Real(&'a [f64]),
    Count(&'a [u64]),
}

impl<'a> From<&'a [f64]> for Column<'a> {
    fn from(v: &'a [f64]) -> Self {
        Column::Real(v)
    }
}

impl<'a> From<&'a [u64]> for Column<'a> {
    fn from(v: &'a [u64]) -> Self {
        Column::Count(v)
    }
}

schema! {
    step: u64,
    time: f64,
    eps1: f64,
    eps2: f64,
    eps3: f64,
    /// Volumetric strain (V0 − V)/V0.
    epsv: f64,
    s1: f64,
    s2: f64,
    s3: f64,
    /// σ1/σ3.
    ratio: f64,
    b: f64,
    /// Dilatancy index (see `dilatancy_at`).
    di: f64,
    void_ratio: f64,
    cn: f64,
    n_contacts: u64,
    sliding_fraction: f64,
    h11: f64,
    h22: f64,
    h33: f64,
    hs11: f64,
    hs22: f64,
    hs33: f64,
    hw11: f64,
    hw22: f64,
    hw33: f64,
    kinetic_energy: f64,
    unbalanced: f64,
    // The micromechanical readings (`measure::micro`, on the host from the row's state), after
    // the paper's columns; NaN in a series written before them.
    /// Anisotropy of the contact normals a_c (–), along the stress deviator.
    #[serde(default = "nan")]
    a_c: f64,
    /// Anisotropy of the mean normal force a_n (–).
    #[serde(default = "nan")]
    a_n: f64,
    /// Anisotropy of the tangential force a_t (–), Ouadfel & Rothenburg's scale.
    #[serde(default = "nan")]
    a_t: f64,
    /// q/p by the stress–force–fabric relation, (2/5)(a_c + a_n + (3/2) a_t) (–).
    #[serde(default = "nan")]
    sff_qp: f64,
    /// sff_qp − q/p of the row's stress (–).
    #[serde(default = "nan")]
    sff_residual: f64,
    /// q/p of the strong (fn > ⟨fn⟩) and the weak partial stress, each over its own p (–).
    #[serde(default = "nan")]
    qp_strong: f64,
    #[serde(default = "nan")]
    qp_weak: f64,
    /// The weak network's share of the deviator, σ'_w : σ' / σ' : σ' (–).
    #[serde(default = "nan")]
    weak_share: f64,
    /// Fraction of the contacts with fn > ⟨fn⟩ (–).
    #[serde(default = "nan")]
    strong_fraction: f64,
    /// Mechanical coordination number, rattlers out (–), and the rattlers' fraction of the spheres.
    #[serde(default = "nan")]
    cn_mech: f64,
    #[serde(default = "nan")]
    rattler_fraction: f64,
    /// pdf of fn/⟨fn⟩ (per unit fn/⟨fn⟩) in [k/4, (k + 1)/4), k = 0 … 19.
    #[serde(default = "nan")]
    fn_pdf_00: f64,
    #[serde(default = "nan")]
    fn_pdf_01: f64,
    #[serde(default = "nan")]
    fn_pdf_02: f64,
    #[serde(default = "nan")]
    fn_pdf_03: f64,
    #[serde(default = "nan")]
    fn_pdf_04: f64,
    #[serde(default = "nan")]
    fn_pdf_05: f64,
    #[serde(default = "nan")]
    fn_pdf_06: f64,
    #[serde(default = "nan")]
    fn_pdf_07: f64,
    #[serde(default = "nan")]
    fn_pdf_08: f64,
    #[serde(default = "nan")]
    fn_pdf_09: f64,
    #[serde(default = "nan")]
    fn_pdf_10: f64,
    #[serde(default = "nan")]
    fn_pdf_11: f64,
    #[serde(default = "nan")]
    fn_pdf_12: f64,
    #[serde(default = "nan")]
    fn_pdf_13: f64,
    #[serde(default = "nan")]
    fn_pdf_14: f64,
    #[serde(default = "nan")]
    fn_pdf_15: f64,
    #[serde(default = "nan")]
    fn_pdf_16: f64,
    #[serde(default = "nan")]
    fn_pdf_17: f64,
    #[serde(default = "nan")]
    fn_pdf_18: f64,
    #[serde(default = "nan")]
    fn_pdf_19: f64,
    /// Fraction of the contacts with fn ≥ 5 ⟨fn⟩, beyond the pdf's last bin.
    #[serde(default = "nan")]
    fn_tail: f64,
    /// The program stage the row belongs to, counted from 1 over the expanded stages
    /// (`protocol::program`); 1 in a run of one path and in a series written before programs.
    #[serde(default = "first_stage")]
    stage: u64,
}

impl Row {
    /// The row of a reading after `step` steps (`time` s) from the start of shear; its
    /// dilatancy index is NaN until the rows around it exist (`dilatancy_at`).
    pub fn new(reference: &Reference, step: u64, time: f64, s: &Sums, cell: &Cell) -> Row {
        let length0 = reference.length0;
        let eps: [f64; 3] = std::array::from_fn(|k| (length0[k] - cell.length[k]) / length0[k]);
        let v0 = length0.iter().product::<f64>();
        let sig = measure::diag(&measure::stress(s, cell));
        let h = measure::diag(&measure::fabric(&s.fabric, s.n_contacts));
        let hs = measure::diag(&measure::fabric(&s.fabric_strong, s.n_contacts));
        let hw = measure::diag(&measure::fabric(&s.fabric_weak, s.n_contacts));
        Row {
            step,
            time,
            eps1: eps[0],
            eps2: eps[1],
            eps3: eps[2],
            epsv: (v0 - cell.volume()) / v0,
            s1: sig[0],
            s2: sig[1],
            s3: sig[2],
            ratio: sig[0] / sig[2],
            b: measure::b_value(sig),
            di: f64::NAN,
            void_ratio: measure::void_ratio(cell, reference.solid_volume),
            cn: measure::coordination(s.n_contacts, reference.particles),
            n_contacts: s.n_contacts,
            sliding_fraction: measure::sliding_fraction(s),
            h11: h[0],
            h22: h[1],
            h33: h[2],
            hs11: hs[0],
            hs22: hs[1],
            hs33: hs[2],
            hw11: hw[0],
            hw22: hw[1],
            hw33: hw[2],
            kinetic_energy: s.kinetic_energy,
            unbalanced: measure::unbalanced(s, reference.particles),
            ..Row::unmeasured()
        }
    }

    /// A row with every column NaN (0 for the integers): what nothing has read yet.
    pub fn unmeasured() -> Row {
        let nan = f64::NAN;
        let mut r = Row::default();
        r.set_pdf(&[nan; micro::PDF_BINS]);
        Row {
            a_c: nan,
            a_n: nan,
            a_t: nan,
            sff_qp: nan,
            sff_residual: nan,
            qp_strong: nan,
            qp_weak: nan,
            weak_share: nan,
            strong_fraction: nan,
            cn_mech: nan,
            rattler_fraction: nan,
            fn_tail: nan,
            stage: first_stage(),
            ..r
        }
    }

    /// The row with the micromechanical reading `m` of its state; the relation's residual is
    /// against the row's own q/p.
    pub fn with_micro(mut self, m: &Micro) -> Row {
        let v = measure::Invariants::of_row(&self);
        let sff = micro::sff_qp(m.a_c, m.a_n, m.a_t);
        self.set_pdf(&m.fn_pdf);
        Row {
            a_c: m.a_c,
            a_n: m.a_n,
            a_t: m.a_t,
            sff_qp: sff,
            sff_residual: sff - v.q / v.p,
            qp_strong: m.qp_strong,
            qp_weak: m.qp_weak,
            weak_share: m.weak_share,
            strong_fraction: m.strong_fraction,
            cn_mech: m.cn_mech,
            rattler_fraction: m.rattler_fraction,
            fn_tail: m.fn_tail,
            ..self
        }
    }

    /// The pdf columns fn_pdf_00 … fn_pdf_19, in bin order.
    pub fn pdf(&self) -> [f64; micro::PDF_BINS] {
        PDF_COLUMNS.map(|(get, _)| get(self))
    }

    fn set_pdf(&mut self, pdf: &[f64; micro::PDF_BINS]) {
        for ((_, set), v) in PDF_COLUMNS.iter().zip(pdf) {
            set(self, *v);
        }
    }
}

impl Row {
    /// The paper's columns, those of series.csv before the micromechanical readings (what the
    /// golden data digests: `paper_columns_csv`).
    pub const PAPER_COLUMNS: &'static [&'static str] = Row::COLUMNS.split_at(27).0;
}

/// series.csv text `text` cut down to the columns `Row::PAPER_COLUMNS`, field text unchanged:
/// the file a run wrote before the micromechanical columns were appended.
pub fn paper_columns_csv(text: &str) -> String {
    let keep = Row::PAPER_COLUMNS.len();
    text.lines()
        .map(|line| {
            let mut fields: Vec<&str> = line.splitn(keep + 1, ',').collect();
            fields.truncate(keep);
            fields.join(",") + "\n"
        })
        .collect()
}

/// A missing micromechanical column reads as NaN (a series written before them).
fn nan() -> f64 {
    f64::NAN
}

fn first_stage() -> u64 {
    1
}

type PdfColumn = (fn(&Row) -> f64, fn(&mut Row, f64));

/// Getters and setters of the pdf columns, bin by bin (the csv crate writes no arrays).
const PDF_COLUMNS: [PdfColumn; micro::PDF_BINS] = {
    macro_rules! bins {
        ($($f:ident),+) => { [$((|r: &Row| r.$f, |r: &mut Row, v: f64| r.$f = v)),+] };
    }
    bins!(
        fn_pdf_00, fn_pdf_01, fn_pdf_02, fn_pdf_03, fn_pdf_04, fn_pdf_05, fn_pdf_06, fn_pdf_07,
        fn_pdf_08, fn_pdf_09, fn_pdf_10, fn_pdf_11, fn_pdf_12, fn_pdf_13, fn_pdf_14, fn_pdf_15,
        fn_pdf_16, fn_pdf_17, fn_pdf_18, fn_pdf_19
    )
};

/// The dilatancy index of row `k` over ±`half` rows (`measure::dilatancy_index`); NaN where the
/// window leaves the rows.
pub fn dilatancy_at(rows: &[Row], k: usize, half: usize) -> f64 {
    if half == 0 || k < half || k + half >= rows.len() {
        return f64::NAN;
    }
    let (a, b) = (&rows[k - half], &rows[k + half]);
    measure::dilatancy_index([a.epsv, b.epsv], [a.eps1, b.eps1])
}

/// series.csv text of `rows`, header first.
pub fn series_csv(rows: &[Row]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(w.into_inner()?)
}

/// Rows of series.csv text, by column name (order and extra columns do not matter); an empty
/// cell reads as NaN, like the writer's explicit `NaN`.
pub fn read_rows<R: std::io::Read>(reader: R) -> Result<Vec<Row>> {
    let mut csv = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(reader);
    let headers = csv.headers()?.clone();
    let mut rows = Vec::new();
    for (k, record) in csv.records().enumerate() {
        let record: csv::StringRecord = record?
            .iter()
            .map(|c| if c.is_empty() { "NaN" } else { c })
            .collect();
        rows.push(
            record
                .deserialize(Some(&headers))
                .with_context(|| format!("row {}", k + 1))?,
        );
    }
    Ok(rows)
}

/// The series of the run directory `dir` as columns; bad input where its summary was written over
/// another series.csv (`seal::check_series`).
pub fn read_series(dir: &Path) -> Result<Series> {
    Ok(Series::from_rows(&read_series_rows(dir)?))
}

/// The series of the run directory `dir` row by row, checked as `read_series` checks it.
pub fn read_series_rows(dir: &Path) -> Result<Vec<Row>> {
    let path = dir.join(super::SERIES_FILE);
    let bytes = std::fs::read(&path).with_context(|| format!("opening {}", path.display()))?;
    super::seal::check_series(dir, &bytes)?;
    read_rows(&bytes[..]).with_context(|| format!("reading {}", path.display()))
}

impl Series {
    /// The normal-force pdf of row `k` (`Row::pdf`).
    pub fn pdf_at(&self, k: usize) -> [f64; micro::PDF_BINS] {
        macro_rules! bins {
            ($($f:ident),+) => { [$(self.$f[k]),+] };
        }
        bins!(
            fn_pdf_00, fn_pdf_01, fn_pdf_02, fn_pdf_03, fn_pdf_04, fn_pdf_05, fn_pdf_06, fn_pdf_07,
            fn_pdf_08, fn_pdf_09, fn_pdf_10, fn_pdf_11, fn_pdf_12, fn_pdf_13, fn_pdf_14, fn_pdf_15,
            fn_pdf_16, fn_pdf_17, fn_pdf_18, fn_pdf_19
        )
    }

    /// The pdf columns, bin by bin (to fill a synthetic series).
    pub fn pdf_columns_mut(&mut self) -> [&mut Vec<f64>; micro::PDF_BINS] {
        macro_rules! bins {
            ($($f:ident),+) => { [$(&mut self.$f),+] };
        }
        bins!(
            fn_pdf_00, fn_pdf_01, fn_pdf_02, fn_pdf_03, fn_pdf_04, fn_pdf_05, fn_pdf_06, fn_pdf_07,
            fn_pdf_08, fn_pdf_09, fn_pdf_10, fn_pdf_11, fn_pdf_12, fn_pdf_13, fn_pdf_14, fn_pdf_15,
            fn_pdf_16, fn_pdf_17, fn_pdf_18, fn_pdf_19
        )
    }

    pub fn from_rows(rows: &[Row]) -> Series {
        let mut s = Series::default();
        rows.iter().for_each(|r| s.push(r));
        s
    }

    pub fn len(&self) -> usize {
        self.eps1.len()
    }

    pub fn is_empty(&self) -> bool {
        self.eps1.is_empty()
    }
}

/// series.csv written as the run goes: the header at open, then every row with one `write` and a
/// flush, so a killed run leaves complete rows only (a single small write to a regular file is
/// never cut short by a signal).
pub struct SeriesWriter {
    file: std::fs::File,
    path: std::path::PathBuf,
    /// Bytes of whole rows (and the header) written.
    len: u64,
    header_done: bool,
    pub rows: usize,
}

impl SeriesWriter {
    pub fn create(path: &Path) -> Result<Self> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        Ok(SeriesWriter {
            file,
            path: path.to_path_buf(),
            len: 0,
            header_done: false,
            rows: 0,
        })
    }

    pub fn row(&mut self, row: &Row) -> Result<()> {
        use std::io::Write;
        let mut w = csv::WriterBuilder::new()
            .has_headers(!self.header_done)
            .from_writer(Vec::new());
        w.serialize(row)?;
        let bytes = w.into_inner()?;
        let whole = self.len;
        let written = self.file.write_all(&bytes).and_then(|_| self.file.flush());
        if let Err(e) = written {
            // A full disk can take part of a row: cut the file back to its last whole row.
            self.file.set_len(whole).ok();
            return Err(e)
                .with_context(|| format!("cannot write a row to {}", self.path.display()));
        }
        self.len += bytes.len() as u64;
        self.header_done = true;
        self.rows += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(k: u64) -> Row {
        let f = k as f64;
        Row {
            step: k,
            time: f * 1e-6,
            eps1: f * 1e-3,
            eps2: -f * 0.4e-3,
            eps3: -f * 0.5e-3,
            epsv: 0.1 + 0.2,
            s1: 1e5 + f,
            s2: 1e5 / 3.0,
            s3: 1e5,
            ratio: 1.0 + f,
            b: f64::NAN,
            di: f64::NAN,
            void_ratio: 0.57,
            cn: 5.9,
            n_contacts: 3000 + k,
            sliding_fraction: 0.1,
            h11: 0.34,
            h22: 0.33,
            h33: 0.33,
            hs11: 0.2,
            hs22: 0.15,
            hs33: 0.15,
            hw11: 0.18,
            hw22: 0.18,
            hw33: 0.18,
            kinetic_energy: 1e-9,
            unbalanced: f64::INFINITY,
            ..Row::unmeasured()
        }
    }

    fn same(a: &Row, b: &Row) -> bool {
        series_csv(std::slice::from_ref(a)).unwrap() == series_csv(std::slice::from_ref(b)).unwrap()
    }

    #[test]
    fn rows_read_back_bit_for_bit_nan_included() {
        let rows: Vec<Row> = (0..3).map(row).collect();
        let back = read_rows(&series_csv(&rows).unwrap()[..]).unwrap();
        assert_eq!(back.len(), 3);
        for (a, b) in rows.iter().zip(&back) {
            assert!(same(a, b), "{a:?} != {b:?}");
            assert_eq!(a.epsv.to_bits(), b.epsv.to_bits());
        }
    }

    #[test]
    fn the_header_is_the_column_list() {
        let text = String::from_utf8(series_csv(&[row(0)]).unwrap()).unwrap();
        assert_eq!(text.lines().next().unwrap(), Row::COLUMNS.join(","));
    }

    #[test]
    fn the_columns_are_the_series_by_name_in_file_order() {
        let s = Series::from_rows(&[row(3), row(4)]);
        let cols = s.columns();
        let names: Vec<&str> = cols.iter().map(|c| c.0).collect();
        assert_eq!(names, Row::COLUMNS);
        assert!(cols.contains(&("step", Column::Count(&[3, 4]))));
        assert!(cols.contains(&("eps1", Column::Real(&s.eps1))));
        assert!(cols.contains(&("n_contacts", Column::Count(&s.n_contacts))));
    }

    #[test]
    fn columns_by_name_empty_cells_as_nan_extra_columns_ignored() {
        let mut cols: Vec<&str> = Row::COLUMNS.to_vec();
        cols.reverse();
        cols.push("extra");
        let values: Vec<String> = cols
            .iter()
            .map(|c| match *c {
                "b" => String::new(),
                "eps1" => "0.01".into(),
                _ => "1".into(),
            })
            .collect();
        let text = format!("{}\n{}\n", cols.join(","), values.join(","));
        let rows = read_rows(text.as_bytes()).unwrap();
        assert!(rows[0].b.is_nan());
        assert_eq!(rows[0].eps1, 0.01);
        assert_eq!(rows[0].n_contacts, 1);
    }

    #[test]
    fn a_series_of_the_paper_columns_reads_with_nan_micromechanics_and_cuts_back_to_itself() {
        let rows: Vec<Row> = (0..3).map(row).collect();
        let full = String::from_utf8(series_csv(&rows).unwrap()).unwrap();
        let paper = paper_columns_csv(&full);
        assert_eq!(paper.lines().next().unwrap(), Row::PAPER_COLUMNS.join(","));
        assert_eq!(Row::PAPER_COLUMNS.last(), Some(&"unbalanced"));
        let back = read_rows(paper.as_bytes()).unwrap();
        assert!(back[2].a_c.is_nan() && back[2].fn_tail.is_nan() && back[2].pdf()[19].is_nan());
        assert_eq!(back[2].ratio, rows[2].ratio);
        assert_eq!(paper_columns_csv(&paper), paper);
    }

    #[test]
    fn a_micromechanical_reading_fills_its_columns_and_the_residual_against_the_row() {
        let mut m = crate::measure::micro::Micro {
            a_c: 0.1,
            a_n: 0.2,
            a_t: 0.1,
            p: 1e5,
            q: 5e4,
            qp_strong: 1.0,
            qp_weak: 0.05,
            weak_share: 0.03,
            strong_fraction: 0.4,
            cn_mech: 5.0,
            rattler_fraction: 0.05,
            fn_pdf: [0.0; micro::PDF_BINS],
            fn_tail: 0.001,
        };
        m.fn_pdf[3] = 0.9;
        // σ 300/100/100 kPa: q/p = 200/166.7 = 1.2; (2/5)(0.1 + 0.2 + 0.15) = 0.18.
        let r = Row {
            s1: 3e5,
            s2: 1e5,
            s3: 1e5,
            ..row(1)
        }
        .with_micro(&m);
        assert!((r.sff_qp - 0.18).abs() < 1e-15 && (r.sff_residual - (0.18 - 1.2)).abs() < 1e-12);
        assert_eq!((r.fn_pdf_03, r.pdf()[3], r.pdf()[4]), (0.9, 0.9, 0.0));
        assert_eq!((r.weak_share, r.cn_mech, r.fn_tail), (0.03, 5.0, 0.001));
    }

    #[test]
    fn a_missing_column_is_an_error() {
        assert!(read_rows("eps1,ratio\n0,1\n".as_bytes()).is_err());
    }

    #[test]
    fn series_holds_the_rows_as_columns() {
        let rows: Vec<Row> = (0..4).map(row).collect();
        let s = Series::from_rows(&rows);
        assert_eq!(s.len(), 4);
        assert_eq!(s.step, vec![0, 1, 2, 3]);
        assert_eq!(s.ratio[2], rows[2].ratio);
    }

    #[test]
    fn dilatancy_is_a_centred_difference_inside_the_rows() {
        let mut rows: Vec<Row> = (0..5).map(row).collect();
        for (k, r) in rows.iter_mut().enumerate() {
            r.epsv = -0.5 * r.eps1 + k as f64 * 1e-9;
        }
        assert!(dilatancy_at(&rows, 0, 1).is_nan());
        assert!(dilatancy_at(&rows, 4, 1).is_nan());
        assert!(dilatancy_at(&rows, 2, 0).is_nan());
        assert!((dilatancy_at(&rows, 2, 1) - 0.5).abs() < 1e-5);
    }
}
