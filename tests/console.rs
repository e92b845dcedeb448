//! The console without a terminal (a pipe, a Slurm log): plain progress lines for every phase,
//! and no developer lines unless `--verbose`.

mod common;

use common::assert_holds;

/// stderr of `triax ARGS` on the CPU (piped, so not a terminal); the run must succeed.
fn stderr_of(args: &[String]) -> String {
    common::cli::run(args).expect_ok().stderr.clone()
}

fn args(a: &[&str]) -> Vec<String> {
    common::cli::strings(a)
}

/// A 0.2 % CTC of the committed sample into `out`, with `extra` flags.
fn short_ctc(out: &std::path::Path, extra: &[&str]) -> Vec<String> {
    let mut flags = vec!["--set", "shear.max_axial_strain=0.002"];
    flags.extend(extra);
    common::cli::ctc_of_sample1000(out, &flags)
}

/// The percentages of the plain progress lines of `phase` ("[triax] PHASE: N % (...)").
fn percents(err: &str, phase: &str) -> Vec<u32> {
    let head = format!("[triax] {phase}: ");
    err.lines()
        .filter_map(|l| l.strip_prefix(&head))
        .filter_map(|l| l.split_once(" %"))
        .map(|(n, _)| n.parse().unwrap())
        .collect()
}

#[test]
fn a_piped_shear_writes_a_line_every_five_percent_with_strain_and_ratio() {
    let d = common::cli::TempDir::new("console-shear");
    let err = stderr_of(&short_ctc(&d.join("run"), &[]));
    let seen = percents(&err, "shear ctc");
    // Every 5 % once (a line every 60 s besides may repeat one on a slow machine).
    let mut slots = seen.clone();
    slots.dedup();
    assert_eq!(slots, (1..=20).map(|k| 5 * k).collect::<Vec<_>>(), "{err}");
    for l in err
        .lines()
        .filter(|l| l.starts_with("[triax] shear ctc: ") && l.contains(" %"))
    {
        assert!(l.contains("(ε1 ") && l.contains("σ1/σ3 "), "{l}");
        // No estimate until the phase has told one (the old bar started at "0% eta 0s").
        assert!(!l.contains("eta 0s"), "{l}");
    }
    let at_half = err
        .lines()
        .find(|l| l.starts_with("[triax] shear ctc: 50 %"))
        .unwrap();
    assert!(at_half.contains("ε1 0.10 %"), "{at_half}");
    assert!(
        !err.contains("step split"),
        "profiling without --verbose:\n{err}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn verbose_adds_the_step_split() {
    let d = common::cli::TempDir::new("console-verbose");
    let err = stderr_of(&short_ctc(&d.join("run"), &["--verbose"]));
    // "force pass", or "force and particle pass (one, fused)" on several threads.
    assert!(err.contains("step split: force "), "{err}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_piped_preparation_tells_each_stage_with_its_pressure_and_unbalance() {
    let d = common::cli::TempDir::new("console-prepare");
    let out = d.join("s.bin");
    let mut a = args(&[
        "prepare",
        concat!(env!("CARGO_MANIFEST_DIR"), "/configs/paper.toml"),
        "--backend",
        "cpu",
        "--set",
        "sample.particles=1000",
        "--out",
    ]);
    a.push(out.to_string_lossy().into_owned());
    let err = stderr_of(&a);
    // The quench and the hold have a known length: lines rising to 100 % (the quench from 0 %,
    // where it starts; the hold's first tick is after its first 10 000 steps).
    for phase in ["prepare quench", "prepare hold"] {
        let p = percents(&err, phase);
        assert!(p.windows(2).all(|w| w[0] <= w[1]), "{phase}: {p:?}");
        assert_eq!(p.last(), Some(&100), "{phase}:\n{err}");
    }
    assert_eq!(percents(&err, "prepare quench").first(), Some(&0), "{err}");
    // Each stage: a line as it starts, with its pressure and unbalanced ratio.
    let stages: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("[triax] prepare stage "))
        .collect();
    assert!(
        stages
            .iter()
            .any(|l| l.contains("stage 1/2 (FIRE at the quench's cell)")),
        "{err}"
    );
    assert!(
        stages
            .iter()
            .any(|l| l.contains("stage 2/2 (FIRE to rest at 100 kPa)")),
        "{err}"
    );
    for l in &stages {
        assert_holds(l, &[": step ", "p ", "unbalanced "]);
    }
    assert!(!err.contains("step split"), "{err}");
    std::fs::remove_dir_all(&d).unwrap();
}
