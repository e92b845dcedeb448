//! GPU buffers: the layout of the index buffers, the upload of `State`s into buffers of the
//! kernels' records (`layout`) and the conversions between f64 and the GPU's representations.

use super::bindings::{bind_group, Slot};
use super::device::Context;
use super::layout::{Body, Offsets, Props, ScanSel, Status, StepParams, PAIR_BYTES};
use super::layout::{PAIR_FORCE_BYTES, PART_OUT_BYTES};
use super::shared::{
    ARGS_SLOTS, CONTACT, FIRE_WORDS, N_PARTICLE_SUMS, N_SPLIT, PARTIAL_STRIDE, WG, WG_SCAN,
};
use crate::cell::Cell;
use crate::engine::{Kick, Physics, State};
use anyhow::{bail, Result};
use wgpu::util::DeviceExt;

pub const FIX: f64 = 4294967296.0;

/// Steps recorded into one submit; the parameter buffer holds one block per step plus one for the
/// reductions and builds done between steps.
pub const MAX_STEPS: usize = 128;
pub const AUX_SLOT: usize = MAX_STEPS;

/// Words of reduced totals read back by `sums()` (see `shared::N_TOTALS`).
pub const N_TOTALS: usize = super::shared::N_TOTALS as usize;

/// Scan selectors (group 1 dynamic offsets): cell counts, pair counts, reverse counts.
pub const SCAN_CELLS: usize = 0;
pub const SCAN_OWN: usize = 1;
pub const SCAN_REV: usize = 2;

/// An f64 split into a double-float (hi + lo).
pub fn df(x: f64) -> (f32, f32) {
    let hi = x as f32;
    (hi, (x - hi as f64) as f32)
}

/// Reduced coordinate → 64-bit fixed point (hi, lo); exact for every f64 in [2^-11, 1).
pub fn to_fixed(s: f64) -> (u32, u32) {
    let x = Cell::wrap(s) * FIX;
    let hi = x.floor();
    let lo = ((x - hi) * FIX).floor();
    (hi as u32, lo as u32)
}

pub fn from_fixed(hi: u32, lo: u32) -> f64 {
    Cell::wrap((hi as f64 + lo as f64 / FIX) / FIX)
}

/// Where things live in the index buffers (in u32 words) and the fixed sizes behind them.
#[derive(Clone, Copy, Debug)]
pub struct Layout {
    pub n: u32,
    pub cap: u32,
    /// With rolling resistance: its springs after the pair records of both lists, its moments
    /// after the force slots (shaders/common.wgsl, `Step::roll`).
    pub rolling: bool,
    pub ncell_cap: u32,
    pub at: Offsets,
    /// Words of one system's share of the index buffer, the counters and the reductions.
    pub idx_len: u32,
    pub cnt_len: u32,
    /// FIRE: two parities of one (P, F², v², –) partial per integrate workgroup, then two states.
    pub red_fire: u32,
    pub red_len: u32,
    /// Width of the 2-D pair grid in workgroups (see `PAIR_GROUPS_X`).
    pub pair_x: u32,
}

fn groups(n: u32, size: u32) -> u32 {
    n.div_ceil(size)
}

/// Pair kernels run on a 2-D grid of 64-wide workgroups, this many across by default (`P.pair_x`
/// in the kernels): one dimension allows only 65 535 workgroups, 4.2 M pairs, which is half a
/// million spheres. Tests narrow it to run the 2-D path on small samples.
pub const PAIR_GROUPS_X: u32 = 32768;

impl Layout {
    /// Elements of the prefix scan `sel` (`SCAN_*`): every cell's count and one more, or
    /// every sphere's and one more.
    pub fn scan_len(&self, sel: usize) -> u32 {
        match sel {
            SCAN_CELLS => self.ncell_cap + 1,
            _ => self.n + 1,
        }
    }

