//! The bytemuck twins of the structs in shaders/common.wgsl and the sizes of the GPU's records:
//! what the host writes and reads in the kernels' own layout. `wgsl_structs_match_their_rust_twins`
//! holds each twin to its WGSL struct.

use super::shared::MAX_SYSTEMS;
use bytemuck::{Pod, Zeroable};

/// What differs between the systems of one engine at a step (`SysStep` in shaders/common.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct SysStep {
    /// Cell length at the start of the step as a double-float, its rate (m/s), and 2^32 / L at
    /// mid-step.
    pub l_hi: [f32; 4],
    pub l_lo: [f32; 4],
    pub rate: [f32; 4],
    pub drift: [f32; 4],
    /// Cells per axis for binning; w = their product.
    pub nc: [u32; 4],
    pub mu: f32,
    /// `shared::MODE_*`; on a decision (`engine::ListRule`) its horizon (s) and the cell's affine
    /// strain over it.
    pub mode: u32,
    pub horizon: f32,
    pub strain_ahead: f32,
    /// 0 for a stopped system.
    pub running: u32,
    /// 2·(largest radius) + skin (m).
    pub cutoff: f32,
    /// Time step (s): 0 for the zero-length step that evaluates the contacts at open.
    pub dt: f32,
    pub _pad_a: u32,
}

/// Where each system's share of the index words, the counters and the reduction words starts
/// (u32 words): the `own` CSR of the pairs (two parities), the reverse CSR's starts, the spheres
/// sorted by cell, the cells' starts, the scan's block sums, the reverse list; the counters of
/// the cells (count, fill), of the pairs and of the reverse list (count, fill); the partials of
/// the strong-force split, of the particle sums and the totals. `buffers::Layout` computes it,
/// and `StepParams` carries it as the run of flat members `off_own` … `red_tot` of `Step`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct Offsets {
    pub off_own: u32,
    pub off_rev_start: u32,
    pub off_sorted: u32,
    pub off_cell_start: u32,
    pub off_blocks: u32,
    pub off_rev: u32,
    pub c_cell_count: u32,
    pub c_cell_fill: u32,
    pub c_ncount: u32,
    pub c_rev_count: u32,
    pub c_rev_fill: u32,
    pub red_strong: u32,
    pub red_part: u32,
    pub red_tot: u32,
}

