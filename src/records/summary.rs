//! summary.json: how a shear ended. A finished run leaves `{"status": "ok", …}` with its
//! `Summary`; a failed one `{"status": "failed", …}` with its `Failure`. `Outcome` is the one
//! type of the file, `Status` its tag.

use super::progress::HeldSums;
use super::seal;
use super::StressPath;
use crate::measure::Invariants;
use anyhow::{Context, Result};

crate::named! {
    /// How a run ended: summary.json's `status`.
    pub enum Status("run status") {
        Ok = "ok",
        Failed = "failed",
        /// Stopped by a signal with a checkpoint written: `--resume` continues it.
        Interrupted = "interrupted",
    }
}

/// Reads `null` (how JSON writes NaN) back as NaN.
pub(crate) fn nan_if_null<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<f64, D::Error> {
    use serde::Deserialize;
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// `Default` for a record of readings that nothing has measured yet: the f64 fields named first
/// NaN (a zero would read as a measurement, and NaN is written `null` and read back by
/// `nan_if_null`), those after the `;` their own default.
/// `unmeasured_default!(Held { b_target, p_max_error });`
#[macro_export]
macro_rules! unmeasured_default {
    ($T:ident { $($nan:ident),+ $(; $($other:ident),+)? }) => {
        impl Default for $T {
            fn default() -> Self {
                $T {
                    $($nan: f64::NAN,)+
                    $($($other: Default::default(),)+)?
                }
            }
        }
    };
}

fn one() -> usize {
    1
}

/// The summary of a finished shear.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    pub path: StressPath,
    pub backend: String,
    pub device: String,
    pub threads: usize,
    pub particles: usize,
    pub steps: u64,
    /// Wall time from the start of the run to its end. A run of a batch shares it with the
    /// batch's other runs: its particle-steps per second count its own steps only.
    #[serde(deserialize_with = "nan_if_null")]
    pub wall_seconds: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub particle_steps_per_second: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub e0: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub cn0: f64,
    /// Deprecated aliases, kept for one release for the scripts that read them, then removed:
    /// a run writes `peak.ratio`, `peak.eps1` and `peak.b` here, and `end.ratio` and `end.b` in
    /// `ratio_at_end` and `b_at_end`. (Summaries written before the one peak hold σ1/σ3 of
    /// axes 1 and 3 here, a hair off σI/σIII where the lateral stresses differ, and its row's
    /// strain.) Read `peak` and `end`.
    #[serde(deserialize_with = "nan_if_null")]
    pub peak_ratio: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub eps1_at_peak: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub b_at_peak: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub ratio_at_end: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub b_at_end: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub eps1_end: f64,
    /// Mean and largest |σ_k − target| over the servo-held axes, from ε1 = 0.5 % on (Pa).
    #[serde(deserialize_with = "nan_if_null")]
    pub servo_mean_dev_pa: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub servo_max_dev_pa: f64,
    /// Largest |σ_ij|, i ≠ j, relative to the mean stress: the cell stays principal-aligned.
    #[serde(deserialize_with = "nan_if_null")]
    pub max_offdiag_stress_ratio: f64,
    pub servo_interval: u32,
    #[serde(deserialize_with = "nan_if_null")]
    pub bytes_per_particle: f64,
    /// How many systems shared the engine during the run (`Batch::systems_in_engine`): 1 for a
    /// run alone or in a batch of one engine per system, 2 for CTC and PSC in one GPU engine.
    /// Summaries written before the field existed read as 1.
    #[serde(default = "one")]
    pub systems_in_engine: usize,
    /// The principal state at the peak of σI/σIII and at the end, for any path (a summary
    /// written before these existed reads them as NaN). The peak is the run's one peak
    /// (`Invariants::peak`): the console, summary.json and the reports all give this one.
    #[serde(default)]
    pub peak: Invariants,
    #[serde(default)]
    pub end: Invariants,
    /// How closely the path's own constraints were held.
    #[serde(default)]
    pub held: Held,
    /// The stiffness number κ = kn/(σ3·d) of the run (`measure::stiffness_number`); NaN in a
    /// summary written before it was recorded.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub kappa: f64,
    /// The micromechanics and the stress–dilatancy of the run (`measure::micro::summary`);
    /// NaN in a summary written before them.
    #[serde(default)]
    pub micro: MicroSummary,
    /// Whether the run ended in a steady state (`measure::stationary`); nothing judged in a
    /// summary written before it.
    #[serde(default)]
    pub stationarity: Stationarity,
    /// A program run's stages, one section each (`StageSummary`); none for a run of one path.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stages: Vec<super::StageSummary>,
    /// A `probes` program's strain probes from its last stage's end state.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub probes: Vec<super::ProbeSummary>,
}

