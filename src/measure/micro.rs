//! Micromechanical readings of one contact network, computed on the host from a downloaded
//! `Network` (the same data for both engines): the anisotropies of the stress–force–fabric
//! relation, the strong and weak partial stresses, the mechanical coordination number and the
//! distribution of the normal forces. None of them is in the paper; they explain its Fig. 12.
//!
//! Forces are those of the contact law at the state's positions (`ContactLaw::normal_force`,
//! the spring's tangential force), as the VTU writer draws them: one step later than the
//! engine's sums, so the host stress differs from the row's by a step's change (≲ 0.1 %).

use crate::contact::ContactLaw;
use crate::engine::{ContactHistory, Network};
use crate::records::{MicroSummary, Row};
use glam::{DMat3, DVec3};

/// Bins of the normal-force pdf: fn/⟨fn⟩ in [k w, (k + 1) w), k = 0 … `PDF_BINS` − 1.
pub const PDF_BINS: usize = 20;
/// Width of one bin of fn/⟨fn⟩ (–): the pdf covers 0 … 5 ⟨fn⟩, the rest is `Micro::fn_tail`.
pub const PDF_BIN_WIDTH: f64 = 0.25;

/// The micromechanical reading of one state (see the module's text for the forces).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Micro {
    /// Anisotropies of contact normals, mean normal force and tangential force (–), each
    /// √(3/2) a:ŝ, its tensor projected on the unit deviator ŝ of the stress (see `anisotropy`).
    pub a_c: f64,
    pub a_n: f64,
    pub a_t: f64,
    /// Mean stress p, deviator q of the host's Love–Weber stress (Pa).
    pub p: f64,
    pub q: f64,
    /// q/p of the partial stresses of the strong (fn > ⟨fn⟩) and weak (fn ≤ ⟨fn⟩) contacts,
    /// each over its own mean stress (–).
    pub qp_strong: f64,
    pub qp_weak: f64,
    /// The weak network's share of the deviator, σ'_w : σ' / σ' : σ' (–; the strong one's is
    /// 1 minus it).
    pub weak_share: f64,
    /// Fraction of the contacts with fn > ⟨fn⟩ (–).
    pub strong_fraction: f64,
    /// Mechanical coordination number 2 N'c / N' without rattlers (`super::rattlers`, Thornton
    /// 2000), and the fraction of spheres that are rattlers (–).
    pub cn_mech: f64,
    pub rattler_fraction: f64,
    /// pdf of fn/⟨fn⟩ (per unit of fn/⟨fn⟩) in `PDF_BINS` bins of `PDF_BIN_WIDTH`.
    pub fn_pdf: [f64; PDF_BINS],
    /// Fraction of the contacts beyond the last bin, fn ≥ `PDF_BINS` × `PDF_BIN_WIDTH` ⟨fn⟩.
    pub fn_tail: f64,
}

/// One loaded contact: unit normal n from i to j, branch length, normal force fn (N) and
/// tangential force t on j (N).
struct Loaded {
    n: DVec3,
    length: f64,
    f_n: f64,
    t: DVec3,
}

/// The symmetric part of a ⊗ b.
fn sym_outer(a: DVec3, b: DVec3) -> DMat3 {
    let m = DMat3::from_cols(a * b.x, a * b.y, a * b.z);
    (m + m.transpose()) * 0.5
}

fn deviator(m: DMat3) -> DMat3 {
    m - DMat3::IDENTITY * (m.x_axis.x + m.y_axis.y + m.z_axis.z) / 3.0
}

/// a : b of two matrices.
fn contract(a: DMat3, b: DMat3) -> f64 {
    a.x_axis.dot(b.x_axis) + a.y_axis.dot(b.y_axis) + a.z_axis.dot(b.z_axis)
}

/// Mean stress p and deviator q = √(3/2 s:s) of a symmetric stress.
fn p_q(s: DMat3) -> (f64, f64) {
    let d = deviator(s);
    (
        (s.x_axis.x + s.y_axis.y + s.z_axis.z) / 3.0,
        (1.5 * contract(d, d)).sqrt(),
    )
}

