//! The test protocol, engine-agnostic: isotropic compression of the sparse sample in stages with zero
//! friction (paper §3), then CTC or PSC shear from the saved sample (paper §4). The protocol chooses
//! the cell's length rates (through the servo), the stop criteria and the outputs; the engine only
//! integrates.

use crate::config::Config;
use crate::contact::ContactLaw;
use crate::engine::{EngineInfo, EngineSpec, Physics, State, Sums};
use crate::measure::{self, Reference, Row};
use crate::servo::{Axis, Gains, Servo};
use anyhow::{bail, Result};
use std::time::Instant;

/// Largest overlap, relative to the smaller radius, before a run is declared blown up.
const BLOW_UP_OVERLAP: f64 = 0.25;

/// Servo gains of the shear phase in physical time (s), so that a run at another time step keeps
/// the same servo dynamics: proportional time constant 200 µs (longer than the ~100 µs a stress
/// wave needs to cross the cell), integral time 800 µs, largest lateral strain rate 10 /s. At the
/// paper's dt = 1 µs these are 200 steps, 800 steps and 1e-5 per step.
const SHEAR_TAU_S: f64 = 2.0e-4;
const SHEAR_INTEGRAL_S: f64 = 8.0e-4;
const SHEAR_MAX_STRAIN_RATE: f64 = 10.0;

/// The shear servo's gains (see `servo::Gains`) in steps of `dt`.
pub fn shear_gains(dt: f64) -> Gains {
    Gains {
        tau: SHEAR_TAU_S / dt,
        integral: SHEAR_INTEGRAL_S / dt,
        max_strain_per_step: SHEAR_MAX_STRAIN_RATE * dt,
    }
}

pub fn physics(cfg: &Config, friction: f64) -> Physics {
    Physics {
        law: ContactLaw {
            kn: cfg.material.kn,
            kt: cfg.material.kt,
            friction,
        },
        density: cfg.material.density,
        damping: cfg.material.damping,
        dt: cfg.run.dt,
        skin: cfg.run.skin * cfg.sample.d_min,
    }
}

/// Stress path of the shear phase.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Path {
    /// Conventional triaxial compression: σ2 = σ3 = confining pressure.
    Ctc,
    /// Plane-strain compression: ε2 = 0, σ3 = confining pressure.
    Psc,
}

impl Path {
    pub fn name(self) -> &'static str {
        match self {
            Path::Ctc => "ctc",
            Path::Psc => "psc",
        }
    }
}

/// Stop a run that has gone unphysical, with a message that names the cause.
fn check_sane(s: &Sums) -> Result<()> {
    if !s.max_overlap_ratio.is_finite() || s.max_overlap_ratio > BLOW_UP_OVERLAP {
        bail!(
            "the run blew up: an overlap reached {:.3} of a radius (limit {BLOW_UP_OVERLAP}); \
             the time step is too large for the stiffness or the servo is too aggressive",
            s.max_overlap_ratio
        );
    }
    Ok(())
}

/// Proportional time constant of the isotropic servo (steps): no steady drive to follow, so a
/// proportional servo settles exactly; faster than the shear servo since frictionless packings are
/// softer than their affine stiffness suggests.
const PREPARE_TAU: f64 = 30.0;

/// Steps between two progress lines of the isotropic compression.
const PREPARE_LOG_EVERY: u64 = 50_000;

/// What isotropic compression produced.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct PrepareInfo {
    pub e0: f64,
    pub cn0: f64,
    pub stress: [f64; 3],
    pub unbalanced: f64,
    pub steps: u64,
    pub wall_seconds: f64,
    pub backend: String,
    pub device: String,
}

