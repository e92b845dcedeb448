//! The neighbour list: cell-list binning (O(N)) into an outer list of a wider skin, the half list
//! of pairs (i < j) sorted by (i, j) taken from it, the tangential history carried from the old
//! list, and each particle's pairs for the gather.
//!
//! Two levels, because a thin skin lists few open pairs (a faster force pass) but goes stale
//! often, and binning costs some 30 distance tests a particle where taking the list from the
//! outer one costs its four pairs: most rebuilds are filters of the outer list, and the outer
//! list is binned again only when it could miss a pair of the inner one.

use super::shards::Shards;
use super::{lane, share, CpuEngine, RollBlock, SpringBlock, IN_CONTACT, SECOND};
use crate::cell::Cell;
use crate::contact::LANES;
use crate::engine::{strain_since, ContactHistory, ListRule};
use crate::vec3::dot;

/// The outer skin in inner skins: the outer list is binned again about once for every
/// `OUTER_SKINS` − 1 filters.
const OUTER_SKINS: f64 = 10.0;

/// The outer list: every pair (i < j) closer than r_i + r_j + `skin` at its build, sorted by
/// (i, j), and what says whether it still holds every pair of the inner list.
#[derive(Default)]
pub(super) struct Outer {
    /// Whether `pairs` is a build of this engine's (none at the start).
    built: bool,
    /// Outer builds so far.
    pub(super) builds: u64,
    pairs: Vec<[u32; 2]>,
    /// The outer skin (m): `OUTER_SKINS` inner skins, at most what the minimum image allows.
    skin: f64,
    /// Each particle's displacement since the outer build (m), as the inner list's `disp`.
    disp: Vec<[f64; 3]>,
    /// Cell lengths at the outer build.
    length: [f64; 3],
}

impl Outer {
    /// An outer list of `OUTER_SKINS` × `skin`, capped at the largest skin the minimum image
    /// allows (`MAX_SKIN_OVER_DMAX`, the config's limit too).
    pub(super) fn new(skin: f64, max_radius: f64) -> Self {
        let cap = crate::cell::MAX_SKIN_OVER_DMAX * 2.0 * max_radius;
        Outer {
            skin: (OUTER_SKINS * skin).min(cap).max(skin),
            ..Outer::default()
        }
    }
}

/// Particles binned into cells at least one listing distance wide, as a counting sort.
struct Bins {
    /// Cells along each axis.
    nc: [usize; 3],
    /// CSR over cells: particles `order[start[c]..start[c + 1]]` lie in cell `c`.
    start: Vec<u32>,
    order: Vec<u32>,
    /// Positions in `order`'s order, so that scanning a cell reads contiguous memory.
    pos: Vec<[f64; 3]>,
}

impl Bins {
    fn new(s: &[[f64; 3]], length: [f64; 3], cutoff: f64) -> Self {
        // Bins beyond 2·∛n a side hold nothing but memory: a cell far larger than its spheres
        // (sample.grid_spacing = 1e300) is binned coarser, which the sorted list never sees.
        let most = (2.0 * (s.len().max(1) as f64).cbrt()).ceil() as usize;
        let nc: [usize; 3] =
            std::array::from_fn(|k| ((length[k] / cutoff).floor() as usize).clamp(1, most));
        let mut bins = Bins {
            nc,
            start: vec![0; nc[0] * nc[1] * nc[2] + 1],
            order: vec![0; s.len()],
            pos: vec![[0.0; 3]; s.len()],
        };
        let cells: Vec<usize> = s.iter().map(|s| bins.flat(bins.cell_of(s))).collect();
        for &c in &cells {
            bins.start[c + 1] += 1;
        }
        for c in 0..bins.start.len() - 1 {
            bins.start[c + 1] += bins.start[c];
        }
        let mut fill = bins.start.clone();
        for (i, &c) in cells.iter().enumerate() {
            let at = fill[c] as usize;
            bins.order[at] = i as u32;
            bins.pos[at] = s[i];
            fill[c] += 1;
        }
        bins
    }

    fn cell_of(&self, s: &[f64; 3]) -> [usize; 3] {
        let nc = self.nc;
        std::array::from_fn(|k| ((s[k] * nc[k] as f64) as usize).min(nc[k] - 1))
    }

    fn flat(&self, c: [usize; 3]) -> usize {
        (c[0] * self.nc[1] + c[1]) * self.nc[2] + c[2]
    }

