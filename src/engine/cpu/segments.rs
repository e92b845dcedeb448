//! The step in one pass a thread: each thread's segment of the particles has its pairs' forces
//! computed and its particles gathered, kicked and moved, with no wait between the two.
//!
//! Every pair block (`SpringBlock`) is owned by one segment, which alone writes its springs and
//! outputs. A segment's particle may have a pair in another segment's block: the segment keeps a
//! copy of that pair (its "cross" copies) with a spring of its own, seeded from the owner's at
//! every list build and evolved by the same function from the same inputs, so that it holds the
//! same bits as the owner's at every step; the particle's gather entry points at the copy's
//! output. So no thread reads an output another thread writes, and the gather adds the same
//! values in the same order for any thread count. The pass reads the bodies at the step's start
//! and writes their next state into a second buffer (`CpuEngine::next`), so that a segment may
//! read the bodies of another while that one moves its own. One thread runs the two phases
//! (`CpuEngine::passes`): fused, it ran 64 000 spheres about 5 % slower (2026-12-24).

use super::force::{ForceChunks, ForceContext};
use super::particle::ParticleChunks;
use super::shards::Shards;
use super::{PairOut, RollBlock, SpringBlock, FIRE_GROUP, SECOND};
use crate::contact::LANES;
use std::collections::HashMap;

/// One segment's copies of pairs in other segments' blocks, in the order its gathers first use
/// them.
#[derive(Default)]
pub(super) struct Cross {
    pairs: Vec<[u32; 2]>,
    /// Each copy's pair in the list.
    of: Vec<u32>,
    springs: Vec<SpringBlock>,
    /// Empty without rolling resistance.
    rolls: Vec<RollBlock>,
    /// Where the copies' outputs begin in `CpuEngine::outs`, in blocks.
    out_block: usize,
    /// The time the segment's passes took since the segments were made (ns), for the next
    /// bounds (`Segments::balanced`).
    ns: u64,
}

/// The share of the list's pairs the copies may reach for the pass to be fused: past it, a
/// particle order with little locality (a shuffled one: half the pairs of two segments join
/// both), the pass runs as two phases (`CpuEngine::passes`) rather than evaluate so many pairs
/// twice. The LAMMPS deck's copies on two threads are 5 % of its pairs, a generated
/// 1000-sphere sample's 11 %.
const MOST_COPIES: f64 = 0.15;

/// Steps of a list after which the segments' times are read (`Segments::uneven`): a list
/// lasts hundreds of steps, and a bench of a large system may see no build at all.
pub(super) const TIMED_STEPS: u64 = 64;

/// How much longer than the mean the slowest segment's passes may take before the segments
/// are made again with bounds from their times, as a fraction.
const UNEVEN: f64 = 0.03;

/// The particles and pair blocks of each thread's segment.
#[derive(Default)]
pub(super) struct Segments {
    /// Whether the step runs as one pass over the segments (`Pass`): the copies are few enough.
    pub(super) fused: bool,
    /// Segment s moves particles `bounds[s]..bounds[s + 1]` (whole FIRE groups).
    bounds: Vec<usize>,
    /// Segment s owns blocks `owned[s]..owned[s + 1]`: the block of its first particle's first
    /// pair on (the blocks of the list split where the segments' pairs do, to the block).
    owned: Vec<usize>,
    cross: Vec<Cross>,
}

/// The list segments are made for: its pairs, their CSR by first particle, its blocks of
/// `LANES` pairs, and where each particle's gather entries begin.
pub(super) struct List<'a> {
    pub(super) pairs: &'a [[u32; 2]],
    pub(super) own_start: &'a [u32],
    pub(super) adj_start: &'a [u32],
    pub(super) blocks: usize,
}