/// Isotropic compression to `prepare.pressure` in stages, friction 0 (paper §3).
pub fn prepare(
    cfg: &Config,
    spec: &EngineSpec,
    initial: &State,
    log: &dyn Fn(&str),
) -> Result<(State, PrepareInfo)> {
    let p = &cfg.prepare;
    let phys = Physics {
        damping: p.damping,
        ..physics(cfg, 0.0)
    };
    let mut engine = spec.create(initial, phys)?;
    let info = engine.info();
    log(&format!(
        "prepare: {} spheres on {} ({})",
        initial.len(),
        info.backend,
        info.device
    ));
    let gains = Gains {
        tau: PREPARE_TAU,
        integral: 0.0,
        max_strain_per_step: p.max_strain_per_step,
    };
    let interval = cfg.run.servo_interval;
    let start = Instant::now();
    let mut steps = 0u64;
    let n = initial.len();
    let mut last = engine.sums()?;
    let mut last_cell = engine.cell();
    // Readbacks in flight (at most one beyond the sums in hand: see `shear`).
    let mut inflight = 0usize;
    for &fraction in &p.stages {
        let target = fraction * p.pressure;
        let mut servo = Servo::new([Axis::Stress(target); 3], gains, engine.cell().length);
        let mut holding = false;
        loop {
            let cell = last_cell;
            let sig = measure::diag(&measure::stress(&last, &cell));
            let off = sig
                .iter()
                .map(|s| ((s - target) / target).abs())
                .fold(0.0, f64::max);
            let within = off <= p.stress_tolerance;
            // Hold the cell still once the stresses are well inside the tolerance, so that damping
            // can bring the packing to rest instead of the servo stirring it; resume when they leave.
            holding = if holding {
                within
            } else {
                off <= 0.5 * p.stress_tolerance
            };
            // Intermediate stages only need their stress: equilibrium is demanded of the final one.
            let last_stage = fraction == *p.stages.last().unwrap();
            let settled = !last_stage || measure::unbalanced(&last, n) <= p.unbalanced_tolerance;
            if within && settled && inflight > 0 {
                // Decided on sums one interval old: confirm on the newest state, which is the one
                // that gets saved.
                while inflight > 0 {
                    (last, last_cell) = engine.take_sums()?;
                    inflight -= 1;
                }
                check_sane(&last)?;
                continue;
            }
            if within && settled {
                log(&format!(
                    "prepare: stage {:.0} kPa reached after {} steps (e = {:.4}, cn = {:.3})",
                    target / 1e3,
                    steps,
                    cell.volume() / initial.solid_volume() - 1.0,
                    2.0 * last.n_contacts as f64 / n as f64
                ));
                break;
            }
            if steps >= p.max_steps {
                bail!(
                    "prepare did not converge within prepare.max_steps = {} (stresses {:.1?} kPa, target {:.1} kPa, unbalanced {:.2e})",
                    p.max_steps,
                    sig.map(|s| s / 1e3),
                    target / 1e3,
                    measure::unbalanced(&last, n)
                );
            }
            if steps % PREPARE_LOG_EVERY == 0 && steps > 0 {
                log(&format!(
                    "prepare: step {steps}: σ = {:.2?} kPa (target {:.0}), unbalanced {:.2e}, e = {:.4}, cn = {:.3}",
                    sig.map(|s| s / 1e3),
                    target / 1e3,
                    measure::unbalanced(&last, n),
                    cell.volume() / initial.solid_volume() - 1.0,
                    2.0 * last.n_contacts as f64 / n as f64
                ));
            }
            let rate = if holding {
                [0.0; 3]
            } else {
                servo.update(
                    sig,
                    measure::stiffness(&last, &cell),
                    cell.length,
                    interval,
                    cfg.run.dt,
                )
            };
            engine.advance(interval, rate)?;
            engine.request_sums()?;
            inflight += 1;
            steps += interval as u64;
            if inflight > 1 {
                (last, last_cell) = engine.take_sums()?;
                inflight -= 1;
                check_sane(&last)?;
            }
        }
    }
    let state = engine.state()?;
    let cell = engine.cell();
    let info = PrepareInfo {
        e0: cell.volume() / state.solid_volume() - 1.0,
        cn0: 2.0 * last.n_contacts as f64 / n as f64,
        stress: measure::diag(&measure::stress(&last, &cell)),
        unbalanced: measure::unbalanced(&last, n),
        steps,
        wall_seconds: start.elapsed().as_secs_f64(),
        backend: info.backend,
        device: info.device,
    };
    Ok((state, info))
}

/// The outcome of one shear run.
pub struct ShearResult {
    pub rows: Vec<Row>,
    pub summary: Summary,
}

/// summary.json.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    pub path: Path,
    pub backend: String,
    pub device: String,
    pub threads: usize,
    pub particles: usize,
    pub steps: u64,
    pub wall_seconds: f64,
    pub particle_steps_per_second: f64,
    pub e0: f64,
    pub cn0: f64,
    pub peak_ratio: f64,
    pub eps1_at_peak: f64,
    pub b_at_peak: f64,
    pub ratio_at_end: f64,
    pub b_at_end: f64,
    pub eps1_end: f64,
    /// Mean and largest |σ_k − target| over the servo-held axes, from ε1 = 0.5 % on (Pa).
    pub servo_mean_dev_pa: f64,
    pub servo_max_dev_pa: f64,
    /// Largest |σ_ij|, i ≠ j, relative to the mean stress: the cell stays principal-aligned.
    pub max_offdiag_stress_ratio: f64,
    pub servo_interval: u32,
    pub bytes_per_particle: f64,
}

/// Axial strain from which the servo deviation is measured: the start-up transient is excluded.
pub const SERVO_MEASURED_FROM: f64 = 0.005;

