//! Recovery from a halt: the log of what was submitted since the last good readback, and its
//! replay from the halted step, after a stale list in the same buffers, after an overflow in
//! buffers with more pair slots (copied over on the GPU).

use super::buffers::Buffers;
use super::layout::{Status, PAIR_BYTES, PAIR_FORCE_BYTES};
use super::{shared, GpuEngine};
use crate::cell::Cell;
use crate::engine::{ListSchedule, Physics, State};
use anyhow::{bail, Result};
use std::sync::atomic::Ordering::Relaxed;

/// One entry of the replay log.
#[derive(Clone)]
pub(super) enum Op {
    /// Steps, with each system's rates and whether it ran.
    Steps(u32, Vec<[f64; 3]>, Vec<bool>),
    /// A readback, with every system's rebuild schedule as it stood there, full or for the servo
    /// only.
    Request(Vec<ListSchedule>, bool),
}

impl GpuEngine {
    /// After a halt at the start of some step, replay the steps that did not run, from the state
    /// at that step exactly (the buffers hold it: fixed-point positions that a round trip through
    /// f64 would round), with a fresh list for the systems that halted: after a list guard
    /// (`engine::ListRule`) in the same buffers, after an overflow in buffers with more pair
    /// slots. The other systems go on as if nothing had happened.
    pub(super) fn recover(&mut self, sts: &[Status]) -> Result<()> {
        let ran = sts[0].steps_done - self.sync_steps;
        let (cells, remaining) = self.split_log(ran);
        let overflow = sts.iter().any(|st| st.halt == shared::HALT_OVERFLOW);
        // The systems that rebuild before the halted step runs again: after a guard those that
        // went stale; after an overflow those that were building (nb_finish marked them).
        let again: Vec<bool> = sts
            .iter()
            .map(|st| {
                if overflow {
                    st.force_rebuild != 0
                } else {
                    st.halt == shared::HALT_STALE
                }
            })
            .collect();
        if !overflow {
            self.replays += again.iter().filter(|&&a| a).count() as u64;
        }
        self.restart_at_halt(ran, &again, overflow, &cells);
        self.sync_steps = sts[0].steps_done;
        if overflow {
            self.grow(sts)?;
        }
        // Clear the halt (the status block's first word) of every system.
        let size = std::mem::size_of::<Status>() as u64;
        for s in 0..self.nsys() as u64 {
            self.ctx
                .queue
                .write_buffer(&self.b.status, s * size, bytemuck::bytes_of(&0u32));
        }
        self.force_rebuild(&again);
        self.build_now(&again);
        self.replay(remaining)
    }

    /// Every system's cell at the halt, `ran` steps after the last good readback, and what of the
    /// log lies after the halt.
    fn split_log(&self, ran: u32) -> (Vec<Cell>, Vec<Op>) {
        let mut todo = ran;
        let mut cells: Vec<Cell> = self.sys.iter().map(|s| s.sync_cell).collect();
        let mut remaining = Vec::new();
        for op in &self.log {
            match op {
                Op::Steps(n, rates, on) => {
                    let done = (*n).min(todo);
                    for _ in 0..done {
                        for s in (0..self.nsys()).filter(|&s| on[s]) {
                            for k in 0..3 {
                                cells[s].length[k] += self.sys[s].phys.dt * rates[s][k];
                            }
                        }
                    }
                    todo -= done;
                    if *n > done {
                        remaining.push(Op::Steps(n - done, rates.clone(), on.clone()));
                    }
                }
                // Every readback not yet taken lies after the halt (the earlier ones came back good).
                Op::Request(..) => remaining.push(op.clone()),
            }
        }
        (cells, remaining)
    }

    /// Every system's schedule and cell at the halted step, `ran` steps after the last good
    /// readback; the systems `again` rebuild before it runs again.
    fn restart_at_halt(&mut self, ran: u32, again: &[bool], overflow: bool, cells: &[Cell]) {
        for (s, sy) in self.sys.iter_mut().enumerate() {
            // The schedule at the halted step, as the CPU engine has it: advanced over the steps
            // that ran, and for a system that rebuilds again over the halted one too (the build
            // before it decides that step); a guard halves its interval. (The first step after a
            // replay does not advance it: the build before it decided that step.)
            let mut sched = sy.sync_schedule;
            let upto = if again[s] { ran + 1 } else { ran };
            for k in 0..upto {
                if !(k == 0 && sy.sync_skip) {
                    sched.step();
                }
            }
            if again[s] && !overflow {
                sched.guard();
            }
            sy.schedule = sched;
            sy.sync_schedule = sched;
            let skip = again[s] || (ran == 0 && sy.sync_skip);
            sy.sync_skip = skip;
            sy.replaying = skip;
            sy.cell = cells[s];
            sy.sync_cell = cells[s];
        }
    }

    /// Submit again what lay after the halt, in order; it becomes the log.
    fn replay(&mut self, remaining: Vec<Op>) -> Result<()> {
        let mut log = Vec::with_capacity(remaining.len());
        for op in remaining {
            match op {
                Op::Steps(n, ref rates, ref on) => {
                    let was: Vec<bool> = self.sys.iter().map(|s| s.active).collect();
                    for (sy, &a) in self.sys.iter_mut().zip(on) {
                        sy.active = a;
                    }
                    self.submit_steps(n, rates)?;
                    for (sy, a) in self.sys.iter_mut().zip(was) {
                        sy.active = a;
                    }
                    log.push(op);
                }
                Op::Request(_, full) => {
                    log.push(Op::Request(
                        self.sys.iter().map(|s| s.schedule).collect(),
                        full,
                    ));
                    self.issue_request(full);
                }
            }
        }
        self.log = log;
        Ok(())
    }

