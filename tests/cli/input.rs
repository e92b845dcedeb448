//! Bad input and the config: every refusal names its key, value or choices and writes nothing;
//! arbitrary bytes and values give errors, never panics; `triax config` documents every key.

use super::*;

#[test]
fn unknown_keys_are_rejected_by_name() {
    let d = tmp("key");
    let cfg = config(&d, "[material]\nstiffness = 1.0\n");
    let (ok, _, err) = triax(["prepare", &cfg, "--out", d.join("s.bin").to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("stiffness"), "{err}");
    let (ok, _, err) = triax(Args::new("paper").out(&d).sets(&["shear.max_strain=0.1"]));
    assert!(!ok);
    assert!(err.contains("shear.max_strain"), "{err}");
}

#[test]
fn preparation_damping_at_or_above_critical_is_rejected() {
    let d = tmp("damp");
    let out = d.join("s.bin");
    let over = ["--backend", "cpu", "--set", "prepare.damping=1.5"];
    let r = cli::run(cli::prepare_of(&out, &over));
    assert!(!r.ok());
    assert!(r.stderr.contains("prepare.damping"), "{}", r.stderr);
    assert!(!out.exists());
}

/// SplitMix64, for reproducible arbitrary inputs.
fn mix(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[test]
fn arbitrary_bytes_and_values_give_errors_never_panics() {
    use triax::config::Config;
    let sample = std::fs::read(SAMPLE1000).unwrap();
    let mut seed = 7u64;
    // Samples and checkpoints: random bytes, truncations and byte flips of a valid file.
    let cfg = Config::default();
    let st = triax::sample::decode(&sample).unwrap().0;
    let ckpt = triax::checkpoint::encode("prepare", "{}", &st, &cfg);
    for valid in [&sample, &ckpt] {
        for _ in 0..300 {
            let mut b = valid.to_vec();
            match mix(&mut seed) % 3 {
                0 => b.truncate((mix(&mut seed) as usize) % b.len()),
                1 => {
                    for _ in 0..1 + mix(&mut seed) % 4 {
                        let at = (mix(&mut seed) as usize) % b.len();
                        b[at] ^= 1 << (mix(&mut seed) % 8);
                    }
                }
                _ => {
                    b = (0..mix(&mut seed) % 200)
                        .map(|_| mix(&mut seed) as u8)
                        .collect()
                }
            }
            if b == *valid {
                continue;
            }
            assert!(triax::sample::decode(&b).is_err());
            assert!(triax::checkpoint::decode(&b).is_err());
        }
    }
    // Config values: every key of the schema set to values of every type and odd numbers.
    let defaults = toml::Table::try_from(Config::default()).unwrap();
    let mut keys = Vec::new();
    for (section, t) in &defaults {
        if let toml::Value::Table(t) = t {
            keys.extend(t.keys().map(|k| format!("{section}.{k}")));
        }
    }
    let values = [
        "nan",
        "inf",
        "-inf",
        "-1",
        "0",
        "1e308",
        "-1e-300",
        "\"text\"",
        "true",
        "[1, 2]",
        "[]",
        "{a = 1}",
        "18446744073709551615",
        "-9223372036854775808",
        "0.5",
        "1e-12",
        "=",
        "",
    ];
    for key in &keys {
        for v in values {
            let _ = Config::from_toml("", &[format!("{key}={v}")]);
        }
    }
    for _ in 0..500 {
        let text: String = (0..mix(&mut seed) % 80)
            .map(|_| {
                let alphabet = b"[]=.\"#\n azkn0123456789e-+_";
                alphabet[(mix(&mut seed) % alphabet.len() as u64) as usize] as char
            })
            .collect();
        let _ = Config::from_toml(&text, &[]);
    }
    // A NaN in a saved velocity is named.
    let mut bad = st.clone();
    bad.vel[17][1] = f64::NAN;
    let err = triax::sample::decode(&triax::sample::encode(&bad, &cfg))
        .err()
        .unwrap();
    assert!(
        format!("{err:#}").contains("sphere 17: velocity"),
        "{err:#}"
    );
}

#[test]
fn triax_config_lists_explains_and_writes_every_key() {
    let (ok, list, err) = triax(["config"]);
    assert!(ok, "{err}");
    for k in triax::config::keys::KEYS {
        let row = list.lines().find(|l| l.starts_with(k.name));
        let row = row.unwrap_or_else(|| panic!("{} not listed", k.name));
        assert!(row.contains(k.unit), "{row}");
    }
    let (ok, one, _) = triax(["config", "shear.confining_pressure"]);
    assert!(
        ok && one.contains("[1, 1e9] Pa") && one.contains("100kPa"),
        "{one}"
    );
    let (code, err) = triax_code(["config", "shear.max_axial_strian"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("did you mean shear.max_axial_strain"), "{err}");
    let (ok, toml, _) = triax(["config", "--toml"]);
    let paper = std::fs::read_to_string(PAPER);
    assert!(
        ok && toml == paper.unwrap(),
        "`triax config --toml` is configs/paper.toml"
    );
    let (ok, md, _) = triax(["config", "--markdown"]);
    let docs = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/config.md"));
    assert!(
        ok && md == docs.unwrap(),
        "`triax config --markdown` is docs/config.md"
    );
}

#[test]
fn a_mistyped_set_key_is_refused_with_the_key_meant_and_nothing_is_written() {
    let d = tmp("typo");
    let out = d.join("p");
    let (code, err) = triax_code([
        "paper",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "shear.max_axial_strian=0.1",
    ]);
    assert_eq!(code, 2, "{err}");
    assert_holds(
        &err,
        &[
            "--set shear.max_axial_strian=0.1",
            "did you mean shear.max_axial_strain",
        ],
    );
    assert!(!out.join("sample.bin").exists());
    // A strain written as a percentage, and a pressure with a length's unit.
    for (set, says) in [
        ("shear.max_axial_strain=10", "did you mean 10 % = 0.1?"),
        ("shear.confining_pressure=100mm", "mm is a unit of length"),
        ("sample.grid_spacing=inf", "outside (1, 10]"),
    ] {
        let (code, err) = triax_code(["paper", "--out", out.to_str().unwrap(), "--set", set]);
        assert_eq!(code, 2, "{set}: {err}");
        assert!(err.contains(says), "{set}: {err}");
    }
}

#[test]
fn a_pressure_with_a_unit_runs_the_same_bits_as_the_number() {
    let d = tmp("units");
    let run = |name: &str, value: &str| {
        let out = d.join(name);
        let set = format!("shear.confining_pressure={value}");
        let ctc = Args::new("shear")
            .opt("--sample", SAMPLE1000)
            .opt("--path", "ctc")
            .cpu();
        let (ok, _, err) = triax(ctc.sets(&["shear.max_axial_strain=0.0002", &set]).out(&out));
        assert!(ok, "{err}");
        (
            std::fs::read(out.join("series.csv")).unwrap(),
            std::fs::read_to_string(out.join("config.toml")).unwrap(),
            err,
        )
    };
    let (a, cfg_a, _) = run("kpa", "120kPa");
    let (b, cfg_b, _) = run("pa", "120000");
    assert!(a == b, "120kPa and 120000 gave different series");
    assert_eq!(cfg_a, cfg_b);
    assert!(cfg_a.contains("confining_pressure = 120000.0"), "{cfg_a}");
    // The sample's own config is the default, its N the run's; 100 (meant as kPa) warns.
    assert!(cfg_a.contains("particles = 1000"), "{cfg_a}");
    let (_, _, err) = run("low", "100");
    assert_holds(&err, &["warning", "did you mean"]);
}

#[test]
fn a_shear_takes_its_samples_own_size_and_says_so_where_a_set_would_change_it() {
    let d = tmp("sample-keys");
    let run = |name: &str, set: &str| {
        let out = d.join(name);
        let ctc = Args::new("shear")
            .opt("--sample", SAMPLE1000)
            .opt("--path", "ctc")
            .cpu();
        let (ok, _, err) = triax(ctc.sets(&["shear.max_axial_strain=0.0002", set]).out(&out));
        assert!(ok, "{set}: {err}");
        (std::fs::read(out.join("series.csv")).unwrap(), err)
    };
    // 5 spheres would be refused as too few for the cell: the run is of the sample's 1000.
    let (five, err) = run("five", "sample.particles=5");
    assert!(
        err.contains(
            "note: --set sample.particles=5 left out: sample.particles is the sample's: 1000"
        ),
        "{err}"
    );
    let (own, err) = run("own", "sample.particles=1000");
    assert!(
        !err.contains("left out"),
        "the sample's own value noted: {err}"
    );
    assert!(five == own, "a left-out sample.particles changed the run");
}

#[test]
fn a_positional_config_still_works_and_is_said_to_be_deprecated() {
    let d = tmp("positional");
    let (code, err) = triax_code([
        "prepare",
        PAPER,
        "--out",
        d.join("s.bin").to_str().unwrap(),
        "--set",
        "prepare.overshot=2",
    ]);
    assert_eq!(code, 2, "{err}");
    assert_holds(&err, &["deprecated", "--config"]);
    assert!(err.contains("did you mean prepare.overshoot"), "{err}");
}

#[test]
fn a_run_and_a_study_never_share_a_directory() {
    // A study's plan (a dry run writes it and runs nothing), then a shear and the paper into it:
    // refused (exit 2) naming the study, with nothing of theirs written there.
    let d = tmp("mixed");
    let study = d.write(
        "study.toml",
        "name = \"two\"\n[grid]\npath = [\"ctc\", \"psc\"]\n",
    );
    let s = d.arg("s");
    let study_of = |out: &str| {
        let f = study.to_str().unwrap().to_string();
        ["study", &f, "--out", out, "--backend", "cpu", "--dry-run"].map(String::from)
    };
    cli::run(study_of(&s)).expect_ok();
    let quick = ["--set", "shear.max_axial_strain=0.0004"];
    cli::run(cli::ctc_of_sample1000(&d.join("s"), &quick))
        .expect_code(2)
        .says("holds a study");
    assert!(!d.join("s/identity.json").exists() && !d.join("s/series.csv").exists());
    cli::run([
        "paper",
        "--out",
        &s,
        "--sample",
        SAMPLE1000,
        "--backend",
        "cpu",
    ])
    .expect_code(2)
    .says("holds a study");
    assert!(!d.join("s/ctc").exists());
    // A study into a run's directory: refused, its plan files not written there.
    let run = d.join("run");
    cli::run(cli::ctc_of_sample1000(&run, &quick)).expect_ok();
    cli::run(study_of(run.to_str().unwrap()))
        .expect_code(2)
        .says("holds a run");
    assert!(!run.join("tasks.csv").exists());
}