    /// Distinct neighbouring cells of `c` along an axis of `m` cells (fewer than 3: no
    /// duplicates), in increasing order, and how many there are.
    fn neighbours(c: usize, m: usize) -> ([usize; 3], usize) {
        let mut v = [(c + m - 1) % m, c, (c + 1) % m];
        v.sort_unstable();
        let mut len = 1;
        for k in 1..3 {
            if v[k] != v[len - 1] {
                v[len] = v[k];
                len += 1;
            }
        }
        (v, len)
    }

    /// Push every j > i within `rc(j)` of particle i (at `si`) onto `out`, in no order. Cells
    /// along the last axis are adjacent in `order`, so each (x, y) neighbour row of up to three
    /// cells is scanned as one run where it does not wrap.
    fn candidates(
        &self,
        i: usize,
        si: &[f64; 3],
        cell: &Cell,
        rc: impl Fn(usize) -> f64,
        out: &mut Vec<u32>,
    ) {
        let ci = self.cell_of(si);
        let (xa, na) = Self::neighbours(ci[0], self.nc[0]);
        let (xb, nb) = Self::neighbours(ci[1], self.nc[1]);
        let (xc, ncc) = Self::neighbours(ci[2], self.nc[2]);
        // The z cells as runs of consecutive cells: one run unless the row wraps (or is short).
        let one_run = ncc == 3 && xc[2] == xc[0] + 2;
        let runs: &[(usize, usize)] = &if one_run {
            [(xc[0], xc[2]), (0, 0), (0, 0)]
        } else {
            [(xc[0], xc[0]), (xc[1], xc[1]), (xc[2], xc[2])]
        }[..if one_run { 1 } else { ncc }];
        for &a in &xa[..na] {
            for &b in &xb[..nb] {
                for &(c0, c1) in runs {
                    let lo = self.start[self.flat([a, b, c0])] as usize;
                    let hi = self.start[self.flat([a, b, c1]) + 1] as usize;
                    for (&j, sj) in self.order[lo..hi].iter().zip(&self.pos[lo..hi]) {
                        if (j as usize) <= i {
                            continue;
                        }
                        let (_, dx) = cell.branch(si, sj);
                        let r = rc(j as usize);
                        if dot(dx, dx) < r * r {
                            out.push(j);
                        }
                    }
                }
            }
        }
    }
}

/// Pairs in a chunk of a rebuild's parallel passes over the lists (a multiple of `LANES`, so that
/// a chunk's springs are whole blocks).
const LIST_CHUNK: usize = 4096;

/// The springs a rebuild carries over, sorted by pair: random access, so that each chunk of the
/// new list finds its first old pair by bisection.
trait Carried: Sync {
    fn len(&self) -> usize;
    /// Pair `o`'s (i, j) as one integer, in the same order.
    fn key(&self, o: usize) -> u64;
    /// Pair `o`'s tangential and rolling springs, if it is in contact.
    fn spring(&self, o: usize) -> Option<([f64; 3], [f64; 3])>;
}

/// (i, j) as one integer, in (i, j) order.
fn key(p: [u32; 2]) -> u64 {
    (p[0] as u64) << 32 | p[1] as u64
}

impl Carried for [ContactHistory] {
    fn len(&self) -> usize {
        <[ContactHistory]>::len(self)
    }
    fn key(&self, o: usize) -> u64 {
        key([self[o].i, self[o].j])
    }
    fn spring(&self, o: usize) -> Option<([f64; 3], [f64; 3])> {
        Some((self[o].ft, self[o].fr))
    }
}

/// The list before a rebuild: its pairs and their springs.
struct OldList {
    pairs: Vec<[u32; 2]>,
    springs: Vec<SpringBlock>,
    /// Empty without rolling resistance.
    rolls: Vec<RollBlock>,
}

impl Carried for OldList {
    fn len(&self) -> usize {
        self.pairs.len()
    }
    fn key(&self, o: usize) -> u64 {
        key(self.pairs[o])
    }
    fn spring(&self, o: usize) -> Option<([f64; 3], [f64; 3])> {
        let (block, l) = (&self.springs[o / LANES], o % LANES);
        let fr = self.rolls.get(o / LANES).map_or([0.0; 3], |b| lane(b, l));
        (block.flags[l] & IN_CONTACT != 0).then(|| (lane(&block.ft, l), fr))
    }
}