/// The change of q/p and of the void ratio over the last `measure::stationary::WINDOW` of
/// axial strain (`measure::stationary::stationarity`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stationarity {
    /// |ε1| where the window starts (–).
    #[serde(deserialize_with = "nan_if_null")]
    pub from_eps1: f64,
    /// Change of q/p and of e over the window: the least-squares slope times its width (–).
    #[serde(deserialize_with = "nan_if_null")]
    pub qp_change: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub e_change: f64,
    /// Their standard errors (–; `measure::stationary`: counted over the window's independent
    /// stretches); NaN in a summary written before they were.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub qp_change_se: f64,
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub e_change_se: f64,
    /// The bounds they are held to (–).
    #[serde(deserialize_with = "nan_if_null")]
    pub qp_change_max: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub e_change_max: f64,
    /// Both within their bounds; null where the window reaches back to the peak (a run shorter
    /// than the window past its peak: nothing to judge).
    pub stationary: Option<bool>,
}

// Nothing judged.
crate::unmeasured_default! {
    Stationarity {
        from_eps1, qp_change, e_change, qp_change_se, e_change_se, qp_change_max, e_change_max;
        stationary
    }
}

fn nan() -> f64 {
    f64::NAN
}

/// The micromechanical columns and Rowe's K over a run (`measure::micro::summary`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MicroSummary {
    /// Mean and largest |sff_qp − q/p| / (q/p) over the rows with ε1 ≥ `from_eps1` (–): how
    /// closely the stress–force–fabric relation holds.
    #[serde(deserialize_with = "nan_if_null")]
    pub sff_relative_residual_mean: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub sff_relative_residual_max: f64,
    /// Mean and largest weak share of the deviator over the same rows (–).
    #[serde(deserialize_with = "nan_if_null")]
    pub weak_share_mean: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub weak_share_max: f64,
    /// The ε1 from which the two above are taken: 1 % (past the elastic start, where the
    /// deviator is small and the ratios noisy).
    #[serde(deserialize_with = "nan_if_null")]
    pub from_eps1: f64,
    /// At the end: the mechanical coordination number, the rattlers' and the strong contacts'
    /// fractions (–).
    #[serde(deserialize_with = "nan_if_null")]
    pub cn_mech_end: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub rattler_fraction_end: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub strong_fraction_end: f64,
    /// Rowe's K over the post-peak dilating range (`measure::dilatancy::rowe_fit`).
    pub rowe: crate::measure::dilatancy::RoweFit,
}

crate::unmeasured_default! {
    MicroSummary {
        sff_relative_residual_mean, sff_relative_residual_max, weak_share_mean, weak_share_max,
        from_eps1, cn_mech_end, rattler_fraction_end, strong_fraction_end; rowe
    }
}

/// How closely a run held its path's constraints, from |ε1| = 0.5 % on; NaN where the path does
/// not hold that quantity.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Held {
    /// The b the path holds, and the mean |b − b_target| (–).
    #[serde(deserialize_with = "nan_if_null")]
    pub b_target: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub b_mean_error: f64,
    /// Mean and largest |p/p_target − 1| (–).
    #[serde(deserialize_with = "nan_if_null")]
    pub p_mean_error: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub p_max_error: f64,
    /// Largest |εv| where the volume is held (–).
    #[serde(deserialize_with = "nan_if_null")]
    pub epsv_max: f64,
}

crate::unmeasured_default! {
    Held {
        b_target, b_mean_error, p_mean_error, p_max_error, epsv_max
    }
}

