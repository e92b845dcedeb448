//! Shears batched into one engine: each run as it runs alone, stopping, refusing, writing,
//! resuming and failing on its own.

use super::*;

/// One run of `protocol::shear`: `cfg` along `path` from `state`, its streamed rows into `sink`.
fn batch_run<'a>(
    cfg: &'a Config,
    state: &'a State,
    path: StressPath,
    sink: &'a mut dyn FnMut(&Row) -> anyhow::Result<()>,
) -> protocol::ShearRun<'a> {
    protocol::ShearRun::new(
        cfg,
        protocol::ShearStart::Fresh(state),
        path,
        protocol::ShearOutputs::rows(sink, None),
    )
}

fn strain_config(strain: f64) -> Config {
    Config::from_toml("", &[format!("shear.max_axial_strain={strain}")]).unwrap()
}

/// series.csv of `path` to `strain` from the 300-sphere sample, the run alone (one per test binary).
fn alone(path: StressPath, strain: f64) -> (Vec<u8>, records::Summary) {
    type Run = ((StressPath, u64), (Vec<u8>, records::Summary));
    static RUNS: OnceLock<std::sync::Mutex<Vec<Run>>> = OnceLock::new();
    let runs = RUNS.get_or_init(Default::default);
    let key = (path, strain.to_bits());
    if let Some((_, r)) = runs.lock().unwrap().iter().find(|(k, _)| *k == key) {
        return r.clone();
    }
    let (state, _) = prepared();
    let r = shear(state, path, strain, 1);
    let out = (triax::records::series_csv(&r.rows).unwrap(), r.summary);
    runs.lock().unwrap().push((key, out.clone()));
    out
}

/// The series.csv that run directory `out` holds is the run alone of `path` to `strain`.
fn assert_dir_as_alone(out: &std::path::Path, path: StressPath, strain: f64) {
    assert!(
        std::fs::read(out.join("series.csv")).unwrap() == alone(path, strain).0,
        "{}: series.csv differs from the run alone",
        out.display()
    );
}

/// One series sink per run, each collecting its rows into its own vector.
fn row_sinks(rows: &mut [Vec<Row>]) -> Vec<impl FnMut(&Row) -> anyhow::Result<()> + '_> {
    rows.iter_mut()
        .map(|v| {
            move |row: &Row| {
                v.push(row.clone());
                Ok(())
            }
        })
        .collect()
}

/// The run directories of `targets` in one batch on one CPU thread (`run::shear_runs_to`), what
/// is already there taken as `resume` says.
fn shear_to_dirs(
    targets: &[triax::run::RunTarget],
    resume: triax::run::Resume,
) -> anyhow::Result<Vec<records::Summary>> {
    use triax::run::{self, Earlier};
    run::shear_runs_to(&EngineSpec::cpu(1), targets, None, Earlier::new(resume))
}

/// Shear the 300-sphere sample along each (path, strain) in one batch on the CPU (one engine per
/// system); each run's streamed series.csv text and result.
fn batched(runs: &[(StressPath, f64)]) -> Vec<(Vec<u8>, protocol::ShearResult)> {
    let (state, _) = prepared();
    let cfgs: Vec<Config> = runs.iter().map(|&(_, e)| strain_config(e)).collect();
    let mut streamed: Vec<Vec<Row>> = vec![Vec::new(); runs.len()];
    let mut sinks = row_sinks(&mut streamed);
    let batch = runs
        .iter()
        .zip(&cfgs)
        .zip(sinks.iter_mut())
        .map(|((&(path, _), cfg), sink)| batch_run(cfg, state, path, sink))
        .collect();
    let results = protocol::shear(&EngineSpec::cpu(1), batch, &quiet).unwrap();
    drop(sinks);
    streamed
        .iter()
        .map(|rows| triax::records::series_csv(rows).unwrap())
        .zip(results)
        .collect()
}

#[test]
fn ctc_and_psc_in_one_batch_are_each_the_run_alone() {
    // Past a restart boundary (every 20 000 steps), where the batch is reopened.
    let strain = 0.0045;
    let both = batched(&[(StressPath::Ctc, strain), (StressPath::Psc, strain)]);
    for ((csv, r), path) in both.iter().zip([StressPath::Ctc, StressPath::Psc]) {
        let (want, summary) = alone(path, strain);
        assert!(
            *csv == want,
            "{}: the batched series differs from the run alone",
            path.name()
        );
        assert_eq!(triax::records::series_csv(&r.rows).unwrap(), want);
        assert_eq!(r.summary.path, path);
        assert_eq!(r.summary.steps, summary.steps);
        assert_eq!(r.summary.steps, protocol::RESTART_EVERY + 2_500);
        assert_eq!(
            r.summary.servo_mean_dev_pa.to_bits(),
            summary.servo_mean_dev_pa.to_bits()
        );
        // One CPU engine per system.
        assert_eq!(r.summary.systems_in_engine, 1);
    }
}