impl CpuEngine {
    /// Rebuild the neighbour list, carrying the tangential history of `old` (sorted by (i, j))
    /// into the new list.
    pub(super) fn rebuild(&mut self, old: &[ContactHistory]) {
        self.rebuild_from(old);
    }

    /// Rebuild the neighbour list, carrying the current contacts' springs into it.
    pub(super) fn rebuild_carrying(&mut self) {
        let old = OldList {
            pairs: std::mem::take(&mut self.pairs),
            springs: std::mem::take(&mut self.springs),
            rolls: std::mem::take(&mut self.rolls),
        };
        self.rebuild_from(&old);
    }

    /// Rebuild the neighbour list, carrying the springs of `old`.
    fn rebuild_from(&mut self, old: &(impl Carried + ?Sized)) {
        self.list_pairs();
        self.carry_history(old);
        self.segment();
        self.chunk_blocks();
        self.max_disp2 = 0.0;
        self.build_length = self.cell.length;
        self.rebuilds += 1;
    }

    /// The list's adjacency and its segments for the step's pass (`segments.rs`), with their
    /// copies' springs set to the list's: at a build, and again where the segments' times ask
    /// for other bounds (`CpuEngine::step`).
    pub(super) fn segment(&mut self) {
        self.adjacency();
        let rolling = self.law.rolling.is_some();
        let list = super::segments::List {
            pairs: &self.pairs,
            own_start: &self.own_start,
            adj_start: &self.adj_start,
            blocks: self.springs.len(),
        };
        let (segments, out_blocks) = super::segments::Segments::build(
            self.threads,
            &self.segments,
            list,
            &mut self.adj,
            rolling,
        );
        self.segments = segments;
        self.segments.seed(&self.springs, &self.rolls);
        // Every output is written by the force pass before anything reads it.
        self.outs.resize(out_blocks * LANES, Default::default());
        if rolling {
            self.moments.resize(self.outs.len(), [0.0; 4]);
        }
        self.since_segmented = 0;
    }

    /// Every pair (i < j) closer than r_i + r_j + skin, sorted by (i, j), and its CSR by i: the
    /// outer list's pairs that are, the outer list binned again first where it could miss one
    /// (its displacements and strain against the skins' difference, as `ListRule` decides the
    /// inner list), the same list as binning itself would give. The displacements since the
    /// inner build start again from zero.
    fn list_pairs(&mut self) {
        let (n, chunk) = (self.motion.len(), self.chunk);
        self.outer.disp.resize(n, [0.0; 3]);
        let mut maxima = vec![0.0f64; self.chunks()];
        {
            let (disp, motion) = (
                Shards::new(&mut self.outer.disp),
                Shards::new(&mut self.motion),
            );
            let max = Shards::new(&mut maxima);
            // SAFETY: chunk c touches particles and maximum c alone.
            self.team.phases([max.len()], &|_, c| unsafe {
                let r = c * chunk..((c + 1) * chunk).min(n);
                let mut m: f64 = 0.0;
                for (d, mo) in disp.part(r.clone()).iter_mut().zip(motion.part(r)) {
                    for k in 0..3 {
                        d[k] += mo.disp[k];
                    }
                    mo.disp = [0.0; 3];
                    m = m.max(dot(*d, *d));
                }
                max.part(c..c + 1)[0] = m;
            });
        }
        let max_d2 = maxima.into_iter().fold(0.0, f64::max);
        let outer = &self.outer;
        let rule = ListRule {
            skin: outer.skin - self.phys.skin,
            cutoff: 2.0 * self.max_radius + outer.skin,
        };
        let strain = strain_since(self.cell.length, outer.length);
        if !outer.built || rule.stale(max_d2.sqrt(), strain) {
            self.bin_outer();
        }
        self.filter_outer();
    }

