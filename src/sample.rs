//! The paper's sample (§3): spheres of `classes` evenly spaced diameters, each drawn at random, on the
//! points of a cubic grid sparse enough that nothing touches; and the versioned sample file.
//!
//! ## Sample file, version 1 (all little-endian)
//! ```text
//! magic     8 bytes  "TRIAXSMP"
//! version   u32      1
//! n         u64      spheres
//! nc        u64      contacts with tangential history
//! ncfg      u64      bytes of the embedded config (UTF-8 TOML)
//! cell      3 × f64  cell lengths L1 L2 L3 (m)
//! radius    n × f64  (m)
//! pos       n × 3 × f64  reduced coordinates in [0,1)
//! vel       n × 3 × f64  velocity relative to the affine field (m/s)
//! omega     n × 3 × f64  angular velocity (rad/s)
//! contacts  nc × (u32 i, u32 j, 3 × f64 ft)  sorted by (i, j), i < j; ft = tangential force on i (N)
//!                     with rolling resistance (the config's material.rolling not none) each
//!                     contact has 3 × f64 fr after its ft, the rolling spring (N): 56 bytes, not 32
//! config    ncfg bytes   the config the sample was prepared with
//! checksum  u64      FNV-1a 64 of every byte before it
//! ```

use crate::cell::Cell;
use crate::config::Config;
use crate::engine::{ContactHistory, State};
use anyhow::{anyhow, bail, Context, Result};
use std::path::Path;

const MAGIC: &[u8; 8] = b"TRIAXSMP";
pub const VERSION: u32 = 1;
/// Bytes of a contact without and with rolling springs.
const CONTACT_BYTES: u128 = 32;
const CONTACT_ROLLING_BYTES: u128 = 56;

/// SplitMix64: a tiny, portable, seedable generator, so a seed means the same sample everywhere.
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Uniform integer in [0, n).
    pub fn below(&mut self, n: u64) -> u64 {
        ((self.next_u64() as u128 * n as u128) >> 64) as u64
    }
}

/// The grid's points along each axis for `n` spheres in a cell of length ratios `aspect`: in
/// proportion to them, at least `n` in all (a cube: the same count as before the key).
fn grid_counts(n: usize, aspect: [f64; 3]) -> [usize; 3] {
    let scale = (n as f64 / (aspect[0] * aspect[1] * aspect[2])).cbrt();
    let counts = aspect.map(|a| ((scale * a).ceil() as usize).max(1));
    // Only rounding leaves fewer points than spheres: one more along every axis.
    match counts.iter().product::<usize>() < n {
        true => counts.map(|c| c + 1),
        false => counts,
    }
}

/// The cell lengths of a grid of `counts` points at least `spacing` apart with length ratios
/// exactly `aspect`.
fn grid_lengths(counts: [usize; 3], aspect: [f64; 3], spacing: f64) -> [f64; 3] {
    let unit = (0..3)
        .map(|k| counts[k] as f64 * spacing / aspect[k])
        .fold(0.0, f64::max);
    aspect.map(|a| a * unit)
}

/// The initial sparse sample: grid points of a frame of length ratios `sample.aspect` (a cube by
/// default), random diameter class per sphere, at rest.
pub fn generate(cfg: &Config) -> State {
    let s = &cfg.sample;
    let n = s.particles;
    let aspect = [s.aspect[0], s.aspect[1], s.aspect[2]];
    let counts = grid_counts(n, aspect);
    let length = grid_lengths(counts, aspect, s.grid_spacing * s.d_max);
    let mut rng = SplitMix64::new(s.seed);
    let diameter = |class: u64| {
        if s.classes == 1 {
            s.d_max
        } else {
            s.d_min + (s.d_max - s.d_min) * class as f64 / (s.classes - 1) as f64
        }
    };
    let radius: Vec<f64> = (0..n)
        .map(|_| 0.5 * diameter(rng.below(s.classes as u64)))
        .collect();
    let [_, n2, n3] = counts;
    let pos = (0..n)
        .map(|p| {
            let g = [p / (n2 * n3), (p / n3) % n2, p % n3];
            [0, 1, 2].map(|k| (g[k] as f64 + 0.5) / counts[k] as f64)
        })
        .collect();
    State {
        cell: Cell { length },
        radius,
        pos,
        vel: vec![[0.0; 3]; n],
        omega: vec![[0.0; 3]; n],
        contacts: Vec::new(),
    }
}