    pub fn new(n: u32, cap: u32, ncell_cap: u32, pair_x: u32, rolling: bool) -> Self {
        let n1 = n + 1;
        let nblocks = groups(n1.max(ncell_cap + 1), WG_SCAN);
        let off_own = 0;
        let off_rev_start = off_own + 2 * n1;
        let off_sorted = off_rev_start + n1;
        let off_cell_start = off_sorted + n;
        let off_blocks = off_cell_start + ncell_cap + 1;
        let off_rev = off_blocks + nblocks;
        let c_cell_count = 0;
        let c_cell_fill = ncell_cap + 1;
        let c_ncount = c_cell_fill + ncell_cap;
        let c_rev_count = c_ncount + n1;
        let c_rev_fill = c_rev_count + n1;
        // One partial per workgroup that owns pairs or particles: the padding of the 2-D grid's
        // last row writes none (shaders/reduce.wgsl, integrate.wgsl).
        let wg_pairs = groups(cap, WG);
        let red_strong = wg_pairs * PARTIAL_STRIDE;
        let red_part = red_strong + wg_pairs * N_SPLIT;
        let red_tot = red_part + groups(n, WG) * N_PARTICLE_SUMS;
        let red_fire = red_tot + N_TOTALS as u32;
        Layout {
            n,
            cap,
            rolling,
            ncell_cap,
            at: Offsets {
                off_own,
                off_rev_start,
                off_sorted,
                off_cell_start,
                off_blocks,
                off_rev,
                c_cell_count,
                c_cell_fill,
                c_ncount,
                c_rev_count,
                c_rev_fill,
                red_strong,
                red_part,
                red_tot,
            },
            idx_len: off_rev + cap,
            cnt_len: c_rev_fill + n,
            red_fire,
            red_len: red_fire + 2 * FIRE_WORDS * (groups(n, WG) + 1),
            pair_x,
        }
    }

    /// Pair records of one system: both lists' (and their rolling springs, with rolling
    /// resistance).
    pub fn pair_stride(&self) -> u32 {
        if self.rolling {
            4 * self.cap
        } else {
            2 * self.cap
        }
    }

    /// Force slots of one system: the forces (and the rolling moments, with rolling resistance).
    pub fn force_stride(&self) -> u32 {
        if self.rolling {
            2 * self.cap
        } else {
            self.cap
        }
    }

    /// Largest buffer binding this layout needs for `nsys` systems (bytes).
    pub fn largest_binding(&self, nsys: u32) -> u64 {
        nsys as u64
            * [
                self.pair_stride() as u64 * PAIR_BYTES,
                self.force_stride() as u64 * PAIR_FORCE_BYTES,
                self.idx_len as u64 * 4,
                self.cnt_len as u64 * 4,
                self.red_len as u64 * 4,
                self.n as u64 * std::mem::size_of::<Body>() as u64,
            ]
            .into_iter()
            .max()
            .unwrap_or(0)
    }

    /// Fill the fields of a parameter block that depend only on the layout.
    pub fn fill(&self, p: &mut StepParams) {
        p.n = self.n;
        p.cap = self.cap;
        p.ncell_cap = self.ncell_cap;
        p.wg_n = groups(self.n, WG);
        p.wg_cells = groups(self.ncell_cap + 1, WG);
        p.wg_scan_cells = groups(self.ncell_cap + 1, WG_SCAN);
        p.wg_scan_n = groups(self.n + 1, WG_SCAN);
        p.at = self.at;
        p.pair_x = self.pair_x;
        p.red_fire = self.red_fire;
        p.s_pairs = self.pair_stride();
        p.s_pforce = self.force_stride();
        p.s_idx = self.idx_len;
        p.s_cnt = self.cnt_len;
        p.s_red = self.red_len;
    }
}

