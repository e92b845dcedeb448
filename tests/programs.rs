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
    let run = |sink| {
        ShearRun::new(
            &cfg,
            ShearStart::Fresh(&sample.state),
            StressPath::Ctc,
            ShearOutputs::rows(sink, None),
        )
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
    assert!(csv(&pieces.rows) == csv(&one.rows), "the rows differ");
    assert!(csv(&pieces_sunk) == csv(&one_sunk), "the series differ");
    // What `advance` returned: every row after the first, in order, as taken.
    assert!(csv(&taken) == csv(&without_di(&one.rows[1..])));
    assert_eq!(pieces.summary.steps, one.summary.steps);
    assert_eq!(pieces.summary.peak_ratio, one.summary.peak_ratio);
}

/// The run of the committed program `configs/programs/NAME.toml` (as the docs run it), with
/// `sets`, on `state`.
fn program_run(state: &triax::engine::State, name: &str, sets: &[&str]) -> protocol::ShearResult {
    let file = Path::new(common::cli::ROOT).join(format!("configs/programs/{name}.toml"));
    let program = std::fs::read_to_string(&file).unwrap();
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let cfg = Config::from_toml(&program, &sets).unwrap();
    let start = ShearStart::Fresh(state);
    common::shear_one(
        &cfg,
        &EngineSpec::cpu(2),
        start,
        StressPath::Custom,
        common::no_outputs(),
    )
    .unwrap()
}

/// Signed q along x1 (`program::Quantity::Q`) of a row.
fn q(r: &Row) -> f64 {
    Quantity::Q.at(r, &records::StageMark::default())
}

/// A key scalar of the golden CTC of the committed sample to 2 % (tests/data/golden/ctc.json).
fn golden_ctc(name: &str) -> f64 {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/golden/ctc.json");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v["scalars"][name]
        .as_f64()
        .unwrap_or_else(|| panic!("{name} not in {path}"))
}

#[test]
fn k0_compression_holds_both_lateral_strains_exactly_zero_and_gives_its_k0() {
    let r = program_run(&sample1000().state, "k0", &[]);
    assert!(r.rows.iter().all(|r| r.eps2 == 0.0 && r.eps3 == 0.0));
    let st = &r.summary.stages[0];
    assert_eq!(st.stopped, "until met");
    assert!(st.end.eps1 >= 0.02 && st.end.eps1 < 0.02 + 0.0002 + 1e-12);
    let k0 = st.k0.expect("a K0 stage reports K0");
    // Measured on three samples (seeds 1–3 of the paper's config at 1000 spheres): 0.3258,
    // 0.3250, 0.3303 (scatter 0.0028); the committed sample is seed 1. Bound: 5× the scatter.
    assert!((k0 - 0.3258).abs() < 5.0 * 0.0028, "K0 = {k0}");
    // Jaky's 1 − sin φ of the same sample's CTC peak (σ1/σ3 = 2.974, φ = 29.8°): 0.503. This
    // dense sample under K0 loading to 2 % (σ1 ≈ 4 MPa) stays well below it.
    let ratio = golden_ctc("peak_ratio");
    let jaky = 1.0 - (ratio - 1.0) / (ratio + 1.0);
    assert!((jaky - 0.503).abs() < 0.002, "Jaky {jaky}");
    assert!(k0 < jaky - 0.1, "K0 {k0} vs Jaky {jaky}");
}

#[test]
fn unloading_stops_within_one_output_interval_of_q_zero_and_reloading_rejoins_the_ctc() {
    let r = program_run(&sample1000().state, "unload-reload", &[]);
    let st = &r.summary.stages;
    assert_eq!(st.len(), 3);
    assert!(st.iter().all(|s| s.stopped == "until met"), "{st:?}");
    let unload: Vec<&Row> = r.rows.iter().filter(|r| r.stage == 2).collect();
    let (last, before) = (unload[unload.len() - 1], unload[unload.len() - 2]);
    // It stops at the first row at or below q = 0: less than one row's change of q past it.
    assert!(q(last) <= 0.0 && q(before) > 0.0);
    assert!(-q(last) < q(before) - q(last));
    // The reported modulus against a least-squares fit of q(ε1) over the unloading rows.
    let start = r.rows.iter().rposition(|r| r.stage == 1).unwrap();
    let branch: Vec<&Row> = std::iter::once(&r.rows[start]).chain(unload).collect();
    let fit = slope(&branch);
    let reported = st[1].secant_modulus;
    assert!(
        (reported / fit - 1.0).abs() < 0.10,
        "modulus {reported:.4e} Pa vs fit {fit:.4e} Pa"
    );
    // Reloaded to ε1 = 1 %, the ratio is the primary CTC's there (golden: the same sample).
    let primary = golden_ctc("ratio_at_1pct");
    let end = r.rows.last().unwrap();
    assert!(
        (end.ratio / primary - 1.0).abs() < 0.03,
        "σ1/σ3 at 1 %: reloaded {} vs primary {primary}",
        end.ratio
    );
}