/// FNV-1a 64 of `bytes`: the sample and checkpoint files' checksum (and the golden data's digest).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Serialise a state (and the config it came from) into the version-1 format.
pub fn encode(state: &State, cfg: &Config) -> Vec<u8> {
    let cfg_text = cfg.to_toml();
    let rolling = !crate::names::is_default(&cfg.material.rolling);
    let n = state.len();
    let mut b = Vec::with_capacity(64 + n * 80 + state.contacts.len() * 32 + cfg_text.len());
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&VERSION.to_le_bytes());
    b.extend_from_slice(&(n as u64).to_le_bytes());
    b.extend_from_slice(&(state.contacts.len() as u64).to_le_bytes());
    b.extend_from_slice(&(cfg_text.len() as u64).to_le_bytes());
    let f = |b: &mut Vec<u8>, x: f64| b.extend_from_slice(&x.to_le_bytes());
    state.cell.length.iter().for_each(|&x| f(&mut b, x));
    state.radius.iter().for_each(|&x| f(&mut b, x));
    for arr in [&state.pos, &state.vel, &state.omega] {
        arr.iter().flatten().for_each(|&x| f(&mut b, x));
    }
    for c in &state.contacts {
        b.extend_from_slice(&c.i.to_le_bytes());
        b.extend_from_slice(&c.j.to_le_bytes());
        c.ft.iter().for_each(|&x| f(&mut b, x));
        if rolling {
            c.fr.iter().for_each(|&x| f(&mut b, x));
        }
    }
    b.extend_from_slice(cfg_text.as_bytes());
    let sum = fnv1a(&b);
    b.extend_from_slice(&sum.to_le_bytes());
    b
}

/// Read cursor that turns running off the end into an error instead of a panic.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            bail!(
                "sample file is truncated (needed {} more bytes at offset {})",
                n,
                self.at
            );
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn vec3s(&mut self, n: usize) -> Result<Vec<[f64; 3]>> {
        (0..n)
            .map(|_| Ok([self.f64()?, self.f64()?, self.f64()?]))
            .collect()
    }
}

