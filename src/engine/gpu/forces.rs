//! shaders/forces.wgsl: contact force and torque per listed pair. CPU twin: `ContactLaw::evaluate`
//! (src/contact.rs) inside `CpuEngine::force_pass`.

use super::buffers::ARGS_PAIRS;
use super::record::Recorder;

pub const SOURCE: &str = include_str!("../../../shaders/forces.wgsl");
pub const ENTRIES: &[&str] = &["forces"];

pub fn record(r: &mut Recorder) {
    r.indirect("forces", ARGS_PAIRS);
}