impl Held {
    /// The statistics of `sums` for a path that holds b at `b_target` (if Some), the mean
    /// stress and the volume as it says.
    pub fn of(sums: &HeldSums, b_target: Option<f64>, mean: bool, volume: bool) -> Held {
        let ratio = |s: f64, n: u64| if n > 0 { s / n as f64 } else { f64::NAN };
        let nan = f64::NAN;
        Held {
            b_target: b_target.unwrap_or(nan),
            b_mean_error: if b_target.is_some() {
                ratio(sums.b_error_sum, sums.b_count)
            } else {
                nan
            },
            p_mean_error: if mean {
                ratio(sums.p_error_sum, sums.p_count)
            } else {
                nan
            },
            p_max_error: if mean && sums.p_count > 0 {
                sums.p_error_max
            } else {
                nan
            },
            epsv_max: if volume { sums.epsv_max } else { nan },
        }
    }
}

impl Summary {
    /// A summary that knows nothing but its path (every number NaN): what a report falls back
    /// from to the series.
    pub fn unknown(path: StressPath) -> Summary {
        let nan = f64::NAN;
        Summary {
            path,
            backend: String::new(),
            device: String::new(),
            threads: 0,
            particles: 0,
            steps: 0,
            wall_seconds: nan,
            particle_steps_per_second: nan,
            e0: nan,
            cn0: nan,
            peak_ratio: nan,
            eps1_at_peak: nan,
            b_at_peak: nan,
            ratio_at_end: nan,
            b_at_end: nan,
            eps1_end: nan,
            servo_mean_dev_pa: nan,
            servo_max_dev_pa: nan,
            max_offdiag_stress_ratio: nan,
            servo_interval: 0,
            bytes_per_particle: nan,
            systems_in_engine: 1,
            peak: Invariants::default(),
            end: Invariants::default(),
            held: Held::default(),
            kappa: nan,
            micro: MicroSummary::default(),
            stationarity: Stationarity::default(),
            stages: Vec::new(),
            probes: Vec::new(),
        }
    }
}

/// What a table of runs (a study's study.csv) shows of a run, read from its summary: one flat row
/// of numbers, each NaN (the count 0) where the run has no summary yet.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Headline {
    pub particles: usize,
    pub e0: f64,
    pub cn0: f64,
    pub peak_ratio: f64,
    pub eps1_at_peak: f64,
    /// Mobilised friction angle at the peak and at the end: sin φ = (σ1 − σ3)/(σ1 + σ3) (degrees).
    pub phi_peak_deg: f64,
    pub phi_end_deg: f64,
    pub ratio_at_end: f64,
    pub b_at_peak: f64,
    pub b_at_end: f64,
    /// The b a constant-b path holds (`shear.b`; NaN for a path without a `b` axis).
    pub b_target: f64,
    /// At the peak of σI/σIII: the Lode angle (degrees) and q/p.
    pub lode_at_peak_deg: f64,
    pub q_over_p_at_peak: f64,
    pub servo_mean_dev_pa: f64,
    /// The path's own constraint errors (`Held`): mean |b − b_target|, mean |p/p_target − 1|,
    /// largest |εv| (NaN where the path does not hold them).
    pub b_error: f64,
    pub p_error: f64,
    pub epsv_held: f64,
    pub wall_seconds: f64,
    pub particle_steps_per_second: f64,
}

impl Headline {
    /// A run without a summary: every number NaN.
    pub fn unknown() -> Headline {
        Summary::unknown(StressPath::Ctc).headline()
    }
}

impl Summary {
    /// Its row in a table of runs.
    pub fn headline(&self) -> Headline {
        // The principal state where the summary has it (any path), else σ1/σ3.
        let or = |v: f64, old: f64| if v.is_finite() { v } else { old };
        let phi = crate::measure::friction_angle_deg;
        Headline {
            particles: self.particles,
            e0: self.e0,
            cn0: self.cn0,
            peak_ratio: self.peak_ratio,
            eps1_at_peak: self.eps1_at_peak,
            phi_peak_deg: or(self.peak.phi_deg, phi(self.peak_ratio)),
            phi_end_deg: or(self.end.phi_deg, phi(self.ratio_at_end)),
            ratio_at_end: self.ratio_at_end,
            b_at_peak: self.b_at_peak,
            b_at_end: self.b_at_end,
            b_target: self.held.b_target,
            lode_at_peak_deg: self.peak.lode_deg,
            q_over_p_at_peak: self.peak.q / self.peak.p,
            servo_mean_dev_pa: self.servo_mean_dev_pa,
            b_error: self.held.b_mean_error,
            p_error: self.held.p_mean_error,
            epsv_held: self.held.epsv_max,
            wall_seconds: self.wall_seconds,
            particle_steps_per_second: self.particle_steps_per_second,
        }
    }
}

