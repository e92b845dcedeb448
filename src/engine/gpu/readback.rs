//! Pipelined readbacks: `request_sums` records the reduction and the copy of its few hundred bytes
//! into a host-mappable buffer from a small pool and returns; `take_sums` waits for that one
//! submission only. A readback that finds a halt hands over to the replay (replay.rs).

use super::buffers::{readback_buffer, readback_bytes, AUX_SLOT, N_TOTALS};
use super::layout::Status;
use super::replay::Op;
use super::{decode_sane, reduce, shared, GpuEngine};
use crate::cell::Cell;
use crate::engine::Sums;
use anyhow::{bail, Result};
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc;

/// A readback on its way to the host.
pub(super) struct InFlight {
    buf: wgpu::Buffer,
    index: wgpu::SubmissionIndex,
    mapped: mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
    cells: Vec<Cell>,
    active: Vec<bool>,
    full: bool,
    /// `state_submits` at its issue.
    state_at: u64,
}

/// A readback that arrived: every system's status block and reduced totals, the cells they
/// belong to, which systems ran, and whether the reduction was full (else the strong and weak
/// fabric were not reduced).
pub(super) struct Readback {
    status: Vec<Status>,
    totals: Vec<[f32; N_TOTALS]>,
    cells: Vec<Cell>,
    active: Vec<bool>,
    full: bool,
}

impl GpuEngine {
    /// Record the reduction of the current state and its copy to a readback buffer, submit, and
    /// start mapping it; returns without waiting.
    pub(super) fn issue_request(&mut self, full: bool) {
        self.write_params(AUX_SLOT, &self.params(&self.zero_rates(), false));
        let ns = self.nsys() as u32;
        let buf = self
            .free
            .pop()
            .unwrap_or_else(|| readback_buffer(&self.ctx, ns));
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.record_pass(&mut enc, |r| {
            r.params(AUX_SLOT);
            reduce::record(r, self.b.lay.n.div_ceil(shared::WG), full);
        });
        let status_bytes = ns as u64 * std::mem::size_of::<Status>() as u64;
        enc.copy_buffer_to_buffer(&self.b.status, 0, &buf, 0, status_bytes);
        let totals = 4 * N_TOTALS as u64;
        for s in 0..ns as u64 {
            enc.copy_buffer_to_buffer(
                &self.b.red,
                (s * self.b.lay.red_len as u64 + self.b.lay.at.red_tot as u64) * 4,
                &buf,
                status_bytes + s * totals,
                totals,
            );
        }
        let index = self.ctx.queue.submit([enc.finish()]);
        self.submits.fetch_add(1, Relaxed);
        let size = readback_bytes(ns);
        self.readback_bytes.fetch_add(size, Relaxed);
        let (tx, rx) = mpsc::channel();
        buf.slice(..size).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.inflight.push_back(InFlight {
            buf,
            index,
            mapped: rx,
            cells: self.sys.iter().map(|s| s.cell).collect(),
            active: self.sys.iter().map(|s| s.active).collect(),
            full,
            state_at: self.state_submits.load(Relaxed),
        });
    }

    /// Wait for the readback `f` alone and return its bytes, its buffer back in the pool.
    pub(super) fn wait(&mut self, f: InFlight) -> Result<(Vec<u8>, InFlight)> {
        self.ctx.device.poll(wgpu::PollType::Wait {
            submission_index: Some(f.index.clone()),
            timeout: None,
        })?;
        f.mapped.recv()??;
        let size = readback_bytes(self.nsys() as u32);
        let bytes = f.buf.slice(..size).get_mapped_range()?.to_vec();
        f.buf.unmap();
        self.free.push(f.buf.clone());
        Ok((bytes, f))
    }

