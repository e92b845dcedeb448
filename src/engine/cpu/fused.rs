//! One thread's step: the force pass and the particle pass interleaved a FIRE group at a time, so
//! that each group's pair outputs are gathered while they are still in the nearest caches.
//!
//! The same values as the two passes one after the other. Pairs are sorted by their first
//! particle, so once the force pass has evaluated every pair whose first particle precedes a
//! group's end, each particle of the group has all its pairs evaluated (its second-particle pairs
//! come earlier still), and no later pair reads it: the group can be kicked and drifted at once.

use super::force::ForceContext;
use super::particle::{inv_lmid, Gather};
use super::{CpuEngine, PassOut};
use crate::contact::LANES;
use crate::engine::{FireStep, FIRE_GROUP};
use std::time::Instant;

impl CpuEngine {
    /// `force_pass` then `particle_pass`, interleaved (see the module); returns the particle
    /// pass's output and the seconds spent in the force pass.
    pub(super) fn fused_pass(
        &mut self,
        length_rate: [f64; 3],
        fire: Option<FireStep>,
    ) -> (PassOut, f64) {
        let dt = self.phys.dt;
        let n = self.bodies.len();
        self.groups
            .resize(n.div_ceil(FIRE_GROUP), PassOut::default());
        let mut force_seconds = 0.0;
        let mut done = 0; // blocks evaluated
        for g in 0..self.groups.len() {
            let (first, end) = (g * FIRE_GROUP, ((g + 1) * FIRE_GROUP).min(n));
            let blocks = (self.own_start[end] as usize).div_ceil(LANES);
            let t0 = Instant::now();
            let ctx = ForceContext {
                bodies: &self.bodies[first..],
                base: first,
                cell: self.cell,
                law: self.law,
                length_rate,
                dt,
            };
            let to_pair = |block: usize| (block * LANES).min(self.pairs.len());
            let pairs = &self.pairs[to_pair(done)..to_pair(blocks)];
            let outs = &mut self.outs[done * LANES..blocks * LANES];
            ctx.run(pairs, &mut self.springs[done..blocks], outs);
            force_seconds += t0.elapsed().as_secs_f64();
            done = blocks;
            let gather = Gather {
                outs: &self.outs[..blocks * LANES],
                adj_start: &self.adj_start,
                adj: &self.adj,
                kicks: &self.kicks,
                radius: &self.radius,
                fire,
                dt,
                inv_lmid: inv_lmid(self.cell.length, length_rate, dt),
            };
            self.groups[g] = gather.group(
                first,
                &mut self.bodies[first..end],
                &mut self.motion[first..end],
            );
        }
        (PassOut::combine(&self.groups), force_seconds)
    }
}