/// Why a shear stopped: its error, the exit code of its class (`error::Class`), and how many
/// rows it left in series.csv. Each field reads as empty where a summary lacks it.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Failure {
    #[serde(default)]
    pub error: String,
    #[serde(default)]
    pub exit_code: i32,
    #[serde(default)]
    pub path: Option<StressPath>,
    #[serde(default)]
    pub rows_written: usize,
}

impl Failure {
    /// The failure of a run along `path` that had written `rows_written` rows.
    pub fn of(e: &anyhow::Error, path: StressPath, rows_written: usize) -> Failure {
        Failure {
            error: format!("{e:#}"),
            exit_code: crate::error::class_of(e).exit_code(),
            path: Some(path),
            rows_written,
        }
    }
}

impl Outcome {
    /// The summary of a run that stopped with `e`: interrupted (exit 5) or failed.
    pub fn of_error(e: &anyhow::Error, path: StressPath, rows_written: usize) -> Outcome {
        let f = Failure::of(e, path, rows_written);
        match crate::error::class_of(e) {
            crate::error::Class::Interrupted => Outcome::Interrupted(f),
            _ => Outcome::Failed(f),
        }
    }
}

/// What summary.json says.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Ok(Box<Summary>),
    Failed(Failure),
    /// Why and where it stopped, in a failure's fields (exit code 5).
    Interrupted(Failure),
}

impl Outcome {
    pub fn status(&self) -> Status {
        match self {
            Outcome::Ok(_) => Status::Ok,
            Outcome::Failed(_) => Status::Failed,
            Outcome::Interrupted(_) => Status::Interrupted,
        }
    }

    /// The summary of a finished run.
    pub fn summary(&self) -> Option<&Summary> {
        match self {
            Outcome::Ok(s) => Some(s),
            Outcome::Failed(_) | Outcome::Interrupted(_) => None,
        }
    }

    pub fn path(&self) -> Option<StressPath> {
        match self {
            Outcome::Ok(s) => Some(s.path),
            Outcome::Failed(f) | Outcome::Interrupted(f) => f.path,
        }
    }
}

/// The file's tag, read before its body; `status` first when written.
#[derive(serde::Serialize, serde::Deserialize)]
struct Tagged<T> {
    status: Status,
    #[serde(flatten)]
    body: T,
}

/// Write the summary.json of the run directory `dir`, sealed over its series.csv as it is now.
pub fn write_outcome(dir: &std::path::Path, outcome: &Outcome) -> Result<()> {
    let status = outcome.status();
    match outcome {
        Outcome::Ok(s) => seal::write_sealed(dir, &Tagged { status, body: s }),
        Outcome::Failed(f) | Outcome::Interrupted(f) => {
            seal::write_sealed(dir, &Tagged { status, body: f })
        }
    }
}