pub struct Buffers {
    pub lay: Layout,
    /// Systems held, each with the layout `lay` at its stride.
    pub nsys: u32,
    pub step: wgpu::Buffer,
    pub status: wgpu::Buffer,
    pub args: wgpu::Buffer,
    pub body: wgpu::Buffer,
    pub pairs: wgpu::Buffer,
    pub pforce: wgpu::Buffer,
    pub idx: wgpu::Buffer,
    pub cnt: wgpu::Buffer,
    pub pout: wgpu::Buffer,
    pub red: wgpu::Buffer,
    pub g_main: wgpu::BindGroup,
    pub g_scan: wgpu::BindGroup,
    pub g_args: wgpu::BindGroup,
    /// Bytes of every GPU buffer of this engine.
    pub total_bytes: u64,
}

/// Bytes read back by `sums()` for `nsys` systems: every status block, then every system's
/// totals.
pub fn readback_bytes(nsys: u32) -> u64 {
    nsys as u64 * (std::mem::size_of::<Status>() as u64 + 4 * N_TOTALS as u64)
}

impl Buffers {
    /// Upload `states` (one system each, all of one size, system s with the physics `phys[s]`)
    /// with room for `cap` pairs each. A state's contacts become its current list (parity 0) and
    /// the first build, forced by the status block, carries their springs over.
    pub fn new(
        ctx: &Context,
        states: &[&State],
        phys: &[Physics],
        cap: u32,
        ncell_cap: u32,
        pair_x: u32,
    ) -> Result<Self> {
        // `GpuEngine::new_batch_in` has checked that the systems fit one engine (`shareable`).
        let n = states[0].len() as u32;
        let nsys = states.len() as u32;
        let lay = Layout::new(n, cap, ncell_cap, pair_x, phys[0].law.rolling.is_some());
        check_grid(ctx, &lay, nsys)?;
        let mut host = Host::default();
        for (state, phys) in states.iter().zip(phys) {
            host.push(state, phys, &lay)?;
        }
        Ok(Self::upload(ctx, lay, nsys, &host))
    }

    /// The GPU buffers of `nsys` systems of layout `lay` holding `host`, and their bind groups.
    fn upload(ctx: &Context, lay: Layout, nsys: u32, host: &Host) -> Self {
        let made = Made::new(ctx, &lay, nsys, host);
        let dev = &ctx.device;
        let buffer = |slot: Slot| made.slot(slot);
        let g_main = bind_group(dev, &ctx.bgl_main, 0, buffer);
        let g_scan = bind_group(dev, &ctx.bgl_scan, 1, buffer);
        let g_args = bind_group(dev, &ctx.bgl_args, 2, buffer);
        let total_bytes = made.total_bytes();
        Buffers {
            lay,
            nsys,
            step: made.step,
            status: made.status,
            args: made.args,
            body: made.body,
            pairs: made.pairs,
            pforce: made.pforce,
            idx: made.idx,
            cnt: made.cnt,
            pout: made.pout,
            red: made.red,
            g_main,
            g_scan,
            g_args,
            total_bytes,
        }
    }
}

/// Every GPU buffer of one engine: those `Buffers` keeps, and the scan selectors and particle
/// properties, which only the bind groups hold on to.
struct Made {
    step: wgpu::Buffer,
    scan: wgpu::Buffer,
    status: wgpu::Buffer,
    args: wgpu::Buffer,
    body: wgpu::Buffer,
    props: wgpu::Buffer,
    pairs: wgpu::Buffer,
    pforce: wgpu::Buffer,
    idx: wgpu::Buffer,
    cnt: wgpu::Buffer,
    pout: wgpu::Buffer,
    red: wgpu::Buffer,
}

