//! What a finished shear says on the console: its finished line (name, K0, peak and end, how its
//! path was held, its speed) and the servo's deviations in it.

use crate::config::Config;
use crate::protocol;
use crate::records::Summary;

/// K0 = (σ2 + σ3)/2σ1 where the run ended it, for a run with a stage at zero lateral strain
/// (`StageSummary::k0`: the last such stage's).
fn k0_text(s: &Summary) -> Option<String> {
    let (stage, k0) = s.stages.iter().rev().find_map(|st| Some((st, st.k0?)))?;
    Some(format!(
        "K0 = (σ2 + σ3)/2σ1 = {k0:.3} at ε1 = {:.2} % (stage {}), ",
        100.0 * stage.end.eps1,
        stage.stage
    ))
}

/// The line that says a shear finished: its name, K0 where it has one, the peak and end of
/// σI/σIII, how its path was held and its speed.
pub(super) fn finished_line(s: &Summary, cfg: &Config) -> String {
    let (pk, h) = (&s.peak, &s.held);
    let mut held = String::new();
    for (name, v) in [
        ("|b − b_target|", h.b_mean_error),
        ("|p/p_target − 1|", h.p_mean_error),
        ("max |εv|", h.epsv_max),
    ] {
        if v.is_finite() {
            held += &format!(", {name} {v:.2e}");
        }
    }
    format!(
        "{}: {}peak σI/σIII = {:.3} (φ {:.1}°) at ε1 = {:.2} %, b(peak) = {:.3}, end σI/σIII = {:.3}, b(end) = {:.3}, {}{held}, {:.1} s ({:.2e} particle-steps/s)",
        protocol::program::run_name(cfg, s.path),
        k0_text(s).unwrap_or_default(),
        pk.ratio,
        pk.phi_deg,
        100.0 * pk.eps1,
        pk.b,
        s.end.ratio,
        s.end.b,
        servo_text(
            s.servo_mean_dev_pa,
            s.servo_max_dev_pa,
            s.end.eps1,
            protocol::program::holds_a_stress(cfg, s.path)
        ),
        s.wall_seconds,
        s.particle_steps_per_second
    )
}

/// The servo's mean and largest deviation for the finished line; where there is none it says why
/// instead of printing NaN: no axis of the run held a stress (`holds_stress` false: a K0 or
/// constant-volume path), or none was read from ε1 = `SERVO_MEASURED_FROM` on, the run having
/// ended (at ε1 `eps1_end`) before its first reading there (at that strain or within one servo
/// interval past it: the last reading only closes the run).
pub fn servo_text(mean: f64, max: f64, eps1_end: f64, holds_stress: bool) -> String {
    let from = 100.0 * protocol::SERVO_MEASURED_FROM;
    if mean.is_finite() && max.is_finite() {
        format!("servo mean/max dev {mean:.0}/{max:.0} Pa")
    } else if !holds_stress {
        "no servo dev (no axis held a stress)".to_string()
    } else {
        format!(
            "servo dev not measured (it is read from ε1 = {from} % on; the run ended at ε1 = {:.2} %)",
            100.0 * eps1_end.abs()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::{StageSummary, StressPath};

    /// A finished run's summary with one stage of K0 `k0` to ε1 = 2 % (none: not zero strain).
    fn program_run(k0: Option<f64>) -> Summary {
        let end = crate::measure::Invariants {
            eps1: 0.02,
            ..Default::default()
        };
        let stage = StageSummary {
            stage: 1,
            origin: "program.builtin".into(),
            cycle: None,
            path: StressPath::Custom,
            axes: "x1 compress, x2 zero-strain, x3 zero-strain".into(),
            until: "eps1 ≥ 0.02".into(),
            stopped: "until met".into(),
            rows: 100,
            start_step: 0,
            end_step: 100_000,
            end,
            secant_modulus: f64::NAN,
            shear_modulus: f64::NAN,
            k0,
        };
        Summary {
            stages: vec![stage],
            ..Summary::unknown(StressPath::Custom)
        }
    }

    #[test]
    fn a_k0_run_says_its_program_and_the_k0_it_ended_at() {
        let cfg = |toml: &str| Config::from_toml(toml, &[]).unwrap();
        let k0 = cfg("[program]\nbuiltin = \"k0\"\nstrain = 0.02\n");
        let line = finished_line(&program_run(Some(0.3258)), &k0);
        assert!(
            line.starts_with(
                "program k0: K0 = (σ2 + σ3)/2σ1 = 0.326 at ε1 = 2.00 % (stage 1), peak"
            ),
            "{line}"
        );
        // A program of stages without a zero-strain stage: its stages counted, no K0.
        let staged =
            cfg("[[program.stage]]\npath = \"ctc\"\nuntil = { quantity = \"q/p\", above = 0.8 }\n");
        let line = finished_line(&program_run(None), &staged);
        assert!(line.starts_with("program (1 stage): peak"), "{line}");
        // A run of one path is named by its path.
        let line = finished_line(&Summary::unknown(StressPath::Psc), &Config::default());
        assert!(line.starts_with("psc: peak"), "{line}");
    }

    #[test]
    fn a_shear_too_short_for_the_servo_reading_says_so_not_nan() {
        let text = super::servo_text(f64::NAN, f64::NAN, 0.002, true);
        assert!(!text.contains("NaN") && text.contains("0.5 %"), "{text}");
        assert_eq!(
            super::servo_text(12.4, 80.0, 0.02, true),
            "servo mean/max dev 12/80 Pa"
        );
        // A TT run to exactly ε1 = 0.5 % holds stresses and ended before its first reading there.
        assert_eq!(
            super::servo_text(f64::NAN, f64::NAN, 0.005, true),
            "servo dev not measured (it is read from ε1 = 0.5 % on; the run ended at ε1 = 0.50 %)"
        );
        // A K0 compression to 2 % holds strains only: there was nothing to measure.
        assert_eq!(
            super::servo_text(f64::NAN, f64::NAN, 0.02, false),
            "no servo dev (no axis held a stress)"
        );
    }

    #[test]
    fn whether_a_run_holds_a_stress_is_read_from_its_paths() {
        use crate::protocol::program::holds_a_stress;
        let cfg = |toml: &str| Config::from_toml(toml, &[]).unwrap();
        let plain = Config::default();
        for path in [StressPath::Ctc, StressPath::Psc, StressPath::Tt] {
            let mut c = plain.clone();
            c.shear.b = Some(0.5);
            assert!(holds_a_stress(&c, path), "{path}");
        }
        assert!(!holds_a_stress(&plain, StressPath::Cv));
        let k0 = cfg("[program]\nbuiltin = \"k0\"\nstrain = 0.02\n");
        assert!(!holds_a_stress(&k0, StressPath::Custom));
    }
}
