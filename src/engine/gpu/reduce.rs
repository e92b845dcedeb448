//! shaders/reduce.wgsl: the Sums in a fixed order. CPU twin: `CpuEngine::all_sums` (src/engine/cpu/sums.rs).

use super::buffers::N_TOTALS;
use super::device::entry_points;
use super::record::Recorder;
use super::shared::ARGS_PAIRS;
use super::shared::{FINAL_GROUPS, N_SPLIT};
use crate::engine::Sums;
use std::sync::LazyLock;

pub const SOURCE: &str = include_str!("../../../shaders/reduce.wgsl");
/// Its kernels: the `@compute` functions of the file.
pub static ENTRIES: LazyLock<Vec<&str>> = LazyLock::new(|| entry_points(SOURCE));

/// The reduction of the sums; without `full`, for the servo only: the strong and weak fabric's
/// second pass over the contacts is left out.
pub fn record(r: &mut Recorder, wg_n: u32, full: bool) {
    r.indirect("reduce_contacts", ARGS_PAIRS);
    r.direct_grid("reduce_particles", wg_n);
    r.direct("reduce_final", FINAL_GROUPS);
    if full {
        r.indirect("reduce_strong", ARGS_PAIRS);
        r.direct("reduce_final_strong", N_SPLIT);
    }
}

/// The totals block (layout in shaders/reduce.wgsl) as `Sums`.
pub fn decode(t: &[f32; N_TOTALS]) -> Sums {
    use super::shared::*;
    let at = |o: u32| t[o as usize];
    let m3 = |o: u32| -> [[f64; 3]; 3] {
        std::array::from_fn(|a| std::array::from_fn(|b| at(o + 3 * a as u32 + b as u32) as f64))
    };
    Sums {
        force_branch: m3(T_FORCE_BRANCH),
        fabric: m3(T_FABRIC),
        stiffness: std::array::from_fn(|a| at(T_STIFFNESS + a as u32) as f64),
        sum_normal_force: at(T_FN) as f64,
        elastic_energy: at(T_ENERGY) as f64,
        max_overlap_ratio: at(T_MAX_OVERLAP) as f64,
        n_contacts: at(T_CONTACTS).to_bits() as u64,
        n_sliding: at(T_SLIDING).to_bits() as u64,
        fabric_strong: m3(T_STRONG),
        fabric_weak: m3(T_WEAK),
        kinetic_energy: at(T_KE) as f64,
        sum_net_force: at(T_NET_FORCE) as f64,
    }
}