impl Made {
    /// The buffers of `nsys` systems of layout `lay`: `host`'s uploaded, the others zeroed.
    fn new(ctx: &Context, lay: &Layout, nsys: u32, host: &Host) -> Self {
        let n = lay.n;
        let dev = &ctx.device;
        let storage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST;
        let init = |label: &str, contents: &[u8], usage: wgpu::BufferUsages| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        let zeroed = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage,
                mapped_at_creation: false,
            })
        };

        let stride = ctx.uniform_stride();
        let step = zeroed(
            "step",
            stride * (MAX_STEPS as u64 + 1),
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        let scan = init(
            "scan",
            &scan_selectors(lay, stride),
            wgpu::BufferUsages::UNIFORM,
        );
        let status = init("status", bytemuck::cast_slice(&host.status), storage);
        let args = init(
            "args",
            bytemuck::cast_slice(&[0u32; 3 * ARGS_SLOTS as usize]),
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT,
        );
        let body = init("body", bytemuck::cast_slice(&host.bodies), storage);
        let props = init(
            "props",
            bytemuck::cast_slice(&host.props),
            wgpu::BufferUsages::STORAGE,
        );
        let pairs = init("pairs", bytemuck::cast_slice(&host.pairs), storage);
        let ns = nsys as u64;
        Made {
            step,
            scan,
            status,
            args,
            body,
            props,
            pairs,
            pforce: zeroed(
                "pforce",
                ns * lay.force_stride() as u64 * PAIR_FORCE_BYTES,
                storage,
            ),
            idx: init("idx", bytemuck::cast_slice(&host.idx), storage),
            cnt: zeroed("cnt", ns * lay.cnt_len as u64 * 4, storage),
            pout: zeroed("pout", ns * n as u64 * PART_OUT_BYTES, storage),
            red: zeroed("red", ns * lay.red_len as u64 * 4, storage),
        }
    }

    /// The buffer bound at `slot`.
    fn slot(&self, slot: Slot) -> &wgpu::Buffer {
        match slot {
            Slot::Step => &self.step,
            Slot::Status => &self.status,
            Slot::Body => &self.body,
            Slot::Props => &self.props,
            Slot::Pairs => &self.pairs,
            Slot::PairForce => &self.pforce,
            Slot::Idx => &self.idx,
            Slot::Cnt => &self.cnt,
            Slot::PartOut => &self.pout,
            Slot::Red => &self.red,
            Slot::Scan => &self.scan,
            Slot::Args => &self.args,
        }
    }

    fn total_bytes(&self) -> u64 {
        [
            &self.step,
            &self.scan,
            &self.status,
            &self.args,
            &self.body,
            &self.props,
            &self.pairs,
            &self.pforce,
            &self.idx,
            &self.cnt,
            &self.pout,
            &self.red,
        ]
        .iter()
        .map(|b| b.size())
        .sum()
    }
}

/// The three scan selectors (`SCAN_*`), one block of `stride` bytes each: cell counts, pair
/// counts (into the `own` CSR of the list being built), reverse counts.
fn scan_selectors(lay: &Layout, stride: u64) -> Vec<u8> {
    use std::mem::size_of;
    let mut scan_bytes = vec![0u8; 3 * stride as usize];
    let sels = [
        ScanSel {
            in_off: lay.at.c_cell_count,
            out_off: lay.at.off_cell_start,
            len: lay.scan_len(SCAN_CELLS),
            parity_stride: 0,
        },
        ScanSel {
            in_off: lay.at.c_ncount,
            out_off: lay.at.off_own,
            len: lay.scan_len(SCAN_OWN),
            parity_stride: lay.n + 1,
        },
        ScanSel {
            in_off: lay.at.c_rev_count,
            out_off: lay.at.off_rev_start,
            len: lay.scan_len(SCAN_REV),
            parity_stride: 0,
        },
    ];
    for (s, sel) in sels.iter().enumerate() {
        let o = s * stride as usize;
        scan_bytes[o..o + size_of::<ScanSel>()].copy_from_slice(bytemuck::bytes_of(sel));
    }
    scan_bytes
}

