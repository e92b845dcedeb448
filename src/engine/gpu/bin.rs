//! shaders/bin.wgsl: cell-list binning by counting sort and the prefix scan. CPU twin: the counting
//! sort in `Bins::new` (src/engine/cpu/list.rs); tests/gpu.rs compares the pair lists built on top of it.

use super::buffers::SCAN_CELLS;
use super::device::entry_points;
use super::record::Recorder;
use super::shared::{ARGS_CELLS, ARGS_N, WG_SCAN};
use std::sync::LazyLock;

pub const SOURCE: &str = include_str!("../../../shaders/bin.wgsl");
/// Its kernels: the `@compute` functions of the file.
pub static ENTRIES: LazyLock<Vec<&str>> = LazyLock::new(|| entry_points(SOURCE));

/// Exclusive scan selected by `sel`, dispatched over argument class `class` (0 workgroups when the
/// step does not rebuild; the block pass checks the same flag itself): two dispatches where its
/// blocks' totals fit one workgroup (`scan_add_fused` adds them up), else three.
pub fn record_scan(r: &mut Recorder, sel: usize, class: u32) {
    r.scan_sel(sel);
    r.indirect("scan_local", class);
    if r.b.lay.scan_len(sel).div_ceil(WG_SCAN) <= WG_SCAN {
        r.indirect("scan_add_fused", class);
    } else {
        r.direct("scan_blocks", 1);
        r.indirect("scan_add", class);
    }
    r.scan_sel(0);
}

pub fn record_binning(r: &mut Recorder) {
    r.indirect("bin_clear", ARGS_CELLS);
    r.indirect("bin_count", ARGS_N);
    record_scan(r, SCAN_CELLS, super::shared::ARGS_SCAN_CELLS);
    r.indirect("bin_scatter", ARGS_N);
}