/// The least-squares slope of q against ε1 over `rows` (Pa).
fn slope(rows: &[&Row]) -> f64 {
    let n = rows.len() as f64;
    let (mx, my) = (
        rows.iter().map(|r| r.eps1).sum::<f64>() / n,
        rows.iter().map(|r| q(r)).sum::<f64>() / n,
    );
    let sxy: f64 = rows.iter().map(|r| (r.eps1 - mx) * (q(r) - my)).sum();
    let sxx: f64 = rows.iter().map(|r| (r.eps1 - mx).powi(2)).sum();
    sxy / sxx
}

/// A loose 1000-sphere sample: jammed with friction 0.3 (e0 ≈ 0.70).
fn loose() -> triax::engine::State {
    let sets: Vec<String> = ["sample.particles=1000", "prepare.friction=0.3"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let cfg = Config::from_toml("", &sets).unwrap();
    let grid = triax::sample::generate(&cfg);
    common::prepare_fresh(&cfg, &EngineSpec::cpu(2), &grid)
        .unwrap()
        .0
}

/// p at the last row of each stage.
fn p_at_stage_ends(r: &protocol::ShearResult) -> Vec<f64> {
    r.summary.stages.iter().map(|s| s.end.p).collect()
}

#[test]
fn cyclic_loading_of_a_loose_sample_loses_p_at_constant_volume_and_compacts_drained() {
    let state = loose();
    let cv = program_run(&state, "cyclic", &["program.cycles=4"]);
    let p = p_at_stage_ends(&cv);
    // Stage 1 loads to +0.3 p0, then each cycle unloads to −0.3 p0 and reloads: the ends of the
    // compression stages (1, 3, 5, …) one per cycle.
    let peaks: Vec<f64> = p.iter().step_by(2).copied().collect();
    assert_eq!(peaks.len(), 5, "{p:?}");
    let lost: Vec<f64> = peaks.windows(2).map(|w| 1.0 - w[1] / w[0]).collect();
    eprintln!("p at +q: {peaks:?}; fraction lost per cycle {lost:?}");
    assert!(
        lost.iter().all(|&f| f > 0.0),
        "p falls cycle by cycle: {peaks:?}"
    );
    assert!(cv.rows.iter().all(|r| r.epsv.abs() < 1e-8));
    let drained = program_run(
        &state,
        "cyclic",
        &["program.cycles=4", "program.drained=true"],
    );
    let ev: Vec<f64> = drained
        .summary
        .stages
        .iter()
        .step_by(2)
        .map(|s| s.end.epsv)
        .collect();
    eprintln!("εv at +q: {ev:?}");
    assert!(ev.windows(2).all(|w| w[1] > w[0]), "εv accumulates: {ev:?}");
}

#[test]
fn an_isotropic_loop_turns_at_its_mean_stresses_with_the_three_strains_alike() {
    // Between 150 and 80 kPa, each side of the sample's 100 kPa.
    let sets = ["program.p_max=150e3", "program.p_min=80e3"];
    let r = program_run(&sample1000().state, "isotropic-loop", &sets);
    let st = &r.summary.stages;
    assert_eq!(st.len(), 2);
    assert!(st[0].end.p >= 150e3 && st[1].end.p <= 80e3, "{st:?}");
    // Driven alike, each relative to its own length at the start (to the rounding of the cell).
    let alike = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(r
        .rows
        .iter()
        .all(|r| alike(r.eps1, r.eps2) && alike(r.eps2, r.eps3)));
    // Unloaded below its start: it swells (εv of the end below that at the turn).
    assert!(st[1].end.epsv < st[0].end.epsv);
}

#[test]
fn eight_strain_probes_from_one_state_give_the_response_envelope() {
    let r = program_run(&sample1000().state, "probes", &[]);
    assert!(r.summary.stages[0].end.q / r.summary.stages[0].end.p >= 0.5);
    let p = &r.summary.probes;
    assert_eq!(p.len(), 8);
    for (k, probe) in p.iter().enumerate() {
        let theta = (45.0 * k as f64).to_radians();
        // Each probe's strain is the direction asked for (within a row's rounding of 1e-4).
        let (e1, e3) = (1e-4 * theta.cos(), 1e-4 * theta.sin() / 2f64.sqrt());
        assert!(
            (probe.deps1 - e1).abs() < 1e-9 && (probe.deps3 - e3).abs() < 1e-9,
            "{probe:?}"
        );
    }
    // Axial compression loads σ1, axial extension unloads it; compressing every axis (225° is
    // extension: ε1 and ε3 < 0) loosens both stresses, 45° tightens both.
    assert!(p[0].dsig1 > 0.0 && p[4].dsig1 < 0.0);
    assert!(p[1].dsig1 > 0.0 && p[1].dsig3 > 0.0);
    assert!(p[5].dsig1 < 0.0 && p[5].dsig3 < 0.0);
    // Incrementally non-linear: unloading is stiffer than loading along x1.
    assert!(-p[4].dsig1 > p[0].dsig1, "{p:?}");
}

/// The rows of a session of `cfg` from `start`, checkpointing to `ckpt`: from a fresh start
/// CTC for 1 000 steps then CTE (its driver's `set_path`, as the Python `Experiment`'s); to
/// step 24 000 in all.
fn ctc_then_cte(cfg: &Config, start: ShearStart, ckpt: &Path) -> Vec<Row> {
    let spec = EngineSpec::cpu(1);
    let fresh = matches!(start, ShearStart::Fresh(_));
    let mut sink = |_: &Row| Ok(());
    let run = ShearRun::new(
        cfg,
        start,
        StressPath::Ctc,
        ShearOutputs::rows(&mut sink, Some(ckpt)),
    );
    let mut s = Session::open(&spec, vec![run], &quiet).unwrap();
    s.set_end(u64::MAX);
    let steps = |value| Until::Reach {
        quantity: Quantity::Steps,
        bound: Bound::Above,
        value,
    };
    if fresh {
        s.advance(&steps(1000.0)).unwrap();
        let sh = &cfg.shear;
        let cte = StressPath::Cte.definition(sh.path, sh.b).unwrap();
        s.set_path(protocol::paths::Loading::of(sh, cte), 2);
    }
    assert_eq!(s.stage(0).start_step, 1000);
    s.advance(&steps(23_000.0)).unwrap();
    s.finish(&quiet).unwrap().remove(0).rows
}

#[test]
fn a_session_whose_path_changed_resumes_along_its_new_path() {
    let cfg = Config::from_toml(
        "[run]\ncheckpoint_minutes = 0.0\n[shear]\noutput_interval = 0.0002\n",
        &[],
    )
    .unwrap();
    let sample = sample1000();
    let dir = common::cli::TempDir::new("programs-set-path");
    let ckpt = dir.join("shear.checkpoint");
    let whole = ctc_then_cte(&cfg, ShearStart::Fresh(&sample.state), &ckpt);
    // Its checkpoint at the restart boundary, step 20 000, in the CTE leg.
    let c = triax::checkpoint::load(&ckpt, "shear", &cfg).unwrap();
    let p: records::ShearProgress = serde_json::from_str(&c.progress).unwrap();
    assert_eq!((p.step, p.mark.stage), (20_000, 2));
    assert!(p.loading.is_some(), "the checkpoint names no leg");
    let resumed = ctc_then_cte(&cfg, ShearStart::Resume(Box::new((c.state, p))), &ckpt);
    assert_eq!(csv(&resumed), csv(&whole));
    // x1 extended after step 1 000: ε1 falls.
    let last = whole.last().unwrap();
    let at = whole.iter().find(|r| r.step == 1000).unwrap();
    assert!(last.eps1 < at.eps1, "{} !< {}", last.eps1, at.eps1);
}