    /// The inner list from the outer one: its pairs within r_i + r_j + skin now (the test
    /// `Bins::candidates` makes), and their CSR by i. Each chunk of the outer list is filtered
    /// into its place in a scratch list, then moved to its place in the list.
    fn filter_outer(&mut self) {
        let (skin, cell) = (self.phys.skin, self.cell);
        let (bodies, radius) = (&self.bodies, &self.radius);
        let outer = &self.outer;
        let m = outer.pairs.len();
        let chunks = m.div_ceil(LIST_CHUNK);
        let mut kept = vec![[0u32; 2]; m];
        let mut counts = vec![0usize; chunks];
        {
            let (from, kept) = (&outer.pairs, Shards::new(&mut kept));
            let count = Shards::new(&mut counts);
            // SAFETY: chunk c writes its own pairs and count.
            self.team.phases([chunks], &|_, c| unsafe {
                let r = c * LIST_CHUNK..((c + 1) * LIST_CHUNK).min(m);
                let to = kept.part(r.clone());
                // Every outer pair written, the next one over it where it is too far apart: a
                // quarter of them are, in no order a branch could predict.
                let mut len = 0;
                for &[a, b] in &from[r] {
                    let (_, dx) = cell.branch(&bodies[a as usize].s, &bodies[b as usize].s);
                    let r = radius[a as usize] + radius[b as usize] + skin;
                    to[len] = [a, b];
                    len += (dot(dx, dx) < r * r) as usize;
                }
                count.part(c..c + 1)[0] = len;
            });
        }
        let starts: Vec<usize> = std::iter::once(0)
            .chain(counts.iter().scan(0, |at, &k| {
                *at += k;
                Some(*at)
            }))
            .collect();
        let (n, chunk, particle_chunks) = (bodies.len(), self.chunk, self.chunks());
        let pairs = &mut self.pairs;
        pairs.clear();
        pairs.resize(starts[chunks], [0; 2]);
        self.own_start.resize(n + 1, 0);
        let own = Shards::new(&mut self.own_start);
        let (kept, to) = (&kept, Shards::new(pairs));
        // SAFETY: phase 0's chunk c writes its own run of the list; phase 1's chunk c the CSR
        // of its own particles, reading the list.
        self.team.phases([chunks, particle_chunks], &|p, c| unsafe {
            match p {
                0 => to
                    .part(starts[c]..starts[c + 1])
                    .copy_from_slice(&kept[c * LIST_CHUNK..][..counts[c]]),
                _ => {
                    let list = to.all();
                    let (first, end) = (c * chunk, ((c + 1) * chunk).min(n));
                    let mut k = list.partition_point(|p| (p[0] as usize) < first);
                    for (i, at) in (first..end).zip(own.part(first..end)) {
                        *at = k as u32;
                        while k < list.len() && list[k][0] as usize == i {
                            k += 1;
                        }
                    }
                }
            }
        });
        self.own_start[n] = self.pairs.len() as u32;
    }

    /// Bin the particles and list the outer pairs afresh.
    fn bin_outer(&mut self) {
        let n = self.bodies.len();
        let skin = self.outer.skin;
        let s: Vec<[f64; 3]> = self.bodies.iter().map(|b| b.s).collect();
        let bins = Bins::new(&s, self.cell.length, 2.0 * self.max_radius + skin);
        let (radius, cell) = (&self.radius, self.cell);
        // One list per thread's share of the particles, each particle's partners sorted, and
        // where each particle's partners end in it.
        let per = share(n, self.threads);
        let mut lists: Vec<(usize, Vec<u32>, Vec<u32>)> = (0..n.div_ceil(per))
            .map(|t| (t * per, Vec::new(), Vec::new()))
            .collect();
        self.team.each(&mut lists, |(first, js, ends)| {
            for (o, si) in s[*first..(*first + per).min(n)].iter().enumerate() {
                let i = *first + o;
                let from = js.len();
                bins.candidates(i, si, &cell, |j| radius[i] + radius[j] + skin, js);
                js[from..].sort_unstable();
                ends.push(js.len() as u32);
            }
        });
        // Each share's pairs into its place in the outer list.
        let mut at = vec![0];
        for (_, js, _) in &lists {
            at.push(at.last().unwrap() + js.len());
        }
        let outer = &mut self.outer;
        outer.pairs.clear();
        outer.pairs.resize(*at.last().unwrap(), [0; 2]);
        let to = Shards::new(&mut outer.pairs);
        // SAFETY: share t writes its own run of the list.
        self.team.phases([lists.len()], &|_, t| unsafe {
            let (first, js, ends) = &lists[t];
            let to = to.part(at[t]..at[t + 1]);
            let mut from = 0;
            for (o, &end) in ends.iter().enumerate() {
                let end = end as usize;
                for (p, &j) in to[from..end].iter_mut().zip(&js[from..end]) {
                    *p = [(first + o) as u32, j];
                }
                from = end;
            }
        });
        outer.built = true;
        outer.builds += 1;
        outer.disp.iter_mut().for_each(|d| *d = [0.0; 3]);
        outer.length = self.cell.length;
    }

