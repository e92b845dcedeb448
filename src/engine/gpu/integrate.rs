//! shaders/integrate.wgsl: fixed-order gather, damped leapfrog kick and fixed-point drift. CPU twin:
//! `CpuEngine::particle_pass` with `engine::Kick`.

use super::device::entry_points;
use super::record::Recorder;
use super::shared::{ARGS_FIRE, ARGS_INTEGRATE};
use std::sync::LazyLock;

pub const SOURCE: &str = include_str!("../../../shaders/integrate.wgsl");
/// Its kernels: the `@compute` functions of the file.
pub static ENTRIES: LazyLock<Vec<&str>> = LazyLock::new(|| entry_points(SOURCE));

/// A step's gather, kick and drift; under FIRE after its decision, taken once.
pub fn record(r: &mut Recorder) {
    if r.fire {
        r.indirect("fire_decide", ARGS_FIRE);
    }
    r.indirect("integrate", ARGS_INTEGRATE);
}

#[cfg(test)]
mod tests {
    use super::SOURCE;
    use crate::engine::FIRE_GROUP;
    use crate::testing::assert_holds;

    #[test]
    fn fire_partial_sums_group_as_many_particles_as_the_cpu_twin() {
        // FIRE's sums are added per workgroup on the GPU and per FIRE_GROUP particles on the CPU:
        // the two must be the same groups for the engines to take the same decisions. The kernel
        // sizes its workgroup, its partial-sum array, its stride and its tree by WG (the sum of
        // the partials in fire_decide too).
        assert_eq!(super::super::shared::WG as usize, FIRE_GROUP);
        let sized_by_wg = [
            "@workgroup_size(WG)\nfn integrate",
            "@workgroup_size(WG)\nfn fire_decide",
            "var<workgroup> fsum: array<vec3<f32>, WG>",
            "g += WG",
            "s = WG / 2u",
        ];
        assert_holds(SOURCE, &sized_by_wg);
    }
}