/// The contacts of `state` that carry a normal force at its positions.
fn loaded(state: &Network, law: &ContactLaw) -> (Vec<Loaded>, Vec<ContactHistory>) {
    let mut out = Vec::with_capacity(state.contacts.len());
    let mut kept = Vec::with_capacity(state.contacts.len());
    for c in &state.contacts {
        let (i, j) = (c.i as usize, c.j as usize);
        let (_, dx) = state.cell.branch(&state.pos[i], &state.pos[j]);
        let branch = DVec3::from(dx);
        let length = branch.length();
        let f_n = law.normal_force(state.radius[i], state.radius[j], length);
        if f_n > 0.0 {
            out.push(Loaded {
                n: branch / length,
                length,
                f_n,
                // `ft` is the spring's force on i; j receives the opposite.
                t: -DVec3::from(c.ft),
            });
            kept.push(*c);
        }
    }
    (out, kept)
}

/// Love–Weber stress σ = (1/V) Σ sym(f ⊗ l) of the contacts that `keep` (f on j, l from i to j).
fn partial_stress(cs: &[Loaded], volume: f64, keep: impl Fn(&Loaded) -> bool) -> DMat3 {
    cs.iter()
        .filter(|c| keep(c))
        .map(|c| sym_outer(c.n * c.f_n + c.t, c.n * c.length))
        .fold(DMat3::ZERO, |a, b| a + b)
        / volume
}

/// The second-order anisotropy tensors (a_c, a_n, a_t) of Ouadfel & Rothenburg (2001) in the
/// discrete form of Guo & Zhao (2013): with φ = ⟨n ⊗ n⟩, a_c = (15/2) φ'; each contact weighted
/// by 1/(1 + a_c : n⊗n) to take the fabric out of the force averages, f̄ⁿ = ⟨w fn n⊗n⟩ with
/// f̄₀ = tr f̄ⁿ, a_n = (15/2) f̄ⁿ'/f̄₀, and a_t = 5 ⟨w sym(t ⊗ n)⟩/f̄₀. With these the stress is
/// σ/p ≈ I + (2/5)(a_c + a_n + (3/2) a_t) (Ouadfel & Rothenburg's 3/2: their a_t is 2/3 of
/// Guo & Zhao's, whose relation has coefficient 1).
fn anisotropy_tensors(cs: &[Loaded]) -> (DMat3, DMat3, DMat3) {
    let nc = cs.len().max(1) as f64;
    let phi = cs
        .iter()
        .map(|c| sym_outer(c.n, c.n))
        .fold(DMat3::ZERO, |a, b| a + b)
        / nc;
    let a_c = deviator(phi) * 7.5;
    let w = |c: &Loaded| 1.0 / (1.0 + c.n.dot(a_c * c.n));
    let (mut fn_t, mut ft_t) = (DMat3::ZERO, DMat3::ZERO);
    for c in cs {
        fn_t += sym_outer(c.n, c.n) * (w(c) * c.f_n);
        ft_t += sym_outer(c.t, c.n) * w(c);
    }
    let f0 = (fn_t.x_axis.x + fn_t.y_axis.y + fn_t.z_axis.z) / nc;
    let a_n = deviator(fn_t / nc) * (7.5 / f0);
    let a_t = deviator(ft_t / nc) * (5.0 / f0);
    (a_c, a_n, a_t)
}

/// The scalar anisotropy √(3/2) a : ŝ of a deviatoric tensor `a` along the unit deviator `s_hat`:
/// in a conventional triaxial test (axisymmetric, coaxial) the signed deviatoric invariant
/// √(3/2 a:a), and on any path linear in the tensors, so that the three add up as they do.
pub fn anisotropy(a: DMat3, s_hat: DMat3) -> f64 {
    1.5f64.sqrt() * contract(a, s_hat)
}

