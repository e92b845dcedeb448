//! The neighbour list: cell-list binning (O(N)) into an outer list of a wider skin, the half list
//! of pairs (i < j) sorted by (i, j) taken from it, the tangential history carried from the old
//! list, and each particle's pairs for the gather.
//!
//! Two levels, because a thin skin lists few open pairs (a faster force pass) but goes stale
//! often, and binning costs some 30 distance tests a particle where taking the list from the
//! outer one costs its four pairs: most rebuilds are filters of the outer list, and the outer
//! list is binned again only when it could miss a pair of the inner one.

use super::{lane, share, CpuEngine, SpringBlock, CHUNK, IN_CONTACT, SECOND};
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
        let nc: [usize; 3] =
            std::array::from_fn(|k| ((length[k] / cutoff).floor() as usize).max(1));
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

impl CpuEngine {
    /// Rebuild the neighbour list, carrying the tangential history of `old` (sorted by (i, j))
    /// into the new list.
    pub(super) fn rebuild(&mut self, old: &[ContactHistory]) {
        let old = old.iter().map(|h| ([h.i, h.j], h.ft));
        self.rebuild_from(old);
    }

    /// Rebuild the neighbour list, carrying the current contacts' springs into it.
    pub(super) fn rebuild_carrying(&mut self) {
        let (pairs, springs) = (
            std::mem::take(&mut self.pairs),
            std::mem::take(&mut self.springs),
        );
        let old = pairs.iter().enumerate().filter_map(|(k, &pair)| {
            let block = &springs[k / LANES];
            (block.flags[k % LANES] & IN_CONTACT != 0).then(|| (pair, lane(&block.ft, k % LANES)))
        });
        self.rebuild_from(old);
    }

    /// Rebuild the neighbour list, carrying the springs `old` ((i, j) and ft, sorted by (i, j)).
    fn rebuild_from(&mut self, old: impl Iterator<Item = ([u32; 2], [f64; 3])>) {
        self.list_pairs();
        self.springs = carry_history(&self.pairs, old);
        // Every output is written by the force pass before anything reads it.
        self.outs
            .resize(self.springs.len() * LANES, Default::default());
        self.adjacency();
        self.chunk_blocks();
        for m in &mut self.motion {
            m.disp = [0.0; 3];
        }
        self.max_disp2 = 0.0;
        self.build_length = self.cell.length;
        self.rebuilds += 1;
    }

    /// Every pair (i < j) closer than r_i + r_j + skin, sorted by (i, j), and its CSR by i: the
    /// outer list's pairs that are, the outer list binned again first where it could miss one
    /// (its displacements and strain against the skins' difference, as `ListRule` decides the
    /// inner list), the same list as binning itself would give.
    fn list_pairs(&mut self) {
        let outer = &mut self.outer;
        let mut max_d2: f64 = 0.0;
        outer.disp.resize(self.motion.len(), [0.0; 3]);
        for (d, m) in outer.disp.iter_mut().zip(&self.motion) {
            for k in 0..3 {
                d[k] += m.disp[k];
            }
            max_d2 = max_d2.max(dot(*d, *d));
        }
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
    /// `Bins::candidates` makes), and their CSR by i.
    fn filter_outer(&mut self) {
        let (skin, cell) = (self.phys.skin, self.cell);
        let (bodies, radius) = (&self.bodies, &self.radius);
        // Every outer pair written, the next one over it where it is too far apart: a quarter
        // of them are, in no order a branch could predict.
        let pairs = &mut self.pairs;
        pairs.resize(self.outer.pairs.len(), [0; 2]);
        let mut len = 0;
        for &[a, b] in &self.outer.pairs {
            let (_, dx) = cell.branch(&bodies[a as usize].s, &bodies[b as usize].s);
            let r = radius[a as usize] + radius[b as usize] + skin;
            pairs[len] = [a, b];
            len += (dot(dx, dx) < r * r) as usize;
        }
        pairs.truncate(len);
        self.own_start.clear();
        self.own_start.resize(bodies.len() + 1, 0);
        for p in pairs.iter() {
            self.own_start[p[0] as usize + 1] += 1;
        }
        for i in 0..bodies.len() {
            self.own_start[i + 1] += self.own_start[i];
        }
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
        let outer = &mut self.outer;
        outer.pairs.clear();
        outer.pairs.reserve(lists.iter().map(|l| l.1.len()).sum());
        let mut i = 0u32;
        for (_, js, ends) in &lists {
            let mut from = 0;
            for &end in ends {
                let end = end as usize;
                outer.pairs.extend(js[from..end].iter().map(|&j| [i, j]));
                from = end;
                i += 1;
            }
        }
        outer.built = true;
        outer.builds += 1;
        outer.disp.iter_mut().for_each(|d| *d = [0.0; 3]);
        outer.length = self.cell.length;
    }

    /// Where each chunk's blocks begin (see `CpuEngine::force_chunks`): at the block of its first
    /// particle's first pair (a block across two chunks goes to the first).
    fn chunk_blocks(&mut self) {
        let n = self.bodies.len();
        let starts: Vec<u32> = (0..self.chunks())
            .map(|c| self.own_start[(c * CHUNK).min(n)] / LANES as u32)
            .chain([self.springs.len() as u32])
            .collect();
        self.force_chunks = starts;
    }

    /// Each particle's pairs as its gather adds them (see `CpuEngine::adj`).
    fn adjacency(&mut self) {
        let n = self.bodies.len();
        let mut second = vec![0u32; n];
        for p in &self.pairs {
            second[p[1] as usize] += 1;
        }
        self.adj_start.clear();
        self.adj_start.push(0);
        for i in 0..n {
            let own = self.own_start[i + 1] - self.own_start[i];
            self.adj_start.push(self.adj_start[i] + own + second[i]);
        }
        // Where the next first-particle and second-particle entry of each particle goes.
        let mut first_at: Vec<u32> = self.adj_start[..n].to_vec();
        for (i, at) in second.iter_mut().enumerate() {
            *at = self.adj_start[i] + self.own_start[i + 1] - self.own_start[i];
        }
        self.adj.clear();
        self.adj.resize(2 * self.pairs.len(), 0);
        for (k, p) in self.pairs.iter().enumerate() {
            let (i, j) = (p[0] as usize, p[1] as usize);
            self.adj[first_at[i] as usize] = k as u32;
            first_at[i] += 1;
            self.adj[second[j] as usize] = k as u32 | SECOND;
            second[j] += 1;
        }
    }
}

/// The springs of the new list `pairs`: both lists are sorted by (i, j), so one merge finds every
/// old contact.
fn carry_history(
    pairs: &[[u32; 2]],
    old: impl Iterator<Item = ([u32; 2], [f64; 3])>,
) -> Vec<SpringBlock> {
    let mut springs = vec![SpringBlock::default(); pairs.len().div_ceil(LANES)];
    // (i, j) as one integer, in the same order.
    let key = |p: [u32; 2]| (p[0] as u64) << 32 | p[1] as u64;
    let mut k = 0;
    for (pair, ft) in old {
        let pair = key(pair);
        while k < pairs.len() && key(pairs[k]) < pair {
            k += 1;
        }
        if k < pairs.len() && key(pairs[k]) == pair {
            let b = &mut springs[k / LANES];
            for a in 0..3 {
                b.ft[a][k % LANES] = ft[a];
            }
            b.flags[k % LANES] = IN_CONTACT;
        }
        // An old contact missing from the new list is farther apart than r_i + r_j + skin, so
        // it has opened and its spring is rightly forgotten.
    }
    springs
}
