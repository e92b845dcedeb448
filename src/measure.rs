//! Measurements of the paper's figures 2–12 from an engine's sums, engine-agnostic.

use crate::cell::Cell;
use crate::engine::Sums;

/// One row of series.csv (SI units, compression positive, engineering strains from the start of shear).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Row {
    pub step: u64,
    pub time: f64,
    pub eps1: f64,
    pub eps2: f64,
    pub eps3: f64,
    pub epsv: f64,
    pub s1: f64,
    pub s2: f64,
    pub s3: f64,
    pub ratio: f64,
    pub b: f64,
    pub di: f64,
    pub void_ratio: f64,
    pub cn: f64,
    pub n_contacts: u64,
    pub sliding_fraction: f64,
    pub h11: f64,
    pub h22: f64,
    pub h33: f64,
    pub hs11: f64,
    pub hs22: f64,
    pub hs33: f64,
    pub hw11: f64,
    pub hw22: f64,
    pub hw33: f64,
    pub kinetic_energy: f64,
    pub unbalanced: f64,
}

/// Love–Weber stress σ_ij = (1/V) Σ_c f_i l_j (Pa).
pub fn stress(s: &Sums, cell: &Cell) -> [[f64; 3]; 3] {
    let v = cell.volume();
    s.force_branch.map(|r| r.map(|x| x / v))
}

pub fn diag(m: &[[f64; 3]; 3]) -> [f64; 3] {
    [m[0][0], m[1][1], m[2][2]]
}

/// Affine stiffness along each axis (Pa per unit strain).
pub fn stiffness(s: &Sums, cell: &Cell) -> [f64; 3] {
    s.stiffness.map(|k| k / cell.volume())
}

/// Mean normal stress p = (σ1 + σ2 + σ3)/3.
pub fn mean(s: [f64; 3]) -> f64 {
    (s[0] + s[1] + s[2]) / 3.0
}

/// Void ratio e = V/V_solid − 1.
pub fn void_ratio(cell: &Cell, solid_volume: f64) -> f64 {
    cell.volume() / solid_volume - 1.0
}

/// Coordination number 2Nc/N over all particles (the paper's definition).
pub fn coordination(n_contacts: u64, particles: usize) -> f64 {
    2.0 * n_contacts as f64 / particles as f64
}

/// Below this |σ1 − σ3|, relative to the mean stress, b is a ratio of two noise terms (the isotropic
/// start of shear) and is reported as undefined.
pub const B_UNDEFINED_BELOW: f64 = 0.01;

/// b = (σ2 − σ3)/(σ1 − σ3) (eq. 3); NaN while σ1 − σ3 is within `B_UNDEFINED_BELOW` of the mean
/// stress, which includes σ1 = σ3.
pub fn b_value(s: [f64; 3]) -> f64 {
    let p = mean(s);
    if (s[0] - s[2]).abs() <= B_UNDEFINED_BELOW * p.abs() || s[0] == s[2] {
        f64::NAN
    } else {
        (s[1] - s[2]) / (s[0] - s[2])
    }
}

/// Unbalanced-force ratio: mean |net contact force on a particle| / mean contact normal force.
pub fn unbalanced(s: &Sums, particles: usize) -> f64 {
    if s.n_contacts == 0 {
        return f64::INFINITY;
    }
    (s.sum_net_force / particles as f64) / (s.sum_normal_force / s.n_contacts as f64)
}

/// Fabric tensor normalised by the total contact count (eqs. 4, 6, 7).
pub fn fabric(f: &[[f64; 3]; 3], n_contacts: u64) -> [[f64; 3]; 3] {
    let nc = n_contacts.max(1) as f64;
    f.map(|r| r.map(|x| x / nc))
}

/// Everything known about the reference state of the phase.
pub struct Reference {
    pub length0: [f64; 3],
    pub solid_volume: f64,
    pub particles: usize,
}

impl Reference {
    pub fn row(&self, step: u64, time: f64, s: &Sums, cell: &Cell) -> Row {
        let eps: [f64; 3] =
            std::array::from_fn(|k| (self.length0[k] - cell.length[k]) / self.length0[k]);
        let v0 = self.length0.iter().product::<f64>();
        let sig = diag(&stress(s, cell));
        let h = diag(&fabric(&s.fabric, s.n_contacts));
        let hs = diag(&fabric(&s.fabric_strong, s.n_contacts));
        let hw = diag(&fabric(&s.fabric_weak, s.n_contacts));
        let nc = s.n_contacts as f64;
        Row {
            step,
            time,
            eps1: eps[0],
            eps2: eps[1],
            eps3: eps[2],
            epsv: (v0 - cell.volume()) / v0,
            s1: sig[0],
            s2: sig[1],
            s3: sig[2],
            ratio: sig[0] / sig[2],
            b: b_value(sig),
            di: f64::NAN,
            void_ratio: void_ratio(cell, self.solid_volume),
            cn: coordination(s.n_contacts, self.particles),
            n_contacts: s.n_contacts,
            sliding_fraction: if nc > 0.0 {
                s.n_sliding as f64 / nc
            } else {
                0.0
            },
            h11: h[0],
            h22: h[1],
            h33: h[2],
            hs11: hs[0],
            hs22: hs[1],
            hs33: hs[2],
            hw11: hw[0],
            hw22: hw[1],
            hw33: hw[2],
            kinetic_energy: s.kinetic_energy,
            unbalanced: unbalanced(s, self.particles),
        }
    }
}

/// Dilatancy index DI = −dεv/dε1 by a centred difference over ±`half` rows (NaN where the window
/// leaves the series).
pub fn fill_dilatancy(rows: &mut [Row], half: usize) {
    let n = rows.len();
    for k in 0..n {
        rows[k].di = if half == 0 || k < half || k + half >= n {
            f64::NAN
        } else {
            let (a, b) = (&rows[k - half], &rows[k + half]);
            -(b.epsv - a.epsv) / (b.eps1 - a.eps1)
        };
    }
}