    /// After an overflow: buffers with more pair slots, everything copied over on the GPU (each
    /// system's current list, its reverse CSR and its force slots, the bodies, the counters and
    /// FIRE's state), so that the run goes on exactly.
    pub(super) fn grow(&mut self, sts: &[Status]) -> Result<()> {
        let cap = self.grown_cap(sts)?;
        let nb = self.buffers_of_cap(cap)?;
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        for (src, dst) in [
            (&self.b.status, &nb.status),
            (&self.b.body, &nb.body),
            (&self.b.cnt, &nb.cnt),
            (&self.b.pout, &nb.pout),
        ] {
            enc.copy_buffer_to_buffer(src, 0, dst, 0, src.size().min(dst.size()));
        }
        for (s, st) in sts.iter().enumerate() {
            copy_system(&mut enc, &self.b, &nb, s as u64, st);
        }
        self.ctx.queue.submit([enc.finish()]);
        self.submits.fetch_add(1, Relaxed);
        self.state_submits.fetch_add(1, Relaxed);
        self.b = nb;
        // Readback buffers of the old size still fit: the readback does not depend on the cap.
        Ok(())
    }

    /// The pair slots a system gets after the overflows `sts`: a quarter above the largest need
    /// and at least half again the current slots, within what the adapter's buffers hold.
    fn grown_cap(&self, sts: &[Status]) -> Result<u32> {
        let need = sts.iter().map(|s| s.overflow).max().unwrap_or(0);
        let ns = self.nsys() as u32;
        let max_cap = super::limits::max_pair_slots(&self.ctx.limits, self.b.lay.pair_x) / ns;
        let old = self.b.lay;
        let cap = (need + need / 4).max(old.cap + old.cap / 2).min(max_cap);
        if cap < need {
            bail!(
                "the neighbour list needs {} pairs but this adapter's buffers hold at most {}",
                need,
                max_cap
            );
        }
        Ok(cap)
    }

    /// Buffers of the current shape but `cap` pair slots, uploaded from what the host knows (the
    /// radii, for the properties); `grow` copies everything else over.
    fn buffers_of_cap(&self, cap: u32) -> Result<Buffers> {
        let old = self.b.lay;
        let n = old.n as usize;
        let states: Vec<State> = self
            .sys
            .iter()
            .map(|sy| State {
                cell: sy.cell,
                radius: sy.radius.clone(),
                pos: vec![[0.5; 3]; n],
                vel: vec![[0.0; 3]; n],
                omega: vec![[0.0; 3]; n],
                contacts: Vec::new(),
            })
            .collect();
        let refs: Vec<&State> = states.iter().collect();
        let phys: Vec<Physics> = self.sys.iter().map(|s| s.phys).collect();
        Buffers::new(&self.ctx, &refs, &phys, cap, old.ncell_cap, old.pair_x)
    }
}

/// Record the copy of system `s`'s lists from `from` to `to` (of another cap): its index words,
/// its current pair records and force slots (`st`: its status at the overflow) and FIRE's state.
fn copy_system(enc: &mut wgpu::CommandEncoder, from: &Buffers, to: &Buffers, s: u64, st: &Status) {
    let (old, new) = (from.lay, to.lay);
    let w = 4u64;
    let np = st.npairs as u64;
    let par = st.parity as u64;
    // Index words up to the reverse list keep their offsets; the reverse list its length.
    let (oi, ni) = (s * old.idx_len as u64, s * new.idx_len as u64);
    enc.copy_buffer_to_buffer(
        &from.idx,
        oi * w,
        &to.idx,
        ni * w,
        (old.at.off_rev as u64 + np) * w,
    );
    let rec = PAIR_BYTES;
    let (op, npr) = (
        s * old.pair_stride() as u64 + par * old.cap as u64,
        s * new.pair_stride() as u64 + par * new.cap as u64,
    );
    if np > 0 {
        enc.copy_buffer_to_buffer(&from.pairs, op * rec, &to.pairs, npr * rec, np * rec);
        if old.rolling {
            // The rolling springs, after both lists' records.
            let (o, n) = (op + 2 * old.cap as u64, npr + 2 * new.cap as u64);
            enc.copy_buffer_to_buffer(&from.pairs, o * rec, &to.pairs, n * rec, np * rec);
        }
        let slot = PAIR_FORCE_BYTES;
        enc.copy_buffer_to_buffer(
            &from.pforce,
            s * old.force_stride() as u64 * slot,
            &to.pforce,
            s * new.force_stride() as u64 * slot,
            np * slot,
        );
    }
    let fire = (old.red_len - old.red_fire) as u64;
    enc.copy_buffer_to_buffer(
        &from.red,
        (s * old.red_len as u64 + old.red_fire as u64) * w,
        &to.red,
        (s * new.red_len as u64 + new.red_fire as u64) * w,
        fire * w,
    );
}