impl Segments {
    /// The segments of `list`'s particles on `threads` threads (their bounds from `before`'s
    /// times, `balanced`); where they are `fused`, rewrites
    /// `adj`'s entries of pairs outside a particle's segment to their copies'. Returns the
    /// output blocks needed in all (the list's, then the copies').
    pub(super) fn build(
        threads: usize,
        before: &Segments,
        list: List,
        adj: &mut [u32],
        rolling: bool,
    ) -> (Segments, usize) {
        let List {
            pairs,
            own_start,
            adj_start,
            blocks,
        } = list;
        let n = own_start.len() - 1;
        let bounds = before.balanced(n, threads);
        let mut owned: Vec<usize> = bounds
            .iter()
            .map(|&b| own_start[b] as usize / LANES)
            .collect();
        (owned[0], owned[threads]) = (0, blocks);
        let mut out_block = blocks;
        let mut cross = Vec::with_capacity(threads);
        let mut rewrites = Vec::new();
        for s in 0..threads {
            let (mut copies, mut slot) = (Cross::default(), HashMap::new());
            copies.out_block = out_block;
            let mine = owned[s]..owned[s + 1];
            let entries = adj_start[bounds[s]] as usize..adj_start[bounds[s + 1]] as usize;
            for (at, &e) in entries.clone().zip(&adj[entries]) {
                let k = e & !SECOND;
                if mine.contains(&(k as usize / LANES)) {
                    continue;
                }
                let c = *slot.entry(k).or_insert_with(|| {
                    copies.pairs.push(pairs[k as usize]);
                    copies.of.push(k);
                    copies.of.len() - 1
                });
                rewrites.push((at, (out_block * LANES + c) as u32 | (e & SECOND)));
            }
            let copy_blocks = copies.pairs.len().div_ceil(LANES);
            copies.springs = vec![SpringBlock::default(); copy_blocks];
            if rolling {
                copies.rolls = vec![RollBlock::default(); copy_blocks];
            }
            out_block += copy_blocks;
            cross.push(copies);
        }
        let copies: usize = cross.iter().map(|c| c.pairs.len()).sum();
        let fused = threads > 1 && copies as f64 <= MOST_COPIES * pairs.len() as f64;
        if !fused {
            return (Segments::default(), blocks);
        }
        for (at, e) in rewrites {
            adj[at] = e;
        }
        let segments = Segments {
            fused,
            bounds,
            owned,
            cross,
        };
        (segments, out_block)
    }

    /// Bounds of `threads` segments of `n` particles (whole FIRE groups) that would have taken
    /// the same time in the passes since the last build, as far as these segments' times tell
    /// (each segment's time spread evenly over its particles), halfway from these bounds
    /// (a thread that lost its core for a while moves them less); even bounds without times.
    fn balanced(&self, n: usize, threads: usize) -> Vec<usize> {
        let groups = n.div_ceil(FIRE_GROUP);
        let even = (0..=threads).map(|s| (s * groups / threads * FIRE_GROUP).min(n));
        let ns: Vec<f64> = self.cross.iter().map(|c| c.ns as f64).collect();
        let total: f64 = ns.iter().sum();
        if self.bounds.len() != threads + 1 || self.bounds[threads] != n || total <= 0.0 {
            return even.collect();
        }
        let mut bounds = vec![0];
        let (mut q, mut before) = (0, 0.0);
        for s in 1..threads {
            let target = total * s as f64 / threads as f64;
            while q + 1 < threads && before + ns[q] < target {
                before += ns[q];
                q += 1;
            }
            let (a, b) = (self.bounds[q] as f64, self.bounds[q + 1] as f64);
            let at = a + (b - a) * ((target - before) / ns[q].max(1.0)).min(1.0);
            let at = 0.5 * (at + self.bounds[s] as f64);
            let at = (at / FIRE_GROUP as f64).round() as usize * FIRE_GROUP;
            bounds.push(at.clamp(bounds[s - 1], n));
        }
        bounds.push(n);
        bounds
    }