/// Refuse a layout whose largest binding or dispatch grid exceeds the adapter's limits (the
/// sample size is checked before, `limits::check_fits`; this holds the layout itself to them).
fn check_grid(ctx: &Context, lay: &Layout, nsys: u32) -> Result<()> {
    let (n, cap, ncell_cap, pair_x) = (lay.n, lay.cap, lay.ncell_cap, lay.pair_x);
    let limits = &ctx.limits;
    if lay.largest_binding(nsys)
        > limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size)
    {
        bail!(
                "{nsys} × {} spheres with room for {} pairs need a {} MiB GPU buffer; the adapter allows {} MiB",
                n,
                cap,
                lay.largest_binding(nsys) >> 20,
                limits.max_storage_buffer_binding_size.min(limits.max_buffer_size) >> 20
            );
    }
    // Per-particle and per-cell kernels run on the pair kernels' 2-D grid; the prefix scans
    // (256 elements a workgroup) on one dimension, which sets the largest N: 16.7 M at 65 535.
    let per_dim = limits.max_compute_workgroups_per_dimension;
    let widest = [
        groups(groups(n, WG), pair_x),
        groups(groups(ncell_cap + 1, WG), pair_x),
        groups(n + 1, WG_SCAN),
        groups(ncell_cap + 1, WG_SCAN),
    ]
    .into_iter()
    .max()
    .unwrap_or(0);
    if widest > per_dim {
        return Err(crate::error::tag(
                anyhow::anyhow!(
                    "{n} spheres need {widest} workgroups along one dimension for the prefix scans; \
                     this adapter allows {per_dim} (max_compute_workgroups_per_dimension), about {} \
                     spheres at most",
                    per_dim as u64 * WG_SCAN as u64 - 1
                ),
                crate::error::Class::BadInput,
            ));
    }
    if pair_x == 0
        || pair_x > limits.max_compute_workgroups_per_dimension
        || groups(groups(cap, WG), pair_x) > limits.max_compute_workgroups_per_dimension
    {
        bail!(
            "{} pair slots exceed the dispatch grid of this adapter ({} workgroups per dimension)",
            cap,
            limits.max_compute_workgroups_per_dimension
        );
    }
    Ok(())
}

/// What is uploaded, every system's after the one before.
#[derive(Default)]
struct Host {
    bodies: Vec<Body>,
    props: Vec<Props>,
    idx: Vec<u32>,
    pairs: Vec<[u32; 4]>,
    status: Vec<Status>,
}

impl Host {
    /// Append one system: its bodies, their properties under `phys`, and its contacts as its
    /// current list.
    fn push(&mut self, state: &State, phys: &Physics, lay: &Layout) -> Result<()> {
        let s = self.status.len();
        self.idx.resize((s + 1) * lay.idx_len as usize, 0);
        self.pairs
            .resize((s + 1) * lay.pair_stride() as usize, [0; 4]);
        self.push_bodies(state);
        self.push_props(state, phys);
        let npairs = self.push_contacts(state, lay, s)?;
        let (lb_hi, lb_lo) = df4(state.cell.length);
        self.status.push(Status {
            npairs,
            force_rebuild: 1,
            lb_hi,
            lb_lo,
            ..Default::default()
        });
        Ok(())
    }

    /// Positions in fixed point, velocities and angular velocities in f32.
    fn push_bodies(&mut self, state: &State) {
        self.bodies.extend((0..state.len()).map(|i| {
            let mut b = Body::default();
            for k in 0..3 {
                let (hi, lo) = to_fixed(state.pos[i][k]);
                b.hi[k] = hi;
                b.lo[k] = lo;
                b.v[k] = state.vel[i][k] as f32;
                b.w[k] = state.omega[i][k] as f32;
            }
            b
        }));
    }

    /// The radius as a double-float, the mass, inertia and kicks under `phys`.
    fn push_props(&mut self, state: &State, phys: &Physics) {
        self.props.extend(state.radius.iter().map(|&r| {
            let c = phys.body(r);
            let (r_hi, r_lo) = df(r);
            let kick = Kick::new(c.mass, c.c_trans, phys.dt);
            let spin = Kick::new(c.inertia, c.c_rot, phys.dt);
            Props {
                r_hi,
                r_lo,
                kick_a: kick.a as f32,
                kick_b: kick.b as f32,
                spin_a: spin.a as f32,
                spin_b: spin.b as f32,
                m: c.mass as f32,
                inertia: c.inertia as f32,
            }
        }));
    }

