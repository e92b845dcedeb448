//! The `[shear]` section's keys: the confining pressure, strain, output and stress path.
use super::Kind::{Choice, Float};
use super::{below, closed, open, shown, shown_log, Key, NAMES};
use crate::config::units::Quantity::{Fraction, Number, Pressure};

fn controls() -> Vec<&'static str> {
    crate::stress_path::Control::ALL
        .iter()
        .map(|c| c.name())
        .collect()
}

/// The `[shear]` keys, in the table's order.
pub(super) const KEYS: &[Key] = &[
    Key {
        name: "shear.confining_pressure",
        kind: Float,
        quantity: Pressure,
        unit: "Pa",
        range: closed(1.0, 1e9),
        label: "confining pressure σ₃",
        shown: shown("kPa", 1e-3),
        meaning: "Lateral stress σ3 held by the servo (the mean stress of a mean path); more than 10× away from the sample's pressure warns.",
        source: "§4: σ2 = σ3 = 100 kPa (CTC), σ3 = 100 kPa (PSC)",
        example: None,
    },
    Key {
        name: "shear.max_axial_strain",
        kind: Float,
        quantity: Fraction,
        unit: "–",
        range: open(0.0, 0.6),
        label: "strain limit ε₁",
        shown: shown("%", 100.0),
        meaning: "The shear stops at this axial strain ε1, a fraction (0.1 or 10% is 10 %); past 0.3 a cube is squat (set sample.aspect, e.g. [2, 1, 1] to 50 %).",
        source: "Figs. 2 and 4–11: up to ε1 = 10 %",
        example: None,
    },
    Key {
        name: "shear.strain_per_step",
        kind: Float,
        quantity: Fraction,
        unit: "–",
        range: closed(1e-10, 1e-4),
        label: "strain rate",
        shown: shown_log("per step", 1.0),
        meaning: "Axial strain increment per step; at most what the lateral servo follows (10 /s × run.dt) and at most shear.max_axial_strain.",
        source: "§4: \"small strain increment of 0.00002 %\"",
        example: None,
    },
    Key {
        name: "shear.output_interval",
        kind: Float,
        quantity: Fraction,
        unit: "–",
        range: below(1e-6, 0.5),
        label: "output interval Δε₁",
        shown: shown("%", 100.0),
        meaning: "Axial strain between two rows of series.csv, at most shear.max_axial_strain.",
        source: "not in the paper",
        example: None,
    },
    Key {
        name: "shear.di_half_window",
        kind: Float,
        quantity: Fraction,
        unit: "–",
        range: below(1e-6, 0.5),
        label: "DI half window Δε₁",
        shown: shown("%", 100.0),
        meaning: "Half-width in axial strain of the centred difference of the dilatancy index DI = −dεv/dε1.",
        source: "not in the paper",
        example: None,
    },
    Key {
        name: "shear.b",
        kind: Float,
        quantity: Fraction,
        unit: "–",
        range: closed(0.0, 1.0),
        label: "intermediate stress ratio b",
        shown: shown("–", 1.0),
        meaning: "b = (σ2 − σ3)/(σ1 − σ3) held by a path's b axis (tt, custom); no default: a path with a b axis needs it, the others ignore it.",
        source: "not in the paper",
        example: Some("0.4"),
    },
    Key {
        name: "shear.path.x1",
        kind: Choice(controls),
        quantity: Number,
        unit: "–",
        range: NAMES,
        label: "custom path's x1",
        shown: shown("", 1.0),
        meaning: "What holds axis x1 of path custom ([shear.path]); other paths ignore it.",
        source: "not in the paper",
        example: Some("\"compress\""),
    },
    Key {
        name: "shear.path.x2",
        kind: Choice(controls),
        quantity: Number,
        unit: "–",
        range: NAMES,
        label: "custom path's x2",
        shown: shown("", 1.0),
        meaning: "What holds axis x2 of path custom.",
        source: "not in the paper",
        example: Some("\"b\""),
    },
    Key {
        name: "shear.path.x3",
        kind: Choice(controls),
        quantity: Number,
        unit: "–",
        range: NAMES,
        label: "custom path's x3",
        shown: shown("", 1.0),
        meaning: "What holds axis x3 of path custom.",
        source: "not in the paper",
        example: Some("\"confined\""),
    },
];