    /// Where each chunk's blocks begin (see `CpuEngine::force_chunks`): the blocks split evenly.
    fn chunk_blocks(&mut self) {
        self.force_chunks = even_split(self.springs.len(), self.chunks());
    }

    /// The springs of the new list (and its rolling springs, with rolling resistance): both
    /// lists are sorted by (i, j), so one merge a chunk of the new list, from its first pair's
    /// place in the old one, finds every old contact.
    fn carry_history(&mut self, old: &(impl Carried + ?Sized)) {
        let pairs = &self.pairs;
        let m = pairs.len();
        let mut springs = vec![SpringBlock::default(); m.div_ceil(LANES)];
        let rolling = self.law.rolling.is_some();
        let mut rolls = vec![RollBlock::default(); if rolling { springs.len() } else { 0 }];
        let to = Shards::new(&mut springs);
        let to_rolls = Shards::new(&mut rolls);
        // SAFETY: chunk c writes the blocks of its own pairs.
        self.team.phases([m.div_ceil(LIST_CHUNK)], &|_, c| unsafe {
            let (from, end) = (c * LIST_CHUNK, ((c + 1) * LIST_CHUNK).min(m));
            let blocks = to.part(from / LANES..end.div_ceil(LANES));
            let roll_blocks = match rolling {
                true => to_rolls.part(from / LANES..end.div_ceil(LANES)),
                false => &mut [],
            };
            let first = key(pairs[from]);
            let (mut lo, mut hi) = (0, old.len());
            while lo < hi {
                let mid = (lo + hi) / 2;
                if old.key(mid) < first {
                    lo = mid + 1;
                } else {
                    hi = mid;
                }
            }
            let mut o = lo;
            for (k, &pair) in pairs[from..end].iter().enumerate() {
                let pair = key(pair);
                while o < old.len() && old.key(o) < pair {
                    o += 1;
                }
                if o < old.len() && old.key(o) == pair {
                    if let Some((ft, fr)) = old.spring(o) {
                        let b = &mut blocks[k / LANES];
                        for a in 0..3 {
                            b.ft[a][k % LANES] = ft[a];
                        }
                        b.flags[k % LANES] = IN_CONTACT;
                        if let Some(r) = roll_blocks.get_mut(k / LANES) {
                            for a in 0..3 {
                                r[a][k % LANES] = fr[a];
                            }
                        }
                    }
                }
                // An old contact missing from the new list is farther apart than
                // r_i + r_j + skin, so it has opened and its spring is rightly forgotten.
            }
        });
        self.springs = springs;
        self.rolls = rolls;
    }

    /// Each particle's pairs as its gather adds them (see `CpuEngine::adj`): its own pairs, then
    /// those where it is second in pair order, placed through counts of each share of the
    /// pairs (a counting sort whose shares run side by side).
    fn adjacency(&mut self) {
        let n = self.bodies.len();
        let m = self.pairs.len();
        self.adj_start.resize(n + 1, 0);
        self.adj.clear();
        self.adj.resize(2 * m, 0);
        let (mut counts, sums) = self.count_adjacency();
        let mut at = 0;
        let offsets: Vec<u32> = sums
            .iter()
            .map(|&s| {
                at += s;
                at - s
            })
            .collect();
        self.adj_start[n] = at;
        self.place_adjacency(&mut counts, &offsets);
    }

