//! What a run streams and checkpoints: rows as the series, progress round trips bit for bit.

use super::*;

#[test]
fn streamed_rows_are_the_series_and_the_file_is_the_same_csv() {
    let (state, _) = prepared();
    let cfg = Config::from_toml("", &["shear.max_axial_strain=0.003".into()]).unwrap();
    let dir = TempDir::new("protocol-stream");
    let file = dir.join("series.csv");
    let mut w = triax::records::SeriesWriter::create(&file).unwrap();
    let mut streamed = Vec::new();
    let r = common::shear_one(
        &cfg,
        &EngineSpec::cpu(2),
        protocol::ShearStart::Fresh(state),
        StressPath::Ctc,
        protocol::ShearOutputs {
            sink: &mut |row| {
                streamed.push(row.clone());
                w.row(row)
            },
            snapshots: None,
            checkpoint: None,
        },
    )
    .unwrap();
    // Same rows, and the same dilatancy index as the centred difference over the whole series.
    let same = |a: &[Row], b: &[Row]| {
        a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|(x, y)| x.step == y.step && x.s1 == y.s1 && x.di.to_bits() == y.di.to_bits())
    };
    assert!(same(&streamed, &r.rows));
    let mut whole = r.rows.clone();
    let half = (cfg.shear.di_half_window / cfg.shear.output_interval).round() as usize;
    for (k, row) in whole.iter_mut().enumerate() {
        row.di = triax::records::dilatancy_at(&r.rows, k, half);
    }
    assert!(same(&whole, &r.rows));
    assert!(r.rows.iter().filter(|x| x.di.is_finite()).count() > 0);
    assert_eq!(
        std::fs::read(&file).unwrap(),
        triax::records::series_csv(&r.rows).unwrap()
    );
}

/// The prepared 300-sphere state on one CPU thread, body damping `damping` (–), moved `steps`
/// steps at the length rates `rate` (–/step): a run's engine in mid-run, and its config.
fn moved(damping: f64, steps: u32, rate: [f64; 3]) -> (Config, Box<dyn triax::engine::Engine>) {
    let cfg = small_config(300);
    let mut engine = EngineSpec::cpu(1)
        .create(&prepared().0, protocol::physics(&cfg, damping))
        .unwrap();
    engine.advance(steps, rate).unwrap();
    (cfg, engine)
}

#[test]
fn checkpoint_progress_round_trips_bit_for_bit_and_stages_follow_the_method() {
    use triax::protocol::stage_list;
    use triax::records::PrepareProgress;
    let (cfg, mut engine) = moved(0.0, 50, [1e-3, -2e-3, 0.0]);
    let p = PrepareProgress {
        steps: 123_456,
        quench_steps: 2_900,
        stage: 1,
        holding: true,
        polish_from: Some(120_000),
        sums: engine.sums().unwrap(),
        cell: engine.cell(),
        wall_seconds: 0.1 + 0.2,
        holds_failed: 2,
        quenching: false,
    };
    let back: PrepareProgress = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
    assert_eq!(
        back, p,
        "a resumed run must decide on exactly the same numbers"
    );
    assert_eq!(
        back.cell.length.map(f64::to_bits),
        p.cell.length.map(f64::to_bits)
    );
    // FIRE: a relaxation at the quench's cell, a rest at the overshoot if any, then at the
    // pressure; damped: the paper's stages, only the last at rest.
    let stages = |c: &triax::config::Config| -> Vec<(f64, bool, bool)> {
        stage_list(c)
            .iter()
            .map(|s| (s.fraction, s.at_rest, s.fixed_cell))
            .collect()
    };
    let mut over = cfg.clone();
    over.prepare.overshoot = 10.0;
    assert_eq!(
        stages(&over),
        vec![(1.0, true, true), (10.0, true, false), (1.0, true, false)]
    );
    let mut damped = cfg.clone();
    damped.prepare.method = triax::config::PrepareMethod::Damped;
    assert_eq!(
        stages(&damped),
        vec![
            (0.25, false, false),
            (0.5, false, false),
            (1.0, true, false)
        ]
    );
    let mut none = cfg.clone();
    none.prepare.overshoot = 1.0;
    assert_eq!(stages(&none), vec![(1.0, true, true), (1.0, true, false)]);
}

#[test]
fn shear_progress_keeps_its_rows_bit_for_bit() {
    // A resumed shear rebuilds series.csv and its dilatancy windows from these rows: NaN (the
    // dilatancy index of the first and last rows) and every last bit must survive.
    let (_, mut engine) = moved(0.5, 30, [-1e-3, 2e-4, 3e-4]);
    let (state, _) = prepared();
    let reference = triax::measure::Reference {
        length0: state.cell.length,
        solid_volume: state.solid_volume(),
        particles: state.len(),
    };
    let mut rows = vec![Row::new(
        &reference,
        30,
        3e-5,
        &engine.sums().unwrap(),
        &engine.cell(),
    )];
    rows[0].di = f64::NAN;
    let mut second = rows[0].clone();
    second.di = 0.1 + 0.2;
    rows.push(second);
    let p = records::ShearProgress {
        path: StressPath::Psc,
        step: 30,
        length0: state.cell.length,
        solid_volume: state.solid_volume(),
        e0: 0.55,
        cn0: 6.0,
        rate: [1.0 / 3.0; 3],
        integral: [1e-9, -2e-9, 0.0],
        rows_csv: String::from_utf8(triax::records::series_csv(&rows).unwrap()).unwrap(),
        emitted: 1,
        dev_sum: 0.1,
        dev_max: 0.2,
        dev_count: 3,
        offdiag: 1e-3,
        wall_seconds: 1.5,
        held: triax::records::HeldSums {
            b_error_sum: 0.1 + 0.2,
            b_count: 7,
            ..Default::default()
        },
        // A program's stage under way, its peak not yet seen (NaN, written as null).
        mark: triax::records::StageMark::begin(3, 20),
        loading: None,
    };
    let back: records::ShearProgress =
        serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
    let got = back.rows().unwrap();
    assert_eq!(got.len(), 2);
    assert!(got[0].di.is_nan());
    assert_eq!(got[1].di.to_bits(), (0.1f64 + 0.2).to_bits());
    assert_eq!(got[1].s1.to_bits(), rows[1].s1.to_bits());
    assert_eq!(back.rate.map(f64::to_bits), p.rate.map(f64::to_bits));
    assert_eq!(back.path, StressPath::Psc);
    assert_eq!(back.held, p.held);
    assert_eq!((back.mark.stage, back.mark.start_step), (3, 20));
    assert!(back.mark.peak.is_nan());
}