/// One step's parameter block (`Step`): what all systems share, then one `SysStep` each.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct StepParams {
    pub n: u32,
    pub cap: u32,
    pub count_step: u32,
    pub ncell_cap: u32,
    /// The contact law's sub-models, each a code and a constant (`Normal::gpu`, …; the twins in
    /// shaders/contact.wgsl).
    pub normal_k: f32,
    pub tangential_k: f32,
    pub normal_model: u32,
    pub tangential_model: u32,
    pub damping_model: u32,
    pub damping_k: f32,
    pub skin_hi: f32,
    pub skin_lo: f32,
    pub skin: f32,
    pub wg_n: u32,
    pub wg_cells: u32,
    pub wg_scan_cells: u32,
    pub wg_scan_n: u32,
    pub at: Offsets,
    pub pair_x: u32,
    pub red_fire: u32,
    pub fire: u32,
    pub fire_alpha0: f32,
    pub fire_falpha: f32,
    pub fire_nmin: u32,
    /// Always 0: the kernels' `opaque` (shaders/common.wgsl) XORs the error-free transforms'
    /// results with it, which keeps the compiler from fusing or reassociating them.
    pub zero: u32,
    /// Systems in the engine and each one's stride (elements) in the pair records, force slots,
    /// index words, counters and reduction words (bodies: `n`).
    pub nsys: u32,
    pub s_pairs: u32,
    pub s_pforce: u32,
    pub s_idx: u32,
    pub s_cnt: u32,
    pub s_red: u32,
    /// The rolling resistance's constants (`contact::rolling::Rolling::gpu`: μr, k_r/kn, η_r,
    /// density), all 0 without one.
    pub roll: [f32; 4],
    pub sys: [SysStep; MAX_SYSTEMS as usize],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct Status {
    pub halt: u32,
    pub overflow: u32,
    pub parity: u32,
    pub npairs: u32,
    pub steps_done: u32,
    pub rebuilds: u32,
    pub force_rebuild: u32,
    pub maxd2: u32,
    pub lb_hi: [f32; 4],
    pub lb_lo: [f32; 4],
    pub building: u32,
    /// Largest |v|² and per-step |Δv|² since the last decision, as f32 bits (see `maxd2`).
    pub vmax2: u32,
    pub dvmax2: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct Body {
    pub hi: [u32; 4],
    pub lo: [u32; 4],
    pub v: [f32; 4],
    pub w: [f32; 4],
    pub disp: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct Props {
    pub r_hi: f32,
    pub r_lo: f32,
    /// `engine::Kick` coefficients, translation then rotation.
    pub kick_a: f32,
    pub kick_b: f32,
    pub spin_a: f32,
    pub spin_b: f32,
    pub m: f32,
    pub inertia: f32,
}

/// A contact's force slot (`PairForce`): written by `forces`, gathered by `integrate`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct PairForce {
    pub f: [f32; 3],
    pub i: u32,
    pub t: [f32; 3],
    pub _pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct PartOut {
    pub f: [f32; 4],
    pub t: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct ScanSel {
    pub in_off: u32,
    pub out_off: u32,
    pub len: u32,
    pub parity_stride: u32,
}

/// Bytes of a pair record (vec4<u32>), of a force slot and of a particle's force and torque.
pub const PAIR_BYTES: u64 = 16;
pub const PAIR_FORCE_BYTES: u64 = std::mem::size_of::<PairForce>() as u64;
pub const PART_OUT_BYTES: u64 = std::mem::size_of::<PartOut>() as u64;

#[cfg(test)]
mod tests {
    //! The WGSL structs of shaders/common.wgsl, reflected with naga, against their bytemuck twins
    //! here: every member's name, offset and size, and the struct's size. A field added, moved or
    //! retyped on one side only fails this test instead of silently corrupting the physics.
    use super::*;
    use std::mem::{offset_of, size_of};

    /// (name, offset, size) of each field of a Rust struct, in declaration order; a field of an
    /// embedded struct (`at.off_own`) is named by its last part, as WGSL's flat member is.
    macro_rules! fields {
        ($t:ty; $($($f:ident).+: $ft:ty),* $(,)?) => {
            vec![$((last!($($f).+), offset_of!($t, $($f).+), size_of::<$ft>())),*]
        };
    }

    macro_rules! last {
        ($f:ident) => {
            stringify!($f)
        };
        ($f:ident . $($rest:ident).+) => {
            last!($($rest).+)
        };
    }

    fn wgsl_members(module: &naga::Module, name: &str) -> (Vec<(String, usize, usize)>, usize) {
        let ctx = module.to_ctx();
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no struct {name} in common.wgsl"));
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("{name} is not a struct");
        };
        let m = members
            .iter()
            .map(|m| {
                (
                    m.name.clone().unwrap_or_default(),
                    m.offset as usize,
                    module.types[m.ty].inner.size(ctx) as usize,
                )
            })
            .collect();
        (m, *span as usize)
    }

    fn check(module: &naga::Module, name: &str, rust: Vec<(&str, usize, usize)>, size: usize) {
        let (wgsl, span) = wgsl_members(module, name);
        assert_eq!(wgsl.len(), rust.len(), "{name}: member count");
        for ((wn, wo, ws), (rn, ro, rs)) in wgsl.iter().zip(&rust) {
            // Padding may be named differently on the two sides.
            let same_name = wn == rn || (wn.starts_with('_') && rn.starts_with('_'));
            assert!(same_name, "{name}: WGSL member {wn} where Rust has {rn}");
            assert_eq!((wo, ws), (ro, rs), "{name}.{wn}: offset and size");
        }
        // WGSL rounds a struct up to its alignment (16 for these).
        assert_eq!(span, size.div_ceil(16) * 16, "{name}: size");
    }

    #[test]
    fn wgsl_structs_match_their_rust_twins() {
        let src = super::super::device::common_source();
        let module = naga::front::wgsl::parse_str(&src).expect("common.wgsl parses");
        check(
            &module,
            "Step",
            fields!(StepParams;
                n: u32, cap: u32, count_step: u32, ncell_cap: u32, normal_k: f32,
                tangential_k: f32, normal_model: u32, tangential_model: u32,
                damping_model: u32, damping_k: f32,
                skin_hi: f32, skin_lo: f32, skin: f32, wg_n: u32,
                wg_cells: u32, wg_scan_cells: u32, wg_scan_n: u32, at.off_own: u32,
                at.off_rev_start: u32, at.off_sorted: u32, at.off_cell_start: u32,
                at.off_blocks: u32, at.off_rev: u32, at.c_cell_count: u32, at.c_cell_fill: u32,
                at.c_ncount: u32, at.c_rev_count: u32, at.c_rev_fill: u32, at.red_strong: u32,
                at.red_part: u32, at.red_tot: u32, pair_x: u32, red_fire: u32, fire: u32, fire_alpha0: f32,
                fire_falpha: f32, fire_nmin: u32, zero: u32, nsys: u32, s_pairs: u32, s_pforce: u32,
                s_idx: u32, s_cnt: u32, s_red: u32, roll: [f32; 4],
                sys: [SysStep; MAX_SYSTEMS as usize]),
            size_of::<StepParams>(),
        );
        check(
            &module,
            "SysStep",
            fields!(SysStep;
                l_hi: [f32; 4], l_lo: [f32; 4], rate: [f32; 4], drift: [f32; 4], nc: [u32; 4],
                mu: f32, mode: u32, horizon: f32, strain_ahead: f32, running: u32, cutoff: f32,
                dt: f32, _pad_a: u32),
            size_of::<SysStep>(),
        );
        check(
            &module,
            "Status",
            fields!(Status;
                halt: u32, overflow: u32, parity: u32, npairs: u32, steps_done: u32,
                rebuilds: u32, force_rebuild: u32, maxd2: u32, lb_hi: [f32; 4],
                lb_lo: [f32; 4], building: u32, vmax2: u32, dvmax2: u32, _pad: u32),
            size_of::<Status>(),
        );
        check(
            &module,
            "Body",
            fields!(Body; hi: [u32; 4], lo: [u32; 4], v: [f32; 4], w: [f32; 4], disp: [f32; 4]),
            size_of::<Body>(),
        );
        check(
            &module,
            "Props",
            fields!(Props; r_hi: f32, r_lo: f32, kick_a: f32, kick_b: f32, spin_a: f32,
                spin_b: f32, m: f32, inertia: f32),
            size_of::<Props>(),
        );
        check(
            &module,
            "PairForce",
            fields!(PairForce; f: [f32; 3], i: u32, t: [f32; 3], _pad: u32),
            size_of::<PairForce>(),
        );
        check(
            &module,
            "PartOut",
            fields!(PartOut; f: [f32; 4], t: [f32; 4]),
            size_of::<PartOut>(),
        );
        check(
            &module,
            "ScanSel",
            fields!(ScanSel; in_off: u32, out_off: u32, len: u32, parity_stride: u32),
            size_of::<ScanSel>(),
        );
    }
}