    /// Wait for the oldest readback in flight. After a halt (a stale list, or a neighbour-list
    /// overflow), recover (which replays the steps and readbacks since the last good one) and
    /// wait again.
    pub(super) fn take_one(&mut self) -> Result<Readback> {
        loop {
            let f = self
                .inflight
                .pop_front()
                .ok_or_else(|| anyhow::anyhow!("take_sums without a pending request_sums"))?;
            let (bytes, f) = self.wait(f)?;
            let ns = self.nsys();
            let sb = std::mem::size_of::<Status>();
            let status: Vec<Status> = (0..ns)
                .map(|s| bytemuck::pod_read_unaligned(&bytes[s * sb..(s + 1) * sb]))
                .collect();
            if let Some(s) = status
                .iter()
                .position(|st| st.halt == shared::HALT_MISMATCH)
            {
                bail!(
                    "the GPU's neighbour build of system {s} found other pairs in its second pass                      than in its first (nb_fill against nb_count) on {}: a device or compiler                      fault; rerun with --backend cpu",
                    self.ctx.info.name
                );
            }
            if status.iter().any(|st| st.halt != 0) {
                // Nothing submitted after the halt ran: those readbacks are void, and replayed.
                while let Some(g) = self.inflight.pop_front() {
                    self.wait(g)?;
                }
                self.recover(&status)?;
                continue;
            }
            let totals: Vec<[f32; N_TOTALS]> = (0..ns)
                .map(|s| {
                    let o = ns * sb + s * 4 * N_TOTALS;
                    let mut t = [0f32; N_TOTALS];
                    bytemuck::cast_slice_mut(&mut t).copy_from_slice(&bytes[o..o + 4 * N_TOTALS]);
                    t
                })
                .collect();
            // The log now starts after this readback.
            let first = self
                .log
                .iter()
                .position(|o| matches!(o, Op::Request(..)))
                .expect("every readback in flight has its entry in the log");
            if let Op::Request(scheds, _) = &self.log[first] {
                for (sy, sched) in self.sys.iter_mut().zip(scheds) {
                    sy.sync_schedule = *sched;
                    sy.sync_skip = false;
                }
            }
            self.log.drain(..=first);
            for (sy, cell) in self.sys.iter_mut().zip(&f.cells) {
                sy.sync_cell = *cell;
            }
            self.sync_steps = status[0].steps_done;
            self.newest = Some((f.state_at, status.clone()));
            return Ok(Readback {
                status,
                totals,
                cells: f.cells,
                active: f.active,
                full: f.full,
            });
        }
    }

    pub(super) fn request(&mut self, full: bool) {
        self.log.push(Op::Request(
            self.sys.iter().map(|s| s.schedule).collect(),
            full,
        ));
        self.issue_request(full);
    }

    /// Wait for all submitted work and return the status and totals of the current state; the
    /// readbacks requested before stay queued for `take_sums`.
    pub(super) fn sync(&mut self) -> Result<(Vec<Status>, Vec<[f32; N_TOTALS]>)> {
        while !self.inflight.is_empty() {
            let r = self.take_one()?;
            self.done.push_back(r);
        }
        self.request(true);
        let r = self.take_one()?;
        Ok((r.status, r.totals))
    }

    /// Every system's status block at the current state, after all submitted work: the newest
    /// readback's where nothing changed the state after it (a series row's, right behind its
    /// interval), else a fresh readback's (`sync`). The readbacks requested before stay queued.
    pub(super) fn status_now(&mut self) -> Result<Vec<Status>> {
        while !self.inflight.is_empty() {
            let r = self.take_one()?;
            self.done.push_back(r);
        }
        match &self.newest {
            Some((at, st)) if *at == self.state_submits.load(Relaxed) => Ok(st.clone()),
            _ => Ok(self.sync()?.0),
        }
    }

    /// Sums of a readback for system s (None if it was stopped).
    pub(super) fn decode(r: &Readback, s: usize) -> Result<Option<(Sums, Cell)>> {
        if !r.active[s] {
            return Ok(None);
        }
        let mut sums = decode_sane(&r.totals[s])?;
        if !r.full {
            // The totals buffer still holds an older full reduction's split fabric.
            sums.fabric_strong = [[f64::NAN; 3]; 3];
            sums.fabric_weak = [[f64::NAN; 3]; 3];
        }
        Ok(Some((sums, r.cells[s])))
    }

    pub(super) fn take_readback(&mut self) -> Result<Readback> {
        match self.done.pop_front() {
            Some(r) => Ok(r),
            None => self.take_one(),
        }
    }
}
