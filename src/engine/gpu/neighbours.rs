//! shaders/neighbours.wgsl: the rebuild decision and the neighbour list with history carry and
//! reverse CSR. CPU twin: `CpuEngine::needs_rebuild` and `CpuEngine::rebuild`.

use super::bin::{record_binning, record_scan};
use super::buffers::{SCAN_OWN, SCAN_REV};
use super::device::entry_points;
use super::record::Recorder;
use super::shared::{ARGS_N, ARGS_SCAN_N};
use std::sync::LazyLock;

pub const SOURCE: &str = include_str!("../../../shaders/neighbours.wgsl");
/// Its kernels: the `@compute` functions of the file.
pub static ENTRIES: LazyLock<Vec<&str>> = LazyLock::new(|| entry_points(SOURCE));
/// Kernels that write the indirect arguments (and so bind them as storage, in group 2).
pub const USES_ARGS: &[&str] = &["nb_decide", "nb_finish"];

/// The start of a step between decisions: the guard alone (nb_decide with every system in MODE_GUARD or MODE_IDLE).
pub fn record_guard(r: &mut Recorder) {
    r.control("nb_decide");
}

/// The start of a decision step: decide, and rebuild when decided (every kernel below runs with zero
/// workgroups, or returns at once, when not).
pub fn record_build(r: &mut Recorder) {
    r.control("nb_decide");
    record_binning(r);
    r.indirect("nb_count", ARGS_N);
    record_scan(r, SCAN_OWN, ARGS_SCAN_N);
    r.control("nb_finish");
    r.indirect("nb_fill", ARGS_N);
    record_scan(r, SCAN_REV, ARGS_SCAN_N);
    r.indirect("nb_rev_fill", ARGS_N);
    r.indirect("nb_rev_sort", ARGS_N);
    r.direct("nb_flip", 1);
}