pub(super) fn summary_text(dir: &std::path::Path) -> Result<Option<String>> {
    let path = dir.join(super::SUMMARY_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => Ok(Some(text)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// The status of the run in `dir`, from its summary.json alone (None without one).
pub fn read_status(dir: &std::path::Path) -> Result<Option<Status>> {
    let Some(text) = summary_text(dir)? else {
        return Ok(None);
    };
    let tag: Tagged<serde::de::IgnoredAny> = serde_json::from_str(&text)
        .with_context(|| format!("parsing {}", dir.join(super::SUMMARY_FILE).display()))?;
    Ok(Some(tag.status))
}

/// The summary.json of the run in `dir` (None without one).
pub fn read_outcome(dir: &std::path::Path) -> Result<Option<Outcome>> {
    let Some(text) = summary_text(dir)? else {
        return Ok(None);
    };
    seal::check_seals(dir, &text)?;
    let file = dir.join(super::SUMMARY_FILE);
    let parse = || -> Result<Outcome> {
        let tag: Tagged<serde::de::IgnoredAny> = serde_json::from_str(&text)?;
        Ok(match tag.status {
            Status::Ok => Outcome::Ok(Box::new(serde_json::from_str(&text)?)),
            Status::Failed => Outcome::Failed(serde_json::from_str(&text)?),
            Status::Interrupted => Outcome::Interrupted(serde_json::from_str(&text)?),
        })
    };
    parse()
        .with_context(|| format!("parsing {}", file.display()))
        .map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Class;

    fn dir(name: &str) -> std::path::PathBuf {
        crate::output::scratch_dir(&format!("summary-{name}"))
    }

    fn finished() -> Summary {
        Summary {
            backend: "cpu".into(),
            device: "CPU f64 reference".into(),
            threads: 2,
            particles: 1000,
            steps: 100_000,
            wall_seconds: 17.5,
            e0: 0.1 + 0.2,
            peak_ratio: 3.85,
            servo_interval: 10,
            ..Summary::unknown(StressPath::Psc)
        }
    }

    /// NaN is written as null, so compare the text.
    fn text(o: &Outcome) -> String {
        match o {
            Outcome::Ok(s) => serde_json::to_string(s).unwrap(),
            Outcome::Failed(f) | Outcome::Interrupted(f) => serde_json::to_string(f).unwrap(),
        }
    }

    #[test]
    fn outcomes_read_back_equal() {
        let d = dir("rt");
        let failure = Failure {
            error: "the run blew up".into(),
            exit_code: 4,
            path: Some(StressPath::Ctc),
            rows_written: 12,
        };
        let stopped = Failure {
            exit_code: 5,
            ..failure.clone()
        };
        for o in [
            Outcome::Ok(Box::new(finished())),
            Outcome::Failed(failure),
            Outcome::Interrupted(stopped),
        ] {
            write_outcome(&d, &o).unwrap();
            let back = read_outcome(&d).unwrap().unwrap();
            assert_eq!(text(&back), text(&o));
            assert_eq!(read_status(&d).unwrap(), Some(o.status()));
        }
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn status_is_written_first_and_the_fields_in_order() {
        let d = dir("order");
        write_outcome(&d, &Outcome::Ok(Box::new(finished()))).unwrap();
        let got = std::fs::read_to_string(d.join(super::super::SUMMARY_FILE)).unwrap();
        let lines: Vec<&str> = got.lines().collect();
        assert_eq!(lines[1], "  \"status\": \"ok\",");
        assert_eq!(lines[2], "  \"path\": \"psc\",");
        assert!(got.contains("\"cn0\": null,"), "{got}");
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_bare_status_and_an_unknown_one() {
        let d = dir("bare");
        let file = d.join(super::super::SUMMARY_FILE);
        std::fs::write(&file, r#"{"status": "failed"}"#).unwrap();
        assert_eq!(
            read_outcome(&d).unwrap(),
            Some(Outcome::Failed(Failure::default()))
        );
        std::fs::write(&file, r#"{"status": "done"}"#).unwrap();
        let e = format!("{:#}", read_status(&d).unwrap_err());
        assert!(e.contains("ok, failed, interrupted"), "{e}");
        std::fs::remove_dir_all(&d).ok();
        assert_eq!(read_status(&d).unwrap(), None);
    }

    #[test]
    fn an_edited_summary_or_a_replaced_series_is_bad_input_and_an_unsealed_one_reads() {
        let d = dir("sealed");
        let series = d.join(super::super::SERIES_FILE);
        std::fs::write(&series, "step,eps1\n0,0\n1,0.001\n").unwrap();
        let o = Outcome::Ok(Box::new(finished()));
        write_outcome(&d, &o).unwrap();
        assert_eq!(text(&read_outcome(&d).unwrap().unwrap()), text(&o));
        let file = d.join(super::super::SUMMARY_FILE);
        let sealed = std::fs::read_to_string(&file).unwrap();
        let bad = |what: &str| {
            let e = read_outcome(&d).unwrap_err();
            assert_eq!(crate::error::class_of(&e), Class::BadInput, "{e:#}");
            assert!(format!("{e:#}").contains(what), "{e:#}");
            assert!(format!("{e:#}").contains("--overwrite"), "{e:#}");
        };
        // One digit of the peak.
        std::fs::write(&file, sealed.replace("3.85", "3.86")).unwrap();
        bad("summary.json was changed after its run");
        // Reformatted but the same values: still the run's.
        let v: serde_json::Value = serde_json::from_str(&sealed).unwrap();
        std::fs::write(&file, serde_json::to_string(&v).unwrap()).unwrap();
        assert_eq!(text(&read_outcome(&d).unwrap().unwrap()), text(&o));
        // The series as written, then cut by a row.
        seal::check_series(&d, b"step,eps1\n0,0\n1,0.001\n").unwrap();
        let e = seal::check_series(&d, b"step,eps1\n0,0\n").unwrap_err();
        assert_eq!(crate::error::class_of(&e), Class::BadInput, "{e:#}");
        assert!(
            format!("{e:#}").contains("series.csv is not the series"),
            "{e:#}"
        );
        assert!(format!("{e:#}").contains("--overwrite"), "{e:#}");
        // A summary without seals (an older triax's) reads as it is.
        let mut old = v.clone();
        old.as_object_mut().unwrap().remove(seal::DIGEST);
        std::fs::write(&file, old.to_string()).unwrap();
        assert_eq!(text(&read_outcome(&d).unwrap().unwrap()), text(&o));
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_finished_run_relabelled_in_its_identity_is_bad_input() {
        // identity.json and config.toml edited alike (friction 0.5 to 0.4) passed every check:
        // the report, `--resume` and a study took the run made at 0.5 for one at 0.4.
        let d = dir("relabelled");
        let id = d.join(super::super::IDENTITY_FILE);
        std::fs::write(&id, "{\"material.friction\": \"0.5\"}\n").unwrap();
        let o = Outcome::Ok(Box::new(finished()));
        write_outcome(&d, &o).unwrap();
        assert_eq!(text(&read_outcome(&d).unwrap().unwrap()), text(&o));
        let bad = |what: &str| {
            let e = read_outcome(&d).unwrap_err();
            assert_eq!(crate::error::class_of(&e), Class::BadInput, "{e:#}");
            assert!(format!("{e:#}").contains(what), "{e:#}");
            assert!(format!("{e:#}").contains("--overwrite"), "{e:#}");
        };
        std::fs::write(&id, "{\"material.friction\": \"0.4\"}\n").unwrap();
        bad("identity.json was changed after its run");
        std::fs::remove_file(&id).unwrap();
        bad("identity.json is gone");
        std::fs::write(&id, "{\"material.friction\": \"0.5\"}\n").unwrap();
        assert_eq!(text(&read_outcome(&d).unwrap().unwrap()), text(&o));
        std::fs::remove_dir_all(&d).ok();
    }

    /// Every key of summary.json, nested ones by their own name, where `docs/method.md` names it
    /// (as a whole word): a field added without its line there fails here.
    #[test]
    fn every_summary_key_is_documented_in_method_md() {
        fn keys(v: &serde_json::Value, out: &mut Vec<String>) {
            if let serde_json::Value::Object(m) = v {
                for (k, v) in m {
                    out.push(k.clone());
                    keys(v, out);
                }
            }
        }
        let doc = include_str!("../../docs/method.md");
        let named = |k: &str| {
            doc.match_indices(k).any(|(i, _)| {
                let word = |c: Option<char>| c.is_some_and(|c| c.is_alphanumeric() || c == '_');
                !word(doc[..i].chars().next_back()) && !word(doc[i + k.len()..].chars().next())
            })
        };
        let mut all = vec!["status".to_string()];
        keys(
            &serde_json::to_value(Summary::unknown(StressPath::Ctc)).unwrap(),
            &mut all,
        );
        let missing: Vec<&String> = all.iter().filter(|k| !named(k)).collect();
        assert!(
            missing.is_empty(),
            "summary.json keys not in docs/method.md: {missing:?}"
        );
    }
}
