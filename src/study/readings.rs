//! What `collect` reads from a study's runs besides study.csv: the study file declares it
//! (`readings = [...]`), and the plan is checked to be able to give each before anything runs.

use super::plan::{config_of, Plan};
use crate::error::{Class, ResultExt};
use crate::records::StressPath;
use anyhow::{anyhow, Result};

crate::named! {
    /// A reading of a study (its study file's `readings`).
    pub enum Reading("study reading") {
        /// Peak friction angle against the key the tasks vary (the confining pressure where
        /// they vary it): study_friction_angle.png.
        Envelope = "envelope",
        /// Every task against `reference_task`: speed_accuracy.png and
        /// error_vs_inertial_number.png (study.csv has the errors whatever is declared).
        SpeedAccuracy = "speed_accuracy",
        /// The failure surface in the π-plane from `tt` runs at two b values or more (with CTC
        /// and PSC where the study has them): pi_plane.md/.json and its figures.
        PiPlane = "pi_plane",
        /// The critical state of three drained CTC runs or more (and constant-volume runs):
        /// critical_state.md/.json and its figures.
        CriticalState = "critical_state",
    }
}

impl Reading {
    /// The files it writes in the study's directory (a figure as PNG and SVG).
    pub fn outputs(self) -> &'static [&'static str] {
        match self {
            Reading::Envelope => &["study_friction_angle.png", "study_friction_angle.svg"],
            Reading::SpeedAccuracy => &[
                "speed_accuracy.png",
                "speed_accuracy.svg",
                "error_vs_inertial_number.png",
                "error_vs_inertial_number.svg",
            ],
            Reading::PiPlane => &[
                "pi_plane.md",
                "pi_plane.json",
                "pi_plane.png",
                "pi_plane.svg",
                "pi_plane_phi_b.png",
                "pi_plane_phi_b.svg",
            ],
            Reading::CriticalState => &[
                "critical_state.md",
                "critical_state.json",
                "critical_state_e_logp.png",
                "critical_state_e_logp.svg",
                "critical_state_q_p.png",
                "critical_state_q_p.svg",
            ],
        }
    }

    /// What its runs must give before it is written (`collect` says so until they do).
    pub fn needs(self) -> &'static str {
        match self {
            Reading::Envelope => "finished runs of a numeric key varied besides the seed",
            Reading::SpeedAccuracy => "the reference task finished",
            Reading::PiPlane => "finished tt runs at two b values or more",
            Reading::CriticalState => {
                "three finished drained CTC runs or more that reach a critical state"
            }
        }
    }
}

/// The readings of a study file that declares none: the envelope, and the errors against the
/// reference where it names one.
pub fn default_readings(reference: Option<usize>) -> Vec<Reading> {
    let mut r = vec![Reading::Envelope];
    if reference.is_some() {
        r.push(Reading::SpeedAccuracy);
    }
    r
}

/// Refuse (bad input) a declared reading the plan's tasks cannot give, however they end.
pub fn check(plan: &Plan) -> Result<()> {
    for &r in &plan.readings {
        need(plan, r)
            .map_err(|why| anyhow!("study {}: readings: {r} needs {why}", plan.name))
            .class(Class::BadInput)?;
    }
    Ok(())
}

/// Why `plan` cannot give `reading` (Err), if it cannot.
fn need(plan: &Plan, reading: Reading) -> std::result::Result<(), String> {
    let on = |path: StressPath| plan.tasks.iter().filter(move |t| t.path == path);
    match reading {
        Reading::Envelope => Ok(()),
        Reading::SpeedAccuracy => match plan.reference {
            Some(_) => Ok(()),
            None => Err("reference_task (the task every other is measured against)".into()),
        },
        Reading::PiPlane => {
            let mut bs: Vec<Option<f64>> = Vec::new();
            for t in on(StressPath::Tt) {
                let b = config_of(&plan.base, &t.overrides)
                    .map_err(|e| format!("{e:#}"))?
                    .shear
                    .b;
                if !bs.contains(&b) {
                    bs.push(b);
                }
            }
            match bs.len() {
                2.. => Ok(()),
                n => Err(format!(
                    "tt tasks at two values of shear.b or more (it has {n})"
                )),
            }
        }
        Reading::CriticalState => match on(StressPath::Ctc).count() {
            3.. => Ok(()),
            n => Err(format!("three ctc tasks or more (it has {n})")),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::plan;
    use super::*;

    fn checked(text: &str) -> Result<Plan> {
        let file: super::super::StudyFile = toml::from_str(text)?;
        let plan = super::super::expand(&file, "t", "")?;
        check(&plan).map(|_| plan)
    }

    #[test]
    fn an_undeclared_study_reads_its_envelope_and_with_a_reference_its_errors() {
        assert_eq!(
            plan("[grid]\npath = [\"ctc\"]\n").readings,
            [Reading::Envelope]
        );
        let with_ref = plan("reference_task = 0\n[grid]\npath = [\"ctc\"]\n");
        assert_eq!(
            with_ref.readings,
            [Reading::Envelope, Reading::SpeedAccuracy]
        );
    }

    #[test]
    fn a_declared_reading_is_read_whatever_the_data_and_refused_where_the_plan_cannot_give_it() {
        let pi = "readings = [\"pi_plane\"]\n[grid]\npath = [\"tt\"]\n\"shear.b\" = [0.0, 0.5]\n";
        assert_eq!(checked(pi).unwrap().readings, [Reading::PiPlane]);
        let one_b = "readings = [\"pi_plane\"]\n[grid]\npath = [\"tt\"]\n\"shear.b\" = [0.5]\n";
        let e = checked(one_b).unwrap_err();
        assert!(
            format!("{e:#}").contains("pi_plane needs tt tasks at two values"),
            "{e:#}"
        );
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        let e = checked("readings = [\"critical_state\"]\n").unwrap_err();
        assert!(
            format!("{e:#}").contains("three ctc tasks or more (it has 1)"),
            "{e:#}"
        );
        let e = checked("readings = [\"speed_accuracy\"]\n").unwrap_err();
        assert!(format!("{e:#}").contains("reference_task"), "{e:#}");
    }

    #[test]
    fn an_unknown_reading_lists_the_choices() {
        let e = checked("readings = [\"mohr\"]\n").unwrap_err();
        assert!(
            format!("{e:#}").contains(
                "unknown study reading \"mohr\" (choices: envelope, speed_accuracy, pi_plane, critical_state)"
            ),
            "{e:#}"
        );
    }
}