    /// Every copy's springs set to its pair's (`springs`, `rolls`: the list's): after a build,
    /// and after any pass that changed the list's springs but not the copies'.
    pub(super) fn seed(&mut self, springs: &[SpringBlock], rolls: &[RollBlock]) {
        for copies in &mut self.cross {
            for (c, &k) in copies.of.iter().enumerate() {
                let (from, l) = (k as usize / LANES, k as usize % LANES);
                let (to, m) = (c / LANES, c % LANES);
                let block = &mut copies.springs[to];
                for a in 0..3 {
                    block.ft[a][m] = springs[from].ft[a][l];
                }
                block.flags[m] = springs[from].flags[l];
                if let (Some(r), Some(f)) = (copies.rolls.get_mut(to), rolls.get(from)) {
                    for a in 0..3 {
                        r[a][m] = f[a][l];
                    }
                }
            }
        }
    }

    /// Whether the slowest segment's passes took `UNEVEN` longer than the mean since the
    /// segments were made (fused, on several segments).
    pub(super) fn uneven(&self) -> bool {
        let ns = self.cross.iter().map(|c| c.ns as f64);
        let (most, total) = ns.fold((0.0, 0.0), |(m, t), x| (x.max(m), t + x));
        self.fused && self.len() > 1 && most * self.len() as f64 > (1.0 + UNEVEN) * total
    }

    /// Copies all segments keep (for the memory count).
    pub(super) fn copies(&self) -> usize {
        self.cross.iter().map(|c| c.pairs.len()).sum()
    }

    pub(super) fn len(&self) -> usize {
        self.cross.len()
    }

    /// The bounds, the blocks owned and the copies, for a `Pass`.
    pub(super) fn parts(&mut self) -> (&[usize], &[usize], Shards<'_, Cross>) {
        (&self.bounds, &self.owned, Shards::new(&mut self.cross))
    }
}

/// One step's pass over the segments: segment s's job (`run`) is one chunk of a team phase.
pub(super) struct Pass<'a> {
    pub(super) bounds: &'a [usize],
    pub(super) owned: &'a [usize],
    pub(super) cross: Shards<'a, Cross>,
    pub(super) own_start: &'a [u32],
    /// Particles a run of the gathers (`CpuEngine::chunk`): each run's own blocks are evaluated
    /// just before it, so that its outputs are gathered while they are in the cache.
    pub(super) chunk: usize,
    pub(super) force: ForceChunks<'a>,
    pub(super) ctx: ForceContext<'a>,
    pub(super) particles: ParticleChunks<'a>,
    pub(super) outs: Shards<'a, PairOut>,
    pub(super) moments: Shards<'a, [f64; 4]>,
}

impl Pass<'_> {
    /// Segment `s`: its copies' forces, then run by run, its own blocks' forces up to the
    /// run's last pair and the run's particles.
    ///
    /// # Safety
    /// Segment `s` runs once in the phase, and no other chunk of it runs a segment's pass.
    pub(super) unsafe fn run(&self, s: usize) {
        let start = std::time::Instant::now();
        let copies = &mut self.cross.part(s..s + 1)[0];
        let blocks = copies.springs.len();
        let force = ForceChunks::new(
            &copies.pairs,
            &[],
            &mut copies.springs,
            &mut copies.rolls,
            self.ctx,
        )
        .with_outputs_at(copies.out_block);
        force.run_blocks(
            self.particles.bodies(),
            &self.outs,
            &self.moments,
            0..blocks,
        );
        let (first, end, last) = (self.bounds[s], self.bounds[s + 1], self.owned[s + 1]);
        let mut block = self.owned[s];
        for from in (first..end).step_by(self.chunk) {
            let to = (from + self.chunk).min(end);
            let upto = (self.own_start[to] as usize)
                .div_ceil(LANES)
                .clamp(block, last);
            let bodies = self.particles.bodies();
            self.force
                .run_blocks(bodies, &self.outs, &self.moments, block..upto);
            block = upto;
            self.particles.run(&self.outs, &self.moments, from, to);
        }
        // A segment without particles may still own the list's last block.
        let bodies = self.particles.bodies();
        self.force
            .run_blocks(bodies, &self.outs, &self.moments, block..last);
        copies.ns += start.elapsed().as_nanos() as u64;
    }
}
