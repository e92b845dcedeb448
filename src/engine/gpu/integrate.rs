//! shaders/integrate.wgsl: fixed-order gather, damped leapfrog kick and fixed-point drift. CPU twin:
//! `CpuEngine::particle_pass` with `engine::Kick`.

use super::buffers::ARGS_INTEGRATE;
use super::record::Recorder;

pub const SOURCE: &str = include_str!("../../../shaders/integrate.wgsl");
pub const ENTRIES: &[&str] = &["integrate"];

pub fn record(r: &mut Recorder) {
    r.indirect("integrate", ARGS_INTEGRATE);
}

#[cfg(test)]
mod tests {
    use super::SOURCE;
    use crate::engine::FIRE_GROUP;

    #[test]
    fn fire_partial_sums_group_as_many_particles_as_the_cpu_twin() {
        // FIRE's sums are added per workgroup on the GPU and per FIRE_GROUP particles on the CPU:
        // the two must be the same groups for the engines to take the same decisions. The kernel
        // sizes its workgroup, its partial-sum array, its stride and its tree by WG.
        assert_eq!(super::super::shared::WG as usize, FIRE_GROUP);
        for needle in [
            "@workgroup_size(WG)\nfn integrate",
            "var<workgroup> fsum: array<vec3<f32>, WG>",
            "g += WG",
            "s = WG / 2u",
        ] {
            assert!(SOURCE.contains(needle), "integrate.wgsl lacks {needle:?}");
        }
    }
}
