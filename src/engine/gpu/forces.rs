//! shaders/forces.wgsl: contact force and torque per listed pair, with the contact law's
//! sub-models of shaders/contact.wgsl. CPU twin: `ContactLaw::evaluate` (src/contact/) inside
//! `CpuEngine::force_pass`.

use super::device::entry_points;
use super::record::Recorder;
use super::shared::ARGS_PAIRS;
use std::sync::LazyLock;

pub const SOURCE: &str = include_str!("../../../shaders/forces.wgsl");
/// The contact law's sub-models, for the force pass and the reductions.
pub const LAW: &str = include_str!("../../../shaders/contact.wgsl");
/// Its kernels: the `@compute` functions of the file.
pub static ENTRIES: LazyLock<Vec<&str>> = LazyLock::new(|| entry_points(SOURCE));

pub fn record(r: &mut Recorder) {
    r.indirect("forces", ARGS_PAIRS);
}
