//! Downloads outside the hot loop: a system's current neighbour list, its state, the network its
//! micromechanical readings read, and its forces. Each is one submit and one wait.

use super::buffers::{download_parts, from_fixed};
use super::layout::{Body, Status, PAIR_BYTES};
use super::shared::{CONTACT, JMASK};
use super::GpuEngine;
use crate::cell::Cell;
use crate::engine::{ContactHistory, Network, State};
use anyhow::Result;
use std::sync::atomic::Ordering::Relaxed;

/// A byte range of one of the engine's buffers: (buffer, offset, size).
type Range<'a> = (&'a wgpu::Buffer, u64, u64);

/// What a download of system s read: its bodies, its current list's `own` CSR (n + 1 offsets),
/// its pair records and their rolling springs (each empty when not asked for).
struct Parts {
    bodies: Vec<Body>,
    own: Vec<u32>,
    recs: Vec<[u32; 4]>,
    rolls: Vec<[u32; 4]>,
}

impl GpuEngine {
    /// Copy `ranges` to the host in one submit and one wait, counted in the readback bytes.
    fn fetch(&self, ranges: &[Range]) -> Result<Vec<Vec<u8>>> {
        let out = download_parts(&self.ctx, ranges)?;
        self.submits.fetch_add(1, Relaxed);
        let bytes: u64 = ranges.iter().map(|r| r.2).sum();
        self.readback_bytes.fetch_add(bytes, Relaxed);
        Ok(out)
    }

    fn bodies_range(&self, s: usize) -> Range<'_> {
        let size = (self.b.lay.n as usize * std::mem::size_of::<Body>()) as u64;
        (&self.b.body, s as u64 * size, size)
    }

    fn own_range(&self, s: usize, st: &Status) -> Range<'_> {
        let lay = &self.b.lay;
        let n1 = lay.n as u64 + 1;
        let off =
            (s as u64 * lay.idx_len as u64 + lay.at.off_own as u64 + st.parity as u64 * n1) * 4;
        (&self.b.idx, off, n1 * 4)
    }

    /// System s's current pair records from record `from` of its current list's (0: the pairs,
    /// 2 cap: their rolling springs).
    fn records_range(&self, s: usize, st: &Status, from: u64) -> Range<'_> {
        let lay = &self.b.lay;
        let first = s as u64 * lay.pair_stride() as u64 + st.parity as u64 * lay.cap as u64;
        (
            &self.b.pairs,
            (first + from) * PAIR_BYTES,
            st.npairs as u64 * PAIR_BYTES,
        )
    }

    /// System s's current list with its bodies (`bodies`) and its rolling springs (`rolls`,
    /// where the engine has them), in one download.
    fn parts(&self, s: usize, st: &Status, bodies: bool, rolls: bool) -> Result<Parts> {
        let none = (&self.b.body, 0, 0);
        let rolls = rolls && self.b.lay.rolling;
        let ranges = [
            if bodies { self.bodies_range(s) } else { none },
            self.own_range(s, st),
            self.records_range(s, st, 0),
            match rolls {
                true => self.records_range(s, st, 2 * self.b.lay.cap as u64),
                false => none,
            },
        ];
        let out = self.fetch(&ranges)?;
        Ok(Parts {
            bodies: bytemuck::pod_collect_to_vec(&out[0]),
            own: bytemuck::pod_collect_to_vec(&out[1]),
            recs: bytemuck::pod_collect_to_vec(&out[2]),
            rolls: bytemuck::pod_collect_to_vec(&out[3]),
        })
    }

    /// System s's current list: the `own` CSR (n + 1 offsets) and the pair records.
    pub(super) fn current_list(&self, s: usize, st: &Status) -> Result<(Vec<u32>, Vec<[u32; 4]>)> {
        let p = self.parts(s, st, false, false)?;
        Ok((p.own, p.recs))
    }

    pub(super) fn download_state(&self, s: usize, st: &Status, cell: Cell) -> Result<State> {
        let p = self.parts(s, st, true, true)?;
        let v3 = |a: [f32; 4]| -> [f64; 3] { std::array::from_fn(|k| a[k] as f64) };
        Ok(State {
            cell,
            radius: self.sys[s].radius.clone(),
            pos: positions(&p.bodies),
            vel: p.bodies.iter().map(|b| v3(b.v)).collect(),
            omega: p.bodies.iter().map(|b| v3(b.w)).collect(),
            contacts: contacts(&p),
        })
    }

    /// System s's `Network`: its bodies and current list, without the rolling springs.
    pub(super) fn download_network(&self, s: usize, st: &Status, cell: Cell) -> Result<Network> {
        let p = self.parts(s, st, true, false)?;
        Ok(Network {
            cell,
            radius: self.sys[s].radius.clone(),
            pos: positions(&p.bodies),
            contacts: contacts(&p),
        })
    }
}

fn positions(bodies: &[Body]) -> Vec<[f64; 3]> {
    bodies
        .iter()
        .map(|b| std::array::from_fn(|k| from_fixed(b.hi[k], b.lo[k])))
        .collect()
}

/// The open contacts of a downloaded list, sorted by (i, j); `fr` zero where the rolling
/// springs were not downloaded.
fn contacts(p: &Parts) -> Vec<ContactHistory> {
    let f64s = |r: &[u32; 4]| std::array::from_fn(|k| f32::from_bits(r[k]) as f64);
    let mut out = Vec::new();
    for i in 0..p.own.len().saturating_sub(1) {
        for k in p.own[i] as usize..p.own[i + 1] as usize {
            let r = &p.recs[k];
            if r[3] & CONTACT != 0 {
                out.push(ContactHistory {
                    i: i as u32,
                    j: r[3] & JMASK,
                    ft: f64s(r),
                    fr: p.rolls.get(k).map_or([0.0; 3], f64s),
                });
            }
        }
    }
    out
}
