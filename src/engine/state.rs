//! The full dynamical state an engine starts from and hands back.

use crate::cell::Cell;

/// Spring history of one contact, carried through sample files and engine handovers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactHistory {
    pub i: u32,
    pub j: u32,
    /// Tangential force on `i` (N).
    pub ft: [f64; 3],
    /// Rolling spring (N), whose moment on `i` is R* n × fr (`crate::rolling_draft`); zero
    /// without rolling resistance. The same for (j, i): swapping the pair turns n and ω_i − ω_j.
    pub fr: [f64; 3],
}

/// Full dynamical state, engine-agnostic (f64). Positions are reduced coordinates in [0,1)³.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub cell: Cell,
    pub radius: Vec<f64>,
    pub pos: Vec<[f64; 3]>,
    /// Velocity relative to the affine field (m/s).
    pub vel: Vec<[f64; 3]>,
    /// Angular velocity (rad/s).
    pub omega: Vec<[f64; 3]>,
    /// Open contacts with their tangential springs, sorted by (i, j), i < j.
    pub contacts: Vec<ContactHistory>,
}

impl State {
    pub fn len(&self) -> usize {
        self.radius.len()
    }
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }
    pub fn solid_volume(&self) -> f64 {
        self.radius
            .iter()
            .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
            .sum()
    }
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().cloned().fold(0.0, f64::max)
    }
}

/// What the micromechanical readings read of a state (`measure::micro`): the cell, the radii, the
/// positions and the contacts with their tangential springs. It leaves out the velocities, the
/// spins and the rolling springs (every contact's `fr` is zero), so that a GPU engine downloads
/// less at each series row (`Batch::network`).
#[derive(Clone, Debug, PartialEq)]
pub struct Network {
    pub cell: Cell,
    pub radius: Vec<f64>,
    /// Reduced coordinates in [0,1)³.
    pub pos: Vec<[f64; 3]>,
    /// Open contacts sorted by (i, j), i < j, `fr` zero.
    pub contacts: Vec<ContactHistory>,
}

impl From<State> for Network {
    fn from(s: State) -> Self {
        Network {
            cell: s.cell,
            radius: s.radius,
            pos: s.pos,
            contacts: s
                .contacts
                .into_iter()
                .map(|c| ContactHistory { fr: [0.0; 3], ..c })
                .collect(),
        }
    }
}
