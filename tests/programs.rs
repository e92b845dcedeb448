//! Loading programs and the shear session they stand on: the session advanced in pieces is the
//! one-shot shear byte for byte; programs of stages run, stop where they say and resume.

use std::path::Path;
use triax::config::Config;
use triax::engine::EngineSpec;
use triax::protocol::program::{Bound, Quantity, Until};
use triax::protocol::{self, Session, ShearOutputs, ShearRun, ShearStart};
use triax::records::{self, Row, StressPath};

mod common;

use common::cli::SAMPLE1000;

fn quiet(_: &str) {}

fn sample1000() -> triax::sample::SampleFile {
    triax::sample::load(Path::new(SAMPLE1000)).unwrap()
}

/// As CSV text: rows hold NaN (the dilatancy index at the ends), which never equals itself.
fn csv(rows: &[Row]) -> String {
    String::from_utf8(records::series_csv(rows).unwrap()).unwrap()
}

fn without_di(rows: &[Row]) -> Vec<Row> {
    rows.iter()
        .map(|r| Row {
            di: f64::NAN,
            ..r.clone()
        })
        .collect()
}

#[test]
fn a_ctc_advanced_in_ten_pieces_is_the_one_shot_ctc_byte_for_byte() {
    // 22 500 steps: the pieces cross the restart boundary at 20 000.
    let strain = 0.0045;
    let cfg = Config::from_toml("", &[format!("shear.max_axial_strain={strain}")]).unwrap();
    let sample = sample1000();
    let spec = EngineSpec::cpu(1);
    let run = |sink| ShearRun {
        cfg: &cfg,
        start: ShearStart::Fresh(&sample.state),
        path: StressPath::Ctc,
        progress: &|_| {},
        outputs: ShearOutputs {
            sink,
            snapshots: None,
            checkpoint: None,
        },
    };
    let (mut one_sunk, mut pieces_sunk) = (Vec::new(), Vec::new());
    let mut sink = |r: &Row| {
        one_sunk.push(r.clone());
        Ok(())
    };
    let one = protocol::shear(&spec, vec![run(&mut sink)], &quiet)
        .unwrap()
        .remove(0);
    let mut sink = |r: &Row| {
        pieces_sunk.push(r.clone());
        Ok(())
    };
    let mut session = Session::open(&spec, vec![run(&mut sink)], &quiet).unwrap();
    let mut taken = Vec::new();
    for k in 1..=10 {
        let at = strain * k as f64 / 10.0;
        let until = Until::Reach {
            quantity: Quantity::Eps1,
            bound: Bound::Above,
            value: at,
        };
        let rows = session.advance(&until).unwrap().remove(0);
        let last = rows.last().expect("every piece takes rows");
        if k < 10 {
            // The piece ends at the first row at or past its strain.
            assert!(last.eps1 >= at, "piece {k} ended at {}", last.eps1);
            assert!(rows[rows.len() - 2].eps1 < at || rows.len() == 1);
        }
        taken.extend(rows);
    }
    // The run's end (the last piece may stop a rounding short of it).
    taken.extend(session.advance(&Until::End).unwrap().remove(0));
    let pieces = session.finish(&quiet).unwrap().remove(0);
    drop(sink);
    assert!(csv(&pieces.rows) == csv(&one.rows), "the rows differ");
    assert!(csv(&pieces_sunk) == csv(&one_sunk), "the series differ");
    // What `advance` returned: every row after the first, in order, as taken.
    assert!(csv(&taken) == csv(&without_di(&one.rows[1..])));
    assert_eq!(pieces.summary.steps, one.summary.steps);
    assert_eq!(pieces.summary.peak_ratio, one.summary.peak_ratio);
}
