//! The `[program]` section: a loading program as stages (`[[program.stage]]`) or a built-in
//! program that expands to stages (`program.builtin`). Read by serde (not the key table: its
//! stages are a list); expanded and checked by `protocol::program`. docs/programs.md has the
//! stage table and the built-in programs.

use crate::protocol::program::UntilSpec;
use crate::stress_path::{PathDefinition, StressPath};
use serde::{Deserialize, Serialize};

crate::named! {
    /// A built-in program (`program.builtin`): stages made from the `[program]` parameters.
    pub enum Builtin("built-in program") {
        /// K0 compression: x1 compressed, x2 and x3 at zero strain, to ε1 = `program.strain`.
        K0 = "k0",
        /// CTC to q/p = `program.q_ratio`, unloading (x1 extended) to q = 0, reloading to
        /// `shear.max_axial_strain`.
        UnloadReload = "unload-reload",
        /// Cycles of q between ±`program.amplitude`·p0, drained (σ2 = σ3 confined) or at constant
        /// volume (`program.drained = false`), `program.cycles` of them.
        Cyclic = "cyclic",
        /// Isotropic compression to p = `program.p_max` and extension to `program.p_min`,
        /// `program.cycles` times (x1, x2 and x3 driven alike).
        IsotropicLoop = "isotropic-loop",
        /// CTC to q/p = `program.q_ratio`, then `program.directions` strain probes of
        /// `program.probe_strain` each from that one state (`protocol::program::probes`).
        Probes = "probes",
    }
}

/// `[program]`: stages, or a built-in program and its parameters (each None: its default).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ProgramConfig {
    /// A built-in program (instead of `stage`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub builtin: Option<Builtin>,
    /// The stages, in order (`[[program.stage]]`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stage: Vec<StageSpec>,
    /// The program ends at this many steps whatever its stages say (–). Default 10 000 000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u64>,
    /// `k0`: the axial strain ε1 it compresses to (–). Default `shear.max_axial_strain`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strain: Option<f64>,
    /// `unload-reload`: q/p at which it unloads (–). Default 0.8. `probes`: q/p of the state
    /// probed. Default 0.5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_ratio: Option<f64>,
    /// `cyclic`: the deviator bounds ±amplitude·p0, p0 = `shear.confining_pressure` (–).
    /// Default 0.3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
    /// `cyclic`, `isotropic-loop`: the number of cycles (–). Default 10 (cyclic), 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycles: Option<u32>,
    /// `cyclic`: drained (σ2 = σ3 = p0) or at constant volume (false). Default true.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drained: Option<bool>,
    /// `isotropic-loop`: the mean stresses it turns at (Pa). Default 2 p0 and p0/2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_min: Option<f64>,
    /// `probes`: the number of directions, evenly spread over 360° (–). Default 8.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub directions: Option<u32>,
    /// `probes`: the strain of each probe, |Δε| in the Rendulic plane (–). Default 1e-4.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probe_strain: Option<f64>,
}

/// One `[[program.stage]]`: a leg (a path and where it stops) or a group (`repeat` times its
/// own `[[program.stage.stage]]`). Each setting None: the `[shear]` one.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StageSpec {
    /// A preset path, or `custom` with `axes`. Default: `custom` where `axes` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<StressPath>,
    /// The axes of a custom path (x1, x2, x3: `stress_path::Control`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes: Option<PathDefinition>,
    /// Strain per step of the driven axes (–). Default `shear.strain_per_step`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate: Option<f64>,
    /// Stress of `confined` axes, mean stress of `mean` axes (Pa). Default
    /// `shear.confining_pressure`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confining: Option<f64>,
    /// Stress of `held` axes (Pa). Default the stage's confining stress.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stress: Option<f64>,
    /// b of a `b` axis (–). Default `shear.b`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<f64>,
    /// Where the stage stops.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until: Option<UntilSpec>,
    /// A group: its stages, this many times.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub repeat: Option<u32>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stage: Vec<StageSpec>,
}