#[test]
fn a_shorter_run_stops_at_its_end_and_the_longer_one_goes_on_as_alone() {
    let (short, long) = (0.002, 0.0045);
    let both = batched(&[(StressPath::Ctc, short), (StressPath::Psc, long)]);
    let cfg = strain_config(short);
    let short_steps = (short / cfg.shear.strain_per_step).round() as u64;
    let (csv, r) = &both[0];
    assert_eq!(r.rows.last().unwrap().step, short_steps);
    assert_eq!(r.summary.steps, short_steps);
    // Measured 5.2e-13 (rounding of 1e4 length increments): bar 4.8×.
    assert!((r.rows.last().unwrap().eps1 - short).abs() < 2.5e-12);
    assert!(
        *csv == alone(StressPath::Ctc, short).0,
        "the short run differs from alone"
    );
    let (csv, r) = &both[1];
    assert!(r.summary.steps > protocol::RESTART_EVERY);
    assert!(
        *csv == alone(StressPath::Psc, long).0,
        "the long run differs from alone"
    );
}

#[test]
fn a_stopped_system_reads_none_and_stays_while_the_others_go_on() {
    let (state, _) = prepared();
    let phys = protocol::physics(&small_config(300), 0.5);
    let spec = EngineSpec::cpu(1);
    let mut pipe = protocol::Pipeline::new(spec.create_batch(&[state, state], phys).unwrap(), 0);
    let mut alone = protocol::Pipeline::new(spec.create_batch(&[state], phys).unwrap(), 0);
    let rate = [-1e-3, 2e-4, 2e-4];
    let rates = [rate, [1e-3, 0.0, 0.0]];
    // Nothing comes back until two readbacks are in flight.
    assert!(pipe.push(10, &rates, Want::Servo).unwrap().is_none());
    assert!(protocol::one(alone.push(10, &[rate], Want::Servo).unwrap())
        .unwrap()
        .is_none());
    // Stopped after its first request: that reading still comes, the later ones are None.
    pipe.batch.set_active(1, false);
    let held = pipe.batch.cell(1);
    let r = pipe.push(10, &rates, Want::Full).unwrap().unwrap();
    assert_eq!(r.len(), 2);
    let (a, b) = (r[0].as_ref().unwrap(), r[1].as_ref().unwrap());
    assert_eq!((a.step, b.step), (10, 10));
    assert_eq!(b.cell, held);
    // Servo readings leave the strong/weak fabric NaN: compare the text, which is the bits.
    assert_eq!(
        format!("{:?}", a.sums),
        format!(
            "{:?}",
            protocol::one(alone.push(10, &[rate], Want::Full).unwrap())
                .unwrap()
                .unwrap()
                .sums
        )
    );
    let last = pipe.drain().unwrap().unwrap();
    assert!(last[1].is_none(), "a stopped system has no reading");
    let a = last[0].as_ref().unwrap();
    assert_eq!(a.step, 20);
    assert_eq!(
        format!("{:?}", a.sums),
        format!(
            "{:?}",
            protocol::one(alone.drain().unwrap()).unwrap().unwrap().sums
        )
    );
    assert!(pipe.pop().unwrap().is_none());
    assert_eq!(
        pipe.batch.cell(1),
        held,
        "a stopped system does not advance"
    );
    assert!(pipe.batch.cell(0) != held);
    // The one-system readers refuse a reading of several systems.
    pipe.push(10, &rates, Want::Servo).unwrap();
    assert!(pipe.pop().and_then(protocol::one).is_err());
}

