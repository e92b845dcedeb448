//! The `[material]` section: its config struct with the paper's defaults, and its keys (the
//! contact law, its stiffnesses, damping and rolling resistance) side by side, so that a contact
//! sub-model's parameter is one field and one key in one file.
use super::Kind::{Choice, Float};
use super::{above, below, closed, shown, shown_log, Key, NAMES};
use crate::config::units::Quantity::{Coefficient, Density, Fraction, Number, Pressure, Stiffness};
use crate::config::PAPER_DAMPING;
use crate::contact::damping::DampingModel;
use crate::contact::normal::NormalModel;
use crate::contact::rolling::RollingModel;
use crate::contact::tangential::TangentialModel;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialConfig {
    /// Normal contact stiffness kn (N/m). Paper Table 1: 1e6.
    pub kn: f64,
    /// Tangential contact stiffness kt (N/m). Paper Table 1: 1e6.
    pub kt: f64,
    /// Particle density (kg/m³). Paper Table 1: 2650.
    pub density: f64,
    /// Interparticle friction during shear (–). Paper Table 1: 0.5.
    pub friction: f64,
    /// Viscous body damping, fraction of critical, translation and rotation (–). Paper Table 1: 0.05.
    pub damping: f64,
    /// The contact law's sub-models and the elastic constants some of them need (`contact`):
    /// each left out of the config's TOML at its default (the paper's linear law, no constants),
    /// so that a config of the paper's law embeds the text it did before the keys existed.
    /// Normal model (`contact::normal`). Default: linear (kn).
    #[serde(skip_serializing_if = "crate::names::is_default")]
    pub normal: NormalModel,
    /// Tangential model (`contact::tangential`). Default: linear (kt).
    #[serde(skip_serializing_if = "crate::names::is_default")]
    pub tangential: TangentialModel,
    /// Young's modulus E of the spheres (Pa), for the Hertzian models; no default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub young_modulus: Option<f64>,
    /// Poisson's ratio ν of the spheres (–), for the Hertzian models; no default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub poisson_ratio: Option<f64>,
    /// Contact damping (`contact::damping`). Default: none (the body damping alone).
    #[serde(skip_serializing_if = "crate::names::is_default")]
    pub contact_damping: DampingModel,
    /// Coefficient of restitution of a head-on impact (–), for the contact dashpot; no default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub restitution: Option<f64>,
    /// Rolling resistance (`contact::rolling`), of every contact law the config makes: the
    /// shear's (and a frictional preparation's). Default none, the paper's;
    /// left out of the TOML then, and the three below at their defaults, so that a config without
    /// rolling resistance writes the text (and a sample or checkpoint the bytes) it did before.
    #[serde(skip_serializing_if = "crate::names::is_default")]
    pub rolling: RollingModel,
    /// Rolling friction μr (–) of `epsd`: moment cap μr·R*·fn. Default 0.1, in (0, 1].
    #[serde(skip_serializing_if = "is_default_rolling_friction")]
    pub rolling_friction: f64,
    /// β (–) of the rolling spring k_r = β·μr²·kn (N/m) of `epsd`. Default 2.25 (Ai et al. 2011),
    /// in [0.01, 10].
    #[serde(skip_serializing_if = "is_default_rolling_spring")]
    pub rolling_spring: f64,
    /// Rolling dashpot η_r of `epsd`, fraction of critical (–). Default 0.3 (Ai et al. 2011), in
    /// [0, 1).
    #[serde(skip_serializing_if = "is_default_rolling_damping")]
    pub rolling_damping: f64,
}

const DEFAULT_ROLLING_FRICTION: f64 = 0.1;
const DEFAULT_ROLLING_SPRING: f64 = 2.25;
const DEFAULT_ROLLING_DAMPING: f64 = 0.3;

fn is_default_rolling_friction(v: &f64) -> bool {
    *v == DEFAULT_ROLLING_FRICTION
}
fn is_default_rolling_spring(v: &f64) -> bool {
    *v == DEFAULT_ROLLING_SPRING
}
fn is_default_rolling_damping(v: &f64) -> bool {
    *v == DEFAULT_ROLLING_DAMPING
}