    /// The counting sort's counts, `counts[s * n + j]` the pairs of share s where j is second,
    /// and each particle's degree in `adj_start`; with each chunk's sum of degrees.
    fn count_adjacency(&mut self) -> (Vec<u32>, Vec<u32>) {
        let n = self.bodies.len();
        let m = self.pairs.len();
        let shares = self.threads;
        let per = share(m, shares);
        let mut counts = vec![0u32; shares * n];
        let (pairs, own) = (&self.pairs, &self.own_start);
        let (chunk, chunks) = (self.chunk, self.chunks());
        let mut sums = vec![0u32; chunks];
        {
            let count = Shards::new(&mut counts);
            let sum = Shards::new(&mut sums);
            let start = Shards::new(&mut self.adj_start);
            // SAFETY: phase 0's share s writes its counts alone; phase 1's chunk c the starts
            // and sum of its own particles, reading the counts.
            self.team.phases([shares, chunks], &|p, c| unsafe {
                match p {
                    0 => {
                        let mine = count.part(c * n..(c + 1) * n);
                        for pair in &pairs[(c * per).min(m)..((c + 1) * per).min(m)] {
                            mine[pair[1] as usize] += 1;
                        }
                    }
                    _ => {
                        let (first, end) = (c * chunk, ((c + 1) * chunk).min(n));
                        let all = count.all();
                        let mut total = 0;
                        for (i, deg) in (first..end).zip(start.part(first..end)) {
                            let second: u32 = (0..shares).map(|s| all[s * n + i]).sum();
                            *deg = own[i + 1] - own[i] + second;
                            total += *deg;
                        }
                        sum.part(c..c + 1)[0] = total;
                    }
                }
            });
        }
        (counts, sums)
    }

    /// Turn the degrees into starts (chunk c's first at `offsets[c]`) and write every particle's
    /// own entries, then each share's second entries at the places its `counts` keep.
    fn place_adjacency(&mut self, counts: &mut [u32], offsets: &[u32]) {
        let n = self.bodies.len();
        let m = self.pairs.len();
        let shares = self.threads;
        let per = share(m, shares);
        let (pairs, own) = (&self.pairs, &self.own_start);
        let (chunk, chunks) = (self.chunk, self.chunks());
        let count = Shards::new(counts);
        let (start, adj) = (Shards::new(&mut self.adj_start), Shards::new(&mut self.adj));
        // SAFETY: phase 0's chunk c writes its own particles' starts, own entries and places
        // (in each share's counts); phase 1's share s writes the second entries of its own
        // pairs, at places no other share's pairs take, advancing its own counts.
        self.team.phases([chunks, shares], &|p, c| unsafe {
            match p {
                0 => {
                    let (first, end) = (c * chunk, ((c + 1) * chunk).min(n));
                    let mut at = offsets[c];
                    for (i, s) in (first..end).zip(start.part(first..end)) {
                        let deg = *s;
                        *s = at;
                        let (o0, o1) = (own[i], own[i + 1]);
                        let entries = adj.part(at as usize..(at + o1 - o0) as usize);
                        for (e, k) in entries.iter_mut().zip(o0..o1) {
                            *e = k;
                        }
                        let mut next = at + o1 - o0;
                        for s in 0..shares {
                            let slot = count.raw().add(s * n + i);
                            let k = *slot;
                            *slot = next;
                            next += k;
                        }
                        at += deg;
                    }
                }
                _ => {
                    let places = count.part(c * n..(c + 1) * n);
                    let adj = adj.raw();
                    let from = (c * per).min(m);
                    for (k, pair) in (from..).zip(&pairs[from..((c + 1) * per).min(m)]) {
                        let place = &mut places[pair[1] as usize];
                        adj.add(*place as usize).write(k as u32 | SECOND);
                        *place += 1;
                    }
                }
            }
        });
    }
}

/// The bounds of `parts` contiguous runs of `items`, as even as whole items allow (their sizes
/// differ by one at most): `parts + 1` bounds from 0 to `items` (`[0]` for no part).
fn even_split(items: usize, parts: usize) -> Vec<u32> {
    (0..=parts)
        .map(|c| (c * items).checked_div(parts).unwrap_or(0) as u32)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::even_split;

    #[test]
    fn an_even_split_covers_every_item_once_in_runs_within_one_of_each_other() {
        assert_eq!(even_split(0, 0), vec![0]);
        assert_eq!(even_split(5, 0), vec![0]);
        assert_eq!(even_split(10, 4), vec![0, 2, 5, 7, 10]);
        for (items, parts) in [(0, 3), (7, 7), (3, 8), (1001, 16), (123_457, 42)] {
            let b = even_split(items, parts);
            assert_eq!((b.len(), b[0], b[parts]), (parts + 1, 0, items as u32));
            let sizes: Vec<u32> = b.windows(2).map(|w| w[1] - w[0]).collect();
            let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
            assert!(hi - lo <= 1, "{items} in {parts}: {sizes:?}");
        }
    }
}