    /// The state's contacts as system `s`'s current list: a CSR by first particle, sorted by
    /// (i, j), with their springs. Returns the number of pairs.
    fn push_contacts(&mut self, state: &State, lay: &Layout, s: usize) -> Result<u32> {
        let (n, cap) = (lay.n, lay.cap);
        let mut contacts = state.contacts.clone();
        contacts.sort_by_key(|c| (c.i, c.j));
        contacts.dedup_by_key(|c| (c.i, c.j));
        if contacts.len() > cap as usize {
            bail!(
                "{} contacts in the state exceed the {} pair slots",
                contacts.len(),
                cap
            );
        }
        let own = s * lay.idx_len as usize + lay.at.off_own as usize;
        let recs = s * lay.pair_stride() as usize;
        for (k, c) in contacts.iter().enumerate() {
            if c.i >= c.j || c.j >= n {
                bail!("contact ({}, {}) is not a pair i < j < {}", c.i, c.j, n);
            }
            self.idx[own + c.i as usize + 1] += 1;
            let ft = c.ft.map(|x| (x as f32).to_bits());
            self.pairs[recs + k] = [ft[0], ft[1], ft[2], c.j | CONTACT];
            if lay.rolling {
                let fr = c.fr.map(|x| (x as f32).to_bits());
                self.pairs[recs + 2 * cap as usize + k] = [fr[0], fr[1], fr[2], 0];
            }
        }
        for i in 0..n as usize {
            self.idx[own + i + 1] += self.idx[own + i];
        }
        Ok(contacts.len() as u32)
    }
}

pub fn df4(l: [f64; 3]) -> ([f32; 4], [f32; 4]) {
    let mut hi = [0.0; 4];
    let mut lo = [0.0; 4];
    for k in 0..3 {
        (hi[k], lo[k]) = df(l[k]);
    }
    (hi, lo)
}

/// A host-mappable buffer for one readback of `nsys` status blocks and totals.
pub fn readback_buffer(ctx: &Context, nsys: u32) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: readback_bytes(nsys),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// Copy `size` bytes at `offset` of `src` to the host (blocking). For downloads outside the hot loop.
pub fn download(ctx: &Context, src: &wgpu::Buffer, offset: u64, size: u64) -> Result<Vec<u8>> {
    Ok(download_parts(ctx, &[(src, offset, size)])?.remove(0))
}

/// Copy the byte ranges `parts` (buffer, offset, size; each a multiple of 4) to the host in one
/// submit and one wait (blocking), each range's bytes apart. For downloads outside the hot loop.
pub fn download_parts(ctx: &Context, parts: &[(&wgpu::Buffer, u64, u64)]) -> Result<Vec<Vec<u8>>> {
    let total: u64 = parts.iter().map(|p| p.2).sum();
    if total == 0 {
        return Ok(vec![Vec::new(); parts.len()]);
    }
    let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("download"),
        size: total,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = ctx.device.create_command_encoder(&Default::default());
    let mut at = 0;
    for &(src, offset, size) in parts.iter().filter(|p| p.2 > 0) {
        enc.copy_buffer_to_buffer(src, offset, &staging, at, size);
        at += size;
    }
    ctx.queue.submit([enc.finish()]);
    let bytes = map_read(ctx, &staging, total)?;
    let mut at = 0;
    Ok(parts
        .iter()
        .map(|p| {
            at += p.2 as usize;
            bytes[at - p.2 as usize..at].to_vec()
        })
        .collect())
}

/// Map a MAP_READ buffer after the queued work and return its first `size` bytes.
pub fn map_read(ctx: &Context, buf: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
    let (tx, rx) = std::sync::mpsc::channel();
    buf.slice(..size).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.device.poll(wgpu::PollType::wait_indefinitely())?;
    rx.recv()??;
    let out = buf.slice(..size).get_mapped_range()?.to_vec();
    buf.unmap();
    Ok(out)
}