impl MaterialConfig {
    /// The keys a config's TOML leaves out at their defaults (the contact law's sub-models and
    /// the rolling keys, so that a config of the paper's law reads as it did before they existed),
    /// with this config's values: what `triax config` shows for them (of the default config) and
    /// `triax config --check` compares. A key without a default (an `Option`) is not here.
    pub(in crate::config) fn left_out(&self) -> Vec<(&'static str, toml::Value)> {
        let m = self;
        vec![
            ("normal", m.normal.name().into()),
            ("tangential", m.tangential.name().into()),
            ("contact_damping", m.contact_damping.name().into()),
            ("rolling", m.rolling.name().into()),
            ("rolling_friction", m.rolling_friction.into()),
            ("rolling_spring", m.rolling_spring.into()),
            ("rolling_damping", m.rolling_damping.into()),
        ]
    }
}

impl Default for MaterialConfig {
    fn default() -> Self {
        MaterialConfig {
            kn: 1.0e6,
            kt: 1.0e6,
            density: 2650.0,
            friction: 0.5,
            damping: PAPER_DAMPING,
            normal: NormalModel::default(),
            tangential: TangentialModel::default(),
            young_modulus: None,
            poisson_ratio: None,
            contact_damping: DampingModel::default(),
            restitution: None,
            rolling: RollingModel::None,
            rolling_friction: DEFAULT_ROLLING_FRICTION,
            rolling_spring: DEFAULT_ROLLING_SPRING,
            rolling_damping: DEFAULT_ROLLING_DAMPING,
        }
    }
}

/// The paper's `[material]` keys, in the table's order.
pub(super) const KEYS: &[Key] = &[
    Key {
        name: "material.kn",
        kind: Float,
        quantity: Stiffness,
        unit: "N/m",
        range: closed(1.0, 1e12),
        label: "normal stiffness kₙ",
        shown: shown_log("N/m", 1.0),
        meaning: "Normal contact stiffness of the linear contact law.",
        source: "Table 1: normal stiffness",
        example: None,
    },
    Key {
        name: "material.kt",
        kind: Float,
        quantity: Stiffness,
        unit: "N/m",
        range: closed(1.0, 1e12),
        label: "tangential stiffness kₜ",
        shown: shown_log("N/m", 1.0),
        meaning: "Tangential contact stiffness.",
        source: "Table 1: tangential stiffness",
        example: None,
    },
    Key {
        name: "material.density",
        kind: Float,
        quantity: Density,
        unit: "kg/m³",
        range: closed(1.0, 1e12),
        label: "density ρ",
        shown: shown("kg/m³", 1.0),
        meaning: "Particle density (scaled densities allowed).",
        source: "Table 1: particle density",
        example: None,
    },
    Key {
        name: "material.friction",
        kind: Float,
        quantity: Coefficient,
        unit: "–",
        range: closed(0.0, 10.0),
        label: "μ",
        shown: shown("–", 1.0),
        meaning: "Interparticle friction coefficient μ = tan φμ during shear (a coefficient, not an angle; above 1.5 warns).",
        source: "Table 1: interparticle friction during shear; §3: zero while preparing",
        example: None,
    },
    Key {
        name: "material.damping",
        kind: Float,
        quantity: Fraction,
        unit: "–",
        range: below(0.0, 1.0),
        label: "damping",
        shown: shown("–", 1.0),
        meaning: "Viscous body damping, fraction of critical: 2√(m kn) on translation, 2r√(I kt) on rotation (the Hertzian models' stiffnesses at an overlap of 1 % of the radius).",
        source: "Table 1 and §2: body damping",
        example: None,
    },
];