/// q/p by the stress–force–fabric relation, (2/5)(a_c + a_n + (3/2) a_t): the one place the
/// relation's coefficients are written.
pub fn sff_qp(a_c: f64, a_n: f64, a_t: f64) -> f64 {
    0.4 * (a_c + a_n + 1.5 * a_t)
}

/// The reading of `state` under contact law `law` (its friction decides what a rattler is).
pub fn micro(state: &Network, law: &ContactLaw) -> Micro {
    let (cs, kept) = loaded(state, law);
    let volume = state.cell.volume();
    let nc = cs.len().max(1) as f64;
    let mean_fn = cs.iter().map(|c| c.f_n).sum::<f64>() / nc;
    let sigma = partial_stress(&cs, volume, |_| true);
    let strong = partial_stress(&cs, volume, |c| c.f_n > mean_fn);
    let weak = partial_stress(&cs, volume, |c| c.f_n <= mean_fn);
    let (p, q) = p_q(sigma);
    let dev = deviator(sigma);
    let norm = contract(dev, dev).sqrt();
    let s_hat = dev / norm;
    let (a_c, a_n, a_t) = anisotropy_tensors(&cs);
    let qp = |s: DMat3| {
        let (p, q) = p_q(s);
        q / p
    };
    let n = state.radius.len();
    let rattler = super::rattlers(n, &kept, law.friction);
    let n_mech = rattler.iter().filter(|r| !**r).count();
    let c_mech = kept
        .iter()
        .filter(|c| !rattler[c.i as usize] && !rattler[c.j as usize])
        .count();
    let mut fn_pdf = [0.0; PDF_BINS];
    let mut tail = 0usize;
    for c in &cs {
        let k = (c.f_n / mean_fn / PDF_BIN_WIDTH) as usize;
        match fn_pdf.get_mut(k) {
            Some(bin) => *bin += 1.0 / (nc * PDF_BIN_WIDTH),
            None => tail += 1,
        }
    }
    Micro {
        a_c: anisotropy(a_c, s_hat),
        a_n: anisotropy(a_n, s_hat),
        a_t: anisotropy(a_t, s_hat),
        p,
        q,
        qp_strong: qp(strong),
        qp_weak: qp(weak),
        weak_share: contract(deviator(weak), dev) / (norm * norm),
        strong_fraction: cs.iter().filter(|c| c.f_n > mean_fn).count() as f64 / nc,
        cn_mech: 2.0 * c_mech as f64 / n_mech.max(1) as f64,
        rattler_fraction: (n - n_mech) as f64 / n.max(1) as f64,
        fn_pdf,
        fn_tail: tail as f64 / nc,
    }
}

/// The strain from which `summary` judges the relation and the weak share: 1 %.
pub const SUMMARY_FROM_EPS1: f64 = 0.01;

