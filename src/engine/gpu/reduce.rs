//! shaders/reduce.wgsl: the Sums in a fixed order. CPU twin: `CpuEngine::sums`.

use super::buffers::{ARGS_PAIRS, N_TOTALS};
use super::record::Recorder;
use crate::engine::Sums;

pub const SOURCE: &str = include_str!("../../../shaders/reduce.wgsl");
pub const ENTRIES: &[&str] = &[
    "reduce_contacts",
    "reduce_particles",
    "reduce_final",
    "reduce_strong",
    "reduce_final_strong",
];

pub fn record(r: &mut Recorder, wg_n: u32) {
    r.indirect("reduce_contacts", ARGS_PAIRS);
    r.direct_grid("reduce_particles", wg_n);
    r.direct("reduce_final", 1);
    r.indirect("reduce_strong", ARGS_PAIRS);
    r.direct("reduce_final_strong", 1);
}

/// The totals block (layout in shaders/reduce.wgsl) as `Sums`.
pub fn decode(t: &[f32; N_TOTALS]) -> Sums {
    let m3 = |o: usize| -> [[f64; 3]; 3] {
        std::array::from_fn(|a| std::array::from_fn(|b| t[o + 3 * a + b] as f64))
    };
    Sums {
        force_branch: m3(0),
        fabric: m3(9),
        stiffness: std::array::from_fn(|a| t[18 + a] as f64),
        sum_normal_force: t[21] as f64,
        elastic_energy: t[22] as f64,
        max_overlap_ratio: t[23] as f64,
        n_contacts: t[24].to_bits() as u64,
        n_sliding: t[25].to_bits() as u64,
        fabric_strong: m3(26),
        fabric_weak: m3(35),
        kinetic_energy: t[44] as f64,
        sum_net_force: t[45] as f64,
    }
}