#[test]
fn a_batch_refuses_runs_that_cannot_share_it() {
    let (state, _) = prepared();
    let cfg = strain_config(0.001);
    let mut other = cfg.clone();
    other.run.servo_interval += 1;
    let (mut s1, mut s2) = (|_: &Row| Ok(()), |_: &Row| Ok(()));
    let runs = vec![
        batch_run(&cfg, state, StressPath::Ctc, &mut s1),
        batch_run(&other, state, StressPath::Psc, &mut s2),
    ];
    let Err(e) = protocol::shear(&EngineSpec::cpu(1), runs, &quiet) else {
        panic!("runs of different servo intervals cannot share a batch");
    };
    assert_eq!(
        triax::error::class_of(&e),
        triax::error::Class::BadInput,
        "{e:#}"
    );
}

#[test]
fn a_batch_writes_each_run_directory_as_the_run_alone() {
    use triax::run::{self, Resume};
    let strain = 0.0045;
    let cfg = strain_config(strain);
    let sample = prepared_file(&cfg);
    let dir = TempDir::new("protocol-batch-dirs");
    let runs: Vec<_> = [StressPath::Ctc, StressPath::Psc]
        .iter()
        .map(|&p| (p, dir.join(p.name())))
        .collect();
    let targets: Vec<run::RunTarget> = runs
        .iter()
        .map(|(path, out)| run::RunTarget {
            cfg: &cfg,
            sample: &sample,
            path: *path,
            out: out.clone(),
        })
        .collect();
    let summaries = shear_to_dirs(&targets, Resume::No).unwrap();
    for ((path, out), s) in runs.iter().zip(&summaries) {
        assert_eq!(s.path, *path);
        assert_dir_as_alone(out, *path, strain);
        let Some(records::Outcome::Ok(written)) = records::read_outcome(out).unwrap() else {
            panic!("{}: no finished summary.json", path.name());
        };
        assert_eq!(written.systems_in_engine, 1);
        assert!(out.join("config.toml").exists());
        assert!(!run::shear_checkpoint(out).exists());
    }
    // Finished runs are kept.
    let kept = shear_to_dirs(&targets, Resume::IfAny).unwrap();
    assert_eq!(
        kept.iter().map(|s| s.wall_seconds).collect::<Vec<_>>(),
        summaries.iter().map(|s| s.wall_seconds).collect::<Vec<_>>()
    );
}

#[test]
fn a_summary_without_systems_in_engine_reads_as_one_system() {
    let s = serde_json::json!({
        "status": "ok", "path": "ctc", "backend": "cpu", "device": "", "threads": 1,
        "particles": 300, "steps": 10, "wall_seconds": 1.0, "particle_steps_per_second": 3e3,
        "e0": 0.55, "cn0": 6.0, "peak_ratio": 3.0, "eps1_at_peak": 0.02, "b_at_peak": null,
        "ratio_at_end": 2.5, "b_at_end": 0.0, "eps1_end": 0.1, "servo_mean_dev_pa": 50.0,
        "servo_max_dev_pa": 300.0, "max_offdiag_stress_ratio": 0.0, "servo_interval": 10,
        "bytes_per_particle": 100.0
    });
    let s: records::Summary = serde_json::from_value(s).unwrap();
    assert_eq!(s.systems_in_engine, 1);
}

#[test]
fn a_batch_resumes_from_its_runs_checkpoints_bit_for_bit() {
    // 22 500 steps: with checkpoint_minutes = 0 each run checkpoints at the boundary at 20 000.
    let (state, _) = prepared();
    let strain = 0.0045;
    let mut cfg = strain_config(strain);
    cfg.run.checkpoint_minutes = 0.0;
    let dir = TempDir::new("protocol-batch-resume");
    let paths = [StressPath::Ctc, StressPath::Psc];
    let ckpts: Vec<_> = paths
        .iter()
        .map(|p| dir.join(format!("{}.checkpoint", p.name())))
        .collect();
    let run = |path, start, ckpt, sink| {
        protocol::ShearRun::new(&cfg, start, path, protocol::ShearOutputs::rows(sink, ckpt))
    };
    let (mut s1, mut s2) = (|_: &Row| Ok(()), |_: &Row| Ok(()));
    let whole = protocol::shear(
        &EngineSpec::cpu(1),
        vec![
            run(
                paths[0],
                protocol::ShearStart::Fresh(state),
                Some(&ckpts[0]),
                &mut s1,
            ),
            run(
                paths[1],
                protocol::ShearStart::Fresh(state),
                Some(&ckpts[1]),
                &mut s2,
            ),
        ],
        &quiet,
    )
    .unwrap();
    let mut tails: Vec<Vec<Row>> = vec![Vec::new(); 2];
    let mut emitted = Vec::new();
    let mut starts = Vec::new();
    for c in &ckpts {
        let c = triax::checkpoint::load(c, "shear", &cfg).unwrap();
        let progress: records::ShearProgress = serde_json::from_str(&c.progress).unwrap();
        assert_eq!(progress.step, protocol::RESTART_EVERY);
        emitted.push(progress.emitted);
        starts.push(protocol::ShearStart::Resume(Box::new((c.state, progress))));
    }
    let mut sinks = row_sinks(&mut tails);
    let runs = paths
        .iter()
        .zip(starts)
        .zip(sinks.iter_mut())
        .map(|((&p, start), sink)| run(p, start, None, sink))
        .collect();
    let resumed = protocol::shear(&EngineSpec::cpu(1), runs, &quiet).unwrap();
    drop(sinks);
    // As CSV text: the rows hold NaN (the dilatancy index at the ends), which never equals itself.
    let csv = |rows: &[Row]| triax::records::series_csv(rows).unwrap();
    for k in 0..2 {
        let want = &whole[k].rows;
        assert!(
            csv(&resumed[k].rows) == csv(want),
            "{}: resumed rows differ",
            paths[k].name()
        );
        assert_eq!(emitted[k] + tails[k].len(), want.len());
        assert!(csv(&tails[k]) == csv(&want[emitted[k]..]));
        assert!(
            csv(want) == alone(paths[k], strain).0,
            "{}: the batch differs from the run alone",
            paths[k].name()
        );
    }
}