/// The micromechanics of a run's rows and Rowe's K (see `MicroSummary`).
pub fn summary(rows: &[Row]) -> MicroSummary {
    let late: Vec<&Row> = rows
        .iter()
        .filter(|r| r.eps1 >= SUMMARY_FROM_EPS1 && r.sff_residual.is_finite())
        .collect();
    let residual: Vec<f64> = late
        .iter()
        .map(|r| {
            let v = super::Invariants::of_row(r);
            (r.sff_residual / (v.q / v.p)).abs()
        })
        .collect();
    let weak: Vec<f64> = late.iter().map(|r| r.weak_share).collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let max = |v: &[f64]| v.iter().copied().fold(f64::NAN, f64::max);
    let end = rows.last();
    let at_end = |f: fn(&Row) -> f64| end.map_or(f64::NAN, f);
    let column = |f: fn(&Row) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    MicroSummary {
        sff_relative_residual_mean: mean(&residual),
        sff_relative_residual_max: max(&residual),
        weak_share_mean: mean(&weak),
        weak_share_max: max(&weak),
        from_eps1: SUMMARY_FROM_EPS1,
        cn_mech_end: at_end(|r| r.cn_mech),
        rattler_fraction_end: at_end(|r| r.rattler_fraction),
        strong_fraction_end: at_end(|r| r.strong_fraction),
        rowe: super::dilatancy::rowe_fit(
            &column(|r| r.eps1),
            &column(|r| r.ratio),
            &column(|r| r.di),
        )
        .unwrap_or_default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cell::Cell;
    use crate::engine::State;

    const LAW: ContactLaw = ContactLaw::linear(1e6, 1e6, 0.5);

    fn contact(n: DVec3, f_n: f64, t: DVec3) -> Loaded {
        Loaded {
            n: n.normalize(),
            length: 1.0,
            f_n,
            t,
        }
    }

    /// The 12 vertices of an icosahedron: a spherical 5-design, so sums over them integrate
    /// the quartics of the relation exactly, as over the sphere.
    fn icosahedron() -> Vec<DVec3> {
        let g = (1.0 + 5f64.sqrt()) / 2.0;
        let mut d = Vec::new();
        for s1 in [1.0, -1.0] {
            for s2 in [1.0, -1.0] {
                d.push(DVec3::new(0.0, s1, s2 * g));
                d.push(DVec3::new(s1, s2 * g, 0.0));
                d.push(DVec3::new(s2 * g, 0.0, s1));
            }
        }
        d.into_iter().map(|n| n.normalize()).collect()
    }

    /// A = a diag(2/3, −1/3, −1/3): an axisymmetric anisotropy of scalar value a.
    fn axisymmetric(a: f64) -> DMat3 {
        DMat3::from_diagonal(DVec3::new(2.0, -1.0, -1.0) * (a / 3.0))
    }

    #[test]
    fn a_normal_force_anisotropy_alone_gives_q_over_p_by_the_relation() {
        // Isotropic normals, fn = 1 + A : n⊗n: exactly a_n = A, a_c = a_t = 0, and the
        // Love–Weber stress is p (I + (2/5) A).
        let big_a = axisymmetric(0.3);
        let cs: Vec<Loaded> = icosahedron()
            .into_iter()
            .map(|n| contact(n, 1.0 + n.dot(big_a * n), DVec3::ZERO))
            .collect();
        let (ac, an, at) = anisotropy_tensors(&cs);
        assert!(contract(ac, ac) < 1e-24 && contract(at, at) < 1e-24);
        assert!(contract(an - big_a, an - big_a) < 1e-24, "{an:?}");
        let sigma = partial_stress(&cs, 1.0, |_| true);
        let dev = deviator(sigma);
        let s_hat = dev / contract(dev, dev).sqrt();
        let (p, q) = p_q(sigma);
        assert!(
            (anisotropy(an, s_hat) - 0.3).abs() < 1e-12,
            "the scalar is a"
        );
        assert!((sff_qp(0.0, anisotropy(an, s_hat), 0.0) - q / p).abs() < 1e-12);
    }

    #[test]
    fn a_tangential_anisotropy_enters_with_three_halves() {
        // Isotropic normals and fn = 1, t = A n − (n·A n) n (Ouadfel & Rothenburg's form):
        // a_t = A, and σ/p = I + (2/5)(3/2) A.
        let big_a = axisymmetric(0.2);
        let cs: Vec<Loaded> = icosahedron()
            .into_iter()
            .map(|n| {
                let an = big_a * n;
                contact(n, 1.0, an - n * n.dot(an))
            })
            .collect();
        let (_, an, at) = anisotropy_tensors(&cs);
        assert!(contract(an, an) < 1e-24);
        assert!(contract(at - big_a, at - big_a) < 1e-24, "{at:?}");
        let sigma = partial_stress(&cs, 1.0, |_| true);
        let (p, q) = p_q(sigma);
        let dev = deviator(sigma) / p;
        assert!(
            contract(dev - big_a * 0.6, dev - big_a * 0.6) < 1e-24,
            "{dev:?}"
        );
        let s_hat = dev / contract(dev, dev).sqrt();
        assert!((sff_qp(0.0, 0.0, anisotropy(at, s_hat)) - q / p).abs() < 1e-12);
    }

    /// A simple cubic lattice of 27 spheres touching their 6 neighbours, squeezed along x.
    fn lattice() -> State {
        let n = 3;
        let d = 1e-3;
        let mut pos = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    pos.push([
                        (i as f64 + 0.5) / 3.0,
                        (j as f64 + 0.5) / 3.0,
                        (k as f64 + 0.5) / 3.0,
                    ]);
                }
            }
        }
        let idx = |i: usize, j: usize, k: usize| ((i % n) * n + j % n) * n + k % n;
        let mut contacts = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    for nb in [idx(i + 1, j, k), idx(i, j + 1, k), idx(i, j, k + 1)] {
                        let a = idx(i, j, k).min(nb) as u32;
                        let b = idx(i, j, k).max(nb) as u32;
                        contacts.push(ContactHistory {
                            i: a,
                            j: b,
                            ft: [0.0; 3],
                            fr: [0.0; 3],
                        });
                    }
                }
            }
        }
        contacts.sort_by_key(|c| (c.i, c.j));
        // Lattice spacing 1 mm along y, z, 0.9895 mm along x, radius 0.50075 mm: the x contacts
        // overlap 12 µm (12 N), the y and z ones 1.5 µm (1.5 N).
        State {
            cell: Cell {
                length: [3.0 * 0.9895 * d, 3.0 * d, 3.0 * d],
            },
            radius: vec![0.50075 * d; 27],
            pos,
            vel: vec![[0.0; 3]; 27],
            omega: vec![[0.0; 3]; 27],
            contacts,
        }
    }

    #[test]
    fn a_squeezed_lattice_has_strong_x_chains_no_rattlers_and_its_pdf() {
        let m = micro(&lattice().into(), &LAW);
        // fn: 12 N along x, 1.5 N along y and z: ⟨fn⟩ = 5 N, the x third strong.
        assert!((m.strong_fraction - 1.0 / 3.0).abs() < 1e-12, "{m:?}");
        assert_eq!((m.cn_mech, m.rattler_fraction), (6.0, 0.0));
        // The weak network (y, z) is isotropic in the y–z plane: its share of the deviator is
        // −(σ_w' : σ')/|σ'|² < 0, small against the strong one's (the x chains carry it all).
        assert!(m.weak_share < 0.0 && m.weak_share > -0.2, "{m:?}");
        assert!((m.qp_strong - 3.0).abs() < 1e-9, "uniaxial: q = σ, p = σ/3");
        // Normals on the three axes are isotropic: the anisotropy is the force's.
        assert!(m.a_c.abs() < 1e-12 && m.a_t == 0.0 && m.a_n > 0.0, "{m:?}");
        // pdf: 2/3 of the contacts at fn/⟨fn⟩ = 0.3 (bin 1), 1/3 at 2.4 (bin 9).
        let w = PDF_BIN_WIDTH;
        assert!(
            (m.fn_pdf[1] * w - 2.0 / 3.0).abs() < 1e-12,
            "{:?}",
            m.fn_pdf
        );
        assert!(
            (m.fn_pdf[9] * w - 1.0 / 3.0).abs() < 1e-12,
            "{:?}",
            m.fn_pdf
        );
        assert_eq!(m.fn_tail, 0.0);
        let total: f64 = m.fn_pdf.iter().sum::<f64>() * w + m.fn_tail;
        assert!((total - 1.0).abs() < 1e-12);
    }

    #[test]
    fn spheres_with_fewer_than_two_loaded_contacts_are_rattlers() {
        let mut s = lattice();
        // Sphere 0 loses its contacts but one: a rattler, and so its last neighbour's count drops.
        s.contacts
            .retain(|c| !(c.i == 0 || c.j == 0) || (c.i, c.j) == (0, 1));
        let m = micro(&s.into(), &LAW);
        assert!((m.rattler_fraction - 1.0 / 27.0).abs() < 1e-12, "{m:?}");
        // 81 − 5 contacts left, less sphere 0's last one: 2 × 75 / 26.
        assert!((m.cn_mech - 150.0 / 26.0).abs() < 1e-12, "{m:?}");
    }
}
