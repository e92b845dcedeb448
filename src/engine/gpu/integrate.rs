//! shaders/integrate.wgsl: fixed-order gather, damped leapfrog kick and fixed-point drift. CPU twin:
//! `CpuEngine::particle_pass` with `engine::Kick`.

use super::buffers::ARGS_INTEGRATE;
use super::record::Recorder;

pub const SOURCE: &str = include_str!("../../../shaders/integrate.wgsl");
pub const ENTRIES: &[&str] = &["integrate"];

pub fn record(r: &mut Recorder) {
    r.indirect("integrate", ARGS_INTEGRATE);
}
