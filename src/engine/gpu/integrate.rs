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
        // the two must be the same groups for the engines to take the same decisions.
        for needle in [
            format!("@workgroup_size({FIRE_GROUP})\nfn integrate"),
            format!("var<workgroup> fsum: array<vec3<f32>, {FIRE_GROUP}>"),
            format!("g += {FIRE_GROUP}u"),
            format!("s = {}u", FIRE_GROUP / 2),
        ] {
            assert!(SOURCE.contains(&needle), "integrate.wgsl lacks {needle:?}");
        }
    }
}