/// Shear a prepared sample along `path` to `shear.max_axial_strain` (paper §4).
pub fn shear(
    cfg: &Config,
    spec: &EngineSpec,
    sample: &State,
    path: Path,
    log: &dyn Fn(&str),
    progress: &dyn Fn(f64),
) -> Result<ShearResult> {
    let sh = &cfg.shear;
    let mut engine = spec.create(sample, physics(cfg, cfg.material.friction))?;
    let info: EngineInfo = engine.info();
    log(&format!(
        "shear {}: {} spheres on {} ({})",
        path.name(),
        sample.len(),
        info.backend,
        info.device
    ));
    let n = sample.len();
    let pc = sh.confining_pressure;
    let axes = match path {
        Path::Ctc => [
            Axis::Strain(sh.strain_per_step),
            Axis::Stress(pc),
            Axis::Stress(pc),
        ],
        Path::Psc => [
            Axis::Strain(sh.strain_per_step),
            Axis::Strain(0.0),
            Axis::Stress(pc),
        ],
    };
    let length0 = sample.cell.length;
    let mut servo = Servo::new(axes, shear_gains(cfg.run.dt), length0);
    let reference = Reference {
        length0,
        solid_volume: sample.solid_volume(),
        particles: n,
    };
    let interval = cfg.run.servo_interval;
    let total_steps = (sh.max_axial_strain / sh.strain_per_step).round() as u64;
    let per_output = ((sh.output_interval / sh.strain_per_step).round() as u64).max(1);
    let dt = cfg.run.dt;

    let mut rows = Vec::new();
    let mut dev_sum = 0.0;
    let mut dev_max: f64 = 0.0;
    let mut dev_count = 0u64;
    let mut offdiag: f64 = 0.0;
    let sums = engine.sums()?;
    let e0 = sample.cell.volume() / sample.solid_volume() - 1.0;
    let cn0 = 2.0 * sums.n_contacts as f64 / n as f64;
    rows.push(reference.row(0, 0.0, &sums, &engine.cell()));
    let start = Instant::now();
    // The servo sets interval k + 2 from the sums after interval k: interval k + 1 is already
    // queued when those are read, so a GPU never idles while the host runs the servo. The delay,
    // one servo interval (10 steps by default), is small against the servo's time constant
    // (200 µs = 200 steps, see `shear_gains`); both engines run exactly this loop.
    let mut cell = engine.cell();
    let mut rate = servo.update(
        measure::diag(&measure::stress(&sums, &cell)),
        measure::stiffness(&sums, &cell),
        cell.length,
        interval,
        dt,
    );
    let mut submitted = 0u64;
    // Step counts of the readbacks in flight, oldest first.
    let mut inflight = std::collections::VecDeque::new();
    let mut step = 0u64;
    loop {
        // Queue the next interval, never past an output row: a batch ends on the next multiple of
        // `per_output`.
        if submitted < total_steps {
            let next_out = (submitted / per_output + 1) * per_output;
            let batch = (interval as u64)
                .min(next_out - submitted)
                .min(total_steps - submitted) as u32;
            engine.advance(batch, rate)?;
            engine.request_sums()?;
            submitted += batch as u64;
            inflight.push_back(submitted);
            if inflight.len() < 2 && submitted < total_steps {
                continue;
            }
        }
        let Some(at) = inflight.pop_front() else {
            break;
        };
        let sums;
        (sums, cell) = engine.take_sums()?;
        step = at;
        check_sane(&sums)?;
        if step % per_output == 0 || step == total_steps {
            rows.push(reference.row(step, step as f64 * dt, &sums, &cell));
            progress(step as f64 / total_steps as f64);
        }
        let sig_t = measure::stress(&sums, &cell);
        let sig = measure::diag(&sig_t);
        let eps1 = (length0[0] - cell.length[0]) / length0[0];
        if eps1 >= SERVO_MEASURED_FROM {
            for (k, a) in servo.axes().iter().enumerate() {
                if let Axis::Stress(target) = a {
                    let d = (sig[k] - target).abs();
                    dev_sum += d;
                    dev_max = dev_max.max(d);
                    dev_count += 1;
                }
            }
        }
        let p_mean = (sig[0] + sig[1] + sig[2]) / 3.0;
        offdiag = offdiag.max(
            sig_t[0][1]
                .abs()
                .max(sig_t[0][2].abs())
                .max(sig_t[1][2].abs())
                / p_mean,
        );
        rate = servo.update(
            sig,
            measure::stiffness(&sums, &cell),
            cell.length,
            interval,
            dt,
        );
    }
    let wall = start.elapsed().as_secs_f64();
    let half = (sh.di_half_window / sh.output_interval).round() as usize;
    measure::fill_dilatancy(&mut rows, half);

    let peak = rows
        .iter()
        .filter(|r| r.ratio.is_finite())
        .max_by(|a, b| a.ratio.total_cmp(&b.ratio))
        .cloned()
        .unwrap_or_else(|| rows[0].clone());
    let end = rows.last().unwrap();
    let summary = Summary {
        path,
        backend: info.backend,
        device: info.device,
        threads: info.threads,
        particles: n,
        steps: step,
        wall_seconds: wall,
        particle_steps_per_second: (n as f64 * step as f64) / wall,
        e0,
        cn0,
        peak_ratio: peak.ratio,
        eps1_at_peak: peak.eps1,
        b_at_peak: peak.b,
        ratio_at_end: end.ratio,
        b_at_end: end.b,
        eps1_end: end.eps1,
        servo_mean_dev_pa: if dev_count > 0 {
            dev_sum / dev_count as f64
        } else {
            f64::NAN
        },
        servo_max_dev_pa: if dev_count > 0 { dev_max } else { f64::NAN },
        max_offdiag_stress_ratio: offdiag,
        servo_interval: interval,
        bytes_per_particle: engine.bytes_per_particle(),
    };
    Ok(ShearResult { rows, summary })
}