#[test]
fn a_run_that_blows_up_fails_alone_and_its_batch_mates_finish() {
    // One of two runs in a batch is driven so hard (0.1 % strain a step) that it blows up: the
    // batch stops, its runs are run again one by one, so the good one finishes (bit for bit as
    // alone) and only the bad one is failed, with the cause named.
    use triax::run::{Resume, RunTarget};
    let good = strain_config(0.0045);
    let sample = prepared_file(&good);
    // Past the rate the config accepts (the lateral servo follows at most 1e-5 a step), so set
    // by hand, as a caller that skipped validation would.
    let mut bad = Config::from_toml("", &["shear.max_axial_strain=0.3".to_string()]).unwrap();
    bad.shear.strain_per_step = 1e-3;
    let dir = TempDir::new("protocol-batch-blowup");
    let targets = [
        RunTarget {
            cfg: &good,
            sample: &sample,
            path: StressPath::Ctc,
            out: dir.join("good"),
        },
        RunTarget {
            cfg: &bad,
            sample: &sample,
            path: StressPath::Ctc,
            out: dir.join("bad"),
        },
    ];
    let err = shear_to_dirs(&targets, Resume::No).unwrap_err();
    assert!(format!("{err:#}").contains("blew up"), "{err:#}");
    assert_eq!(
        triax::error::class_of(&err).exit_code(),
        triax::error::Class::Physical.exit_code()
    );
    let status = |run: &str| records::read_status(&dir.join(run)).unwrap();
    assert_eq!(status("good"), Some(records::Status::Ok));
    assert_dir_as_alone(&dir.join("good"), StressPath::Ctc, 0.0045);
    assert_eq!(status("bad"), Some(records::Status::Failed));
}

#[test]
fn runs_whose_configs_differ_in_seed_and_preparation_share_a_batch() {
    // The seed and the [prepare] section made the sample; the shear does not read them, so runs
    // of a seed study share one batch (`protocol::batch_key`), each still the run alone.
    use triax::run::{Resume, RunTarget};
    let a = strain_config(0.0045);
    let mut b = a.clone();
    b.sample.seed += 1;
    b.prepare.pressure *= 2.0;
    assert_eq!(protocol::batch_key(&a), protocol::batch_key(&b));
    let mut c = a.clone();
    c.run.servo_interval *= 2;
    assert_ne!(protocol::batch_key(&a), protocol::batch_key(&c));
    let dir = TempDir::new("protocol-batch-seeds");
    let samples = [&a, &b].map(prepared_file);
    let targets = [(&a, &samples[0]), (&b, &samples[1])].map(|(cfg, sample)| RunTarget {
        cfg,
        sample,
        path: StressPath::Psc,
        out: dir.join(format!("seed{}", cfg.sample.seed)),
    });
    let summaries = shear_to_dirs(&targets, Resume::No).unwrap();
    assert_eq!(summaries.len(), 2);
    for t in &targets {
        assert_dir_as_alone(&t.out, StressPath::Psc, 0.0045);
    }
}