/// Parse a version-1 sample file; any damage is an error that says what is wrong.
pub fn decode(bytes: &[u8]) -> Result<(State, Config)> {
    if bytes.len() < MAGIC.len() {
        bail!("sample file is truncated ({} bytes)", bytes.len());
    }
    if &bytes[..8] != MAGIC {
        bail!("not a triax sample file (bad magic)");
    }
    let mut r = Reader { bytes, at: 8 };
    let version = r.u32()?;
    if version != VERSION {
        bail!(
            "sample file version {version} is not supported (this triax reads version {VERSION})"
        );
    }
    if bytes.len() < 20 + 8 {
        bail!("sample file is truncated");
    }
    let (body, tail) = bytes.split_at(bytes.len() - 8);
    let stored = u64::from_le_bytes(tail.try_into().unwrap());
    let n = r.u64()? as usize;
    let nc = r.u64()? as usize;
    let ncfg = r.u64()? as usize;
    let expected = |per_contact: u128| {
        (n as u128) * 80 + (nc as u128) * per_contact + ncfg as u128 + 36 + 24 + 8
    };
    // Whether the contacts carry rolling springs, which the config (written after them) says.
    let rolling = nc > 0 && expected(CONTACT_ROLLING_BYTES) == bytes.len() as u128;
    if !rolling && expected(CONTACT_BYTES) != bytes.len() as u128 {
        bail!(
            "sample file size {} does not match its header ({} spheres, {} contacts): truncated or corrupt",
            bytes.len(),
            n,
            nc
        );
    }
    if fnv1a(body) != stored {
        bail!("sample file checksum mismatch: the file is corrupt");
    }
    let cell = Cell {
        length: [r.f64()?, r.f64()?, r.f64()?],
    };
    let radius = (0..n).map(|_| r.f64()).collect::<Result<Vec<_>>>()?;
    let pos = r.vec3s(n)?;
    let vel = r.vec3s(n)?;
    let omega = r.vec3s(n)?;
    let contacts = (0..nc)
        .map(|_| {
            Ok(ContactHistory {
                i: r.u32()?,
                j: r.u32()?,
                ft: [r.f64()?, r.f64()?, r.f64()?],
                fr: if rolling {
                    [r.f64()?, r.f64()?, r.f64()?]
                } else {
                    [0.0; 3]
                },
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let cfg_text = std::str::from_utf8(r.take(ncfg)?).context("embedded config is not UTF-8")?;
    let cfg = Config::from_toml(cfg_text, &[]).context("embedded config of the sample file")?;
    if nc > 0 && rolling == crate::names::is_default(&cfg.material.rolling) {
        bail!(
            "sample file size {} does not match its config (material.rolling = \"{}\"): truncated or corrupt",
            bytes.len(),
            cfg.material.rolling
        );
    }
    let state = State {
        cell,
        radius,
        pos,
        vel,
        omega,
        contacts,
    };
    check_state(&state)?;
    Ok((state, cfg))
}

/// A state an engine can start from: finite numbers, positive radii and cell lengths, reduced
/// positions in [0, 1), contacts i < j < N. A checksum only proves the file is the one written;
/// this catches a state that was wrong when it was written.
pub fn check_state(s: &State) -> Result<()> {
    for (k, &l) in s.cell.length.iter().enumerate() {
        if !(l.is_finite() && l > 0.0) {
            bail!(
                "cell length along x{} is {l}: must be a positive number",
                k + 1
            );
        }
    }
    for i in 0..s.len() {
        let r = s.radius[i];
        if !(r.is_finite() && r > 0.0) {
            bail!("sphere {i}: radius {r} is not a positive number");
        }
        if s.pos[i]
            .iter()
            .any(|&x| !(x.is_finite() && (0.0..1.0).contains(&x)))
        {
            bail!(
                "sphere {i}: reduced position {:?} is not within [0, 1)",
                s.pos[i]
            );
        }
        if s.vel[i].iter().any(|x| !x.is_finite()) {
            bail!("sphere {i}: velocity {:?} is not finite", s.vel[i]);
        }
        if s.omega[i].iter().any(|x| !x.is_finite()) {
            bail!(
                "sphere {i}: angular velocity {:?} is not finite",
                s.omega[i]
            );
        }
    }
    let n = s.len() as u32;
    for c in &s.contacts {
        if !(c.i < c.j && c.j < n) {
            bail!("contact ({}, {}) is not a pair i < j < {n}", c.i, c.j);
        }
        if c.ft.iter().any(|x| !x.is_finite()) {
            bail!("contact ({}, {}): tangential force is not finite", c.i, c.j);
        }
        if c.fr.iter().any(|x| !x.is_finite()) {
            bail!("contact ({}, {}): rolling spring is not finite", c.i, c.j);
        }
    }
    Ok(())
}

/// Write atomically: a crash never leaves a half-written file under the final name.
pub fn save(path: &Path, state: &State, cfg: &Config) -> Result<()> {
    crate::output::write_atomic(path, &encode(state, cfg))
}

/// A loaded sample and the config it was prepared with.
pub struct SampleFile {
    pub state: State,
    pub config: Config,
}

pub fn load(path: &Path) -> Result<SampleFile> {
    use crate::error::{Class, ResultExt};
    let bytes = std::fs::read(path)
        .map_err(|e| unreadable(path, e))
        .class(Class::BadInput)?;
    let (state, config) = decode(&bytes)
        .with_context(|| format!("cannot load sample {}", path.display()))
        .class(Class::BadInput)?;
    Ok(SampleFile { state, config })
}

/// Why the sample at `path` cannot be read, with the remedy where it is the usual one: a
/// missing file is made by `triax prepare` (or `triax paper`, which saves OUT/sample.bin), and a
/// run directory holds its sample as DIR/sample.bin.
fn unreadable(path: &Path, e: std::io::Error) -> anyhow::Error {
    let shown = path.display();
    let inner = path.join("sample.bin");
    if path.is_dir() && inner.is_file() {
        anyhow!(
            "sample {shown} is a directory: give its sample file, --sample {}",
            inner.display()
        )
    } else if e.kind() == std::io::ErrorKind::NotFound {
        anyhow!(
            "sample {shown} does not exist: make one with `triax prepare --out {shown}` \
             (or `triax paper --out DIR`, which saves DIR/sample.bin)"
        )
    } else {
        anyhow::Error::new(e).context(format!("cannot read sample {shown}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::assert_holds;

    fn small() -> (State, Config) {
        let cfg = Config::from_toml("", &["sample.particles=64".into()]).unwrap();
        let mut s = generate(&cfg);
        s.vel[3] = [1.0 / 3.0, -2.0, 1e-300];
        s.contacts.push(crate::engine::ContactHistory {
            i: 1,
            j: 5,
            ft: [0.1 + 0.2, 0.0, -1e-9],
            fr: [0.0; 3],
        });
        (s, cfg)
    }

    /// With rolling resistance each contact carries its rolling spring, 24 bytes more, read back
    /// to the bit; without it the file is as it was (the spring, zero there, is not written).
    #[test]
    fn rolling_springs_read_back_bit_for_bit_and_only_with_rolling_resistance() {
        let (mut s, plain) = small();
        s.contacts[0].fr = [1.0 / 3.0, -1e-300, 7.0];
        let rolling = Config::from_toml(
            "",
            &[
                "sample.particles=64".into(),
                "material.rolling=\"epsd\"".into(),
            ],
        )
        .unwrap();
        let bytes = encode(&s, &rolling);
        let texts = rolling.to_toml().len() - plain.to_toml().len();
        assert_eq!(bytes.len(), encode(&s, &plain).len() + texts + 24);
        let (back, back_cfg) = decode(&bytes).unwrap();
        assert_eq!(
            back.contacts[0].fr.map(f64::to_bits),
            s.contacts[0].fr.map(f64::to_bits)
        );
        assert_eq!(encode(&back, &back_cfg), bytes);
        let (back, _) = decode(&encode(&s, &plain)).unwrap();
        assert_eq!(back.contacts[0].fr, [0.0; 3]);
        assert_eq!(back.contacts[0].ft, s.contacts[0].ft);
    }

    #[test]
    fn a_sample_reads_back_bit_for_bit() {
        let (s, cfg) = small();
        let bytes = encode(&s, &cfg);
        let (back, back_cfg) = decode(&bytes).unwrap();
        assert_eq!(encode(&back, &back_cfg), bytes);
        assert_eq!(back.vel[3][0].to_bits(), (1.0f64 / 3.0).to_bits());
        assert_eq!(back.contacts.len(), 1);
        assert_eq!(back_cfg.to_toml(), cfg.to_toml());
    }

    /// A cell of aspect [2, 1, 1] is twice as long along x1 as along x2 and x3 to the bit, holds
    /// every sphere on its own grid point and keeps the points the cube's spacing apart; the cube
    /// is the grid it was before the key (20³ points for 8000 spheres, one more for 8001).
    #[test]
    fn an_aspect_stretches_the_grid_and_keeps_its_spacing() {
        assert_eq!(grid_counts(8000, [1.0; 3]), [20; 3]);
        assert_eq!(grid_counts(8001, [1.0; 3]), [21; 3]);
        assert_eq!(grid_counts(1000, [2.0, 1.0, 1.0]), [16, 8, 8]);
        let set =
            |a: &str| Config::from_toml("", &["sample.particles=1000".into(), a.into()]).unwrap();
        let cfg = set("sample.aspect=[2, 1, 1]");
        let s = generate(&cfg);
        let [l1, l2, l3] = s.cell.length;
        assert_eq!((l1, l2), (2.0 * l3, l3));
        let cube = generate(&set("sample.aspect=[1, 1, 1]"));
        assert_eq!(
            cube,
            generate(&Config::from_toml("", &["sample.particles=1000".into()]).unwrap())
        );
        // The same spheres (one draw of sizes), on 16 × 8 × 8 points of the cube's spacing.
        assert_eq!(s.radius, cube.radius);
        let spacing = cfg.sample.grid_spacing * cfg.sample.d_max;
        assert_eq!(l3, 8.0 * spacing);
        let mut seen: Vec<[u64; 3]> = s
            .pos
            .iter()
            .map(|p| {
                assert!(p.iter().all(|x| (0.0..1.0).contains(x)), "{p:?}");
                [0, 1, 2].map(|k| (p[k] * s.cell.length[k] / spacing - 0.5).round() as u64)
            })
            .collect();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen.len(), 1000, "one sphere a grid point");
        // Nothing touches: neighbours are a spacing (> d_max) apart along every axis.
        assert!(spacing > cfg.sample.d_max);
    }

    #[test]
    fn an_aspect_is_three_ratios_in_range_and_left_out_of_the_toml_at_the_cube() {
        let err = |a: &str| Config::from_toml("", &[a.into()]).unwrap_err().to_string();
        let e = err("sample.aspect=[2, 1]");
        assert!(e.contains("sample.aspect") && e.contains("three"), "{e}");
        let e = err("sample.aspect=[2, 1, 0]");
        assert_holds(&e, &["sample.aspect", "[0.1, 10]"]);
        let e = err("sample.aspect=2");
        assert!(e.contains("sample.aspect"), "{e}");
        // A cube's config is the text it was before the key; another aspect reads back.
        assert!(!Config::default().to_toml().contains("aspect"));
        let c = Config::from_toml("", &["sample.aspect=[2, 1, 1]".into()]).unwrap();
        assert_eq!(c.sample.aspect, [2.0, 1.0, 1.0]);
        assert_eq!(Config::from_toml(&c.to_toml(), &[]).unwrap(), c);
    }

    #[test]
    fn damage_is_refused() {
        let (s, cfg) = small();
        let bytes = encode(&s, &cfg);
        let mut flipped = bytes.clone();
        flipped[100] ^= 1;
        assert!(decode(&flipped).is_err());
        assert!(decode(&bytes[..bytes.len() - 1]).is_err());
        assert!(decode(b"NOTATRIAX").is_err());
    }
}