/// The contact-law and rolling keys, added after `[shear]`'s (new keys go at the end).
pub(super) const LAW: &[Key] = &[
    Key {
        name: "material.normal",
        kind: Choice(NormalModel::names),
        quantity: Number,
        unit: "–",
        range: NAMES,
        label: "normal contact model",
        shown: shown("", 1.0),
        meaning: "Normal contact force: linear, the paper's spring fn = kn δ (material.kn); hertz, Hertz's elastic spheres fn = (4/3) E* √r* δ^(3/2) with E* = E/(2(1 − ν²)) and r* = ri rj/(ri + rj) (needs material.young_modulus and material.poisson_ratio).",
        source: "Table 1: linear contact law",
        example: None,
    },
    Key {
        name: "material.tangential",
        kind: Choice(TangentialModel::names),
        quantity: Number,
        unit: "–",
        range: NAMES,
        label: "tangential contact model",
        shown: shown("", 1.0),
        meaning: "Stiffness of the incremental tangential spring (capped at μ fn): linear, the paper's kt (material.kt); mindlin, Mindlin's kt = 8 G* √(r* δ) with G* = E/(4(1 + ν)(2 − ν)) (needs material.young_modulus and material.poisson_ratio).",
        source: "Table 1: linear contact law",
        example: None,
    },
    Key {
        name: "material.young_modulus",
        kind: Float,
        quantity: Pressure,
        unit: "Pa",
        range: closed(1e3, 1e13),
        label: "Young's modulus E",
        shown: shown_log("Pa", 1.0),
        meaning: "Young's modulus of the spheres, for the Hertzian models; no default: a model that needs it refuses a config without it.",
        source: "not in the paper",
        example: Some("7e10"),
    },
    Key {
        name: "material.poisson_ratio",
        kind: Float,
        quantity: Number,
        unit: "–",
        range: closed(0.0, 0.5),
        label: "Poisson's ratio ν",
        shown: shown("–", 1.0),
        meaning: "Poisson's ratio of the spheres, for the Hertzian models; no default: a model that needs it refuses a config without it.",
        source: "not in the paper",
        example: Some("0.25"),
    },
    Key {
        name: "material.contact_damping",
        kind: Choice(DampingModel::names),
        quantity: Number,
        unit: "–",
        range: NAMES,
        label: "contact damping",
        shown: shown("", 1.0),
        meaning: "Dashpot in each contact: none, the paper's (its damping is the body damping, material.damping); restitution, a viscoelastic dashpot η = α √(m* fn/δ) that gives a head-on impact the restitution material.restitution at any speed (the body damping still acts: set material.damping = 0 for the dashpot alone).",
        source: "Table 1 and §2: body damping",
        example: None,
    },
    Key {
        name: "material.restitution",
        kind: Float,
        quantity: Number,
        unit: "–",
        range: closed(0.01, 1.0),
        label: "restitution e",
        shown: shown("–", 1.0),
        meaning: "Coefficient of restitution of a head-on impact, for the contact dashpot; no default: a dashpot that needs it refuses a config without it.",
        source: "not in the paper",
        example: Some("0.5"),
    },
    // Rolling resistance (`contact::rolling`): at the end, the docs group keys by section.
    Key {
        name: "material.rolling",
        kind: Choice(RollingModel::names),
        quantity: Number,
        unit: "–",
        range: NAMES,
        label: "rolling resistance",
        shown: shown("", 1.0),
        meaning: "Rolling resistance between spheres during the shear: none (the paper's) or epsd, an elastic-plastic spring-dashpot whose moment is capped at μr·R*·fn (Iwashita & Oda 1998; Ai et al. 2011 type C).",
        source: "not in the paper",
        example: None,
    },
    Key {
        name: "material.rolling_friction",
        kind: Float,
        quantity: Coefficient,
        unit: "–",
        range: above(0.0, 1.0),
        label: "μr",
        shown: shown("–", 1.0),
        meaning: "Rolling friction coefficient μr of rolling = \"epsd\": the rolling moment is at most μr·R*·fn, R* = r_i r_j/(r_i + r_j).",
        source: "not in the paper (Ai et al. 2011: μr)",
        example: None,
    },
    Key {
        name: "material.rolling_spring",
        kind: Float,
        quantity: Coefficient,
        unit: "–",
        range: closed(0.01, 10.0),
        label: "rolling stiffness factor β",
        shown: shown("–", 1.0),
        meaning: "Rolling spring of rolling = \"epsd\" as β in k_r = β·μr²·kn (N/m), a moment stiffness k_r·R*² (N·m/rad); Ai et al.'s is β = 2.25.",
        source: "not in the paper (Ai et al. 2011: k_r = 2.25 kn μr² R*²)",
        example: None,
    },
    Key {
        name: "material.rolling_damping",
        kind: Float,
        quantity: Fraction,
        unit: "–",
        range: below(0.0, 1.0),
        label: "rolling damping η_r",
        shown: shown("–", 1.0),
        meaning: "Rolling dashpot of rolling = \"epsd\", fraction of critical for the pair's rolling inertia, off while the moment is on its cap.",
        source: "not in the paper (Ai et al. 2011: η_r = 0.3)",
        example: None,
    },
];
