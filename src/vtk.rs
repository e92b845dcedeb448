//! ParaView snapshots of a run, as VTK XML UnstructuredGrids (`.vtu`) in binary: every data
//! array zlib-compressed (VTK's `vtkZLibDataCompressor`, in blocks of 32 KiB) in one raw
//! `AppendedData` section, as VTK itself writes them; positions and radii Float64, the fields
//! (velocities, forces) Float32, ids and counts Int64. Three parts a snapshot:
//! - the spheres: one vertex cell per sphere at its centre (m, x = L ⊙ s), point data `id` (the
//!   sphere's index in the sample, as YADE's VTKRecorder `ids`), `radius` (m), `velocity` (m/s,
//!   peculiar: relative to the cell's affine motion, see `cell`), `angular_velocity` (rad/s),
//!   `contacts` (count) and `contact_force` (net contact force, N);
//! - the periodic cell: one hexahedron, so the box is visible;
//! - with `--vtk-contacts`, the contact network: one line cell per contact from the centre of
//!   sphere `id1` to the centre of `id2`'s nearest image (a contact across the periodic boundary
//!   sticks out of the box instead of spanning it), cell data `id1`, `id2`, `normal_force` (its
//!   magnitude, N), `tangential_force` and `force` (the tangential and the total contact force on
//!   `id1`, N vectors; `id2` takes the opposite) and `sliding` (1 on the Coulomb cap).
//!
//! Each part's field data say when it was taken: `TimeValue`, the axial strain ε1 (a fraction;
//! the name ParaView reads a lone file's time from), and `step`, so that a .vtu opened without
//! its .pvd still says where in the run it is.
//!
//! A `.pvd` collection lists every snapshot with the axial strain as its time. In ParaView:
//! open the .pvd, apply a Glyph filter (sphere, scale by `radius`, scale factor 2) to the
//! particles part.

use crate::cell::Cell;
use crate::contact::ContactLaw;
use crate::engine::State;
use crate::output::write_atomic;
use anyhow::Result;
use glam::DVec3;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Uncompressed bytes a compressed block holds (VTK's own writers' default).
const BLOCK: usize = 1 << 15;

/// An array's bytes as VTK's zlib compressor writes them, UInt64 header first: the number of
/// blocks, the block size, the size of a partial last block (0 when it is full) and each
/// block's compressed size; then the blocks. An empty array is one empty block (a reader such as
/// meshio cannot join zero blocks).
fn compressed(bytes: &[u8]) -> Vec<u8> {
    let blocks: Vec<Vec<u8>> = if bytes.is_empty() {
        vec![deflate(&[])]
    } else {
        bytes.chunks(BLOCK).map(deflate).collect()
    };
    let size = bytes.len().min(BLOCK);
    let partial = match bytes.len() % BLOCK {
        r if bytes.len() > BLOCK => r,
        _ => 0,
    };
    let mut out = Vec::new();
    for h in [blocks.len(), size, partial]
        .into_iter()
        .chain(blocks.iter().map(Vec::len))
    {
        out.extend_from_slice(&(h as u64).to_le_bytes());
    }
    for b in blocks {
        out.extend_from_slice(&b);
    }
    out
}

fn deflate(bytes: &[u8]) -> Vec<u8> {
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    z.write_all(bytes).expect("writing to memory");
    z.finish().expect("writing to memory")
}

/// A grid's XML with its data arrays' bytes appended after it.
#[derive(Default)]
struct Grid {
    xml: String,
    appended: Vec<u8>,
}

impl Grid {
    /// A `<DataArray>` of VTK type `kind` and `comps` components, its little-endian `bytes`
    /// appended.
    fn array(&mut self, kind: &str, name: &str, comps: usize, bytes: &[u8]) {
        let _ = writeln!(
            self.xml,
            "        <DataArray type=\"{kind}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{}\"/>",
            self.appended.len()
        );
        self.appended.extend_from_slice(&compressed(bytes));
    }

    /// Geometry (positions, radii): Float64, exact.
    fn floats(&mut self, name: &str, comps: usize, values: &[f64]) {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.array("Float64", name, comps, &bytes);
    }

    /// Fields (velocities, forces): Float32, 7 significant digits, plenty to view and plot,
    /// and half the bytes (f64 mantissas do not compress; the series hold the exact sums).
    fn fields(&mut self, name: &str, comps: usize, values: &[f64]) {
        let bytes: Vec<u8> = values
            .iter()
            .flat_map(|&v| (v as f32).to_le_bytes())
            .collect();
        self.array("Float32", name, comps, &bytes);
    }

    /// The grid's field data: one value each of `TimeValue` (ε1) and `step`.
    fn when(&mut self, when: When) {
        self.xml.push_str("    <FieldData>\n");
        for (kind, name, bytes) in [
            ("Float64", "TimeValue", when.eps1.to_le_bytes()),
            ("Int64", "step", (when.step as i64).to_le_bytes()),
        ] {
            let _ = writeln!(
                self.xml,
                "      <DataArray type=\"{kind}\" Name=\"{name}\" NumberOfComponents=\"1\" NumberOfTuples=\"1\" format=\"appended\" offset=\"{}\"/>",
                self.appended.len()
            );
            self.appended.extend_from_slice(&compressed(&bytes));
        }
        self.xml.push_str("    </FieldData>\n");
    }

    fn ints(&mut self, name: &str, values: impl Iterator<Item = i64>) {
        let bytes: Vec<u8> = values.flat_map(|v| v.to_le_bytes()).collect();
        self.array("Int64", name, 1, &bytes);
    }

    /// The file: the XML, then the appended bytes behind the `_` that starts them.
    fn file(mut self) -> Vec<u8> {
        self.xml.push_str("  <AppendedData encoding=\"raw\">\n   _");
        let mut out = self.xml.into_bytes();
        out.append(&mut self.appended);
        out.extend_from_slice(b"\n  </AppendedData>\n</VTKFile>\n");
        out
    }
}

/// Where a grid's data arrays belong; `Nothing`: it has none (the cell), and no empty
/// `<CellData>` element either.
enum Data {
    Points,
    Cells,
    Nothing,
}

/// When a snapshot was taken: its step, and its axial strain ε1 (–, a fraction).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct When {
    pub step: u64,
    pub eps1: f64,
}

/// An UnstructuredGrid taken `when`, of `points` (x, y, z in metres, flat) in cells of
/// `per_cell` consecutive points of VTK type `cell_type`, with the data arrays `data` writes (on
/// points or cells).
fn grid(
    when: When,
    (points, per_cell, cell_type): (&[f64], usize, u8),
    on: Data,
    data: impl FnOnce(&mut Grid),
) -> Vec<u8> {
    let np = points.len() / 3;
    let nc = np / per_cell;
    let mut g = Grid {
        xml: String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\">\n  <UnstructuredGrid>\n"),
        ..Grid::default()
    };
    g.when(when);
    let _ = writeln!(
        g.xml,
        "    <Piece NumberOfPoints=\"{np}\" NumberOfCells=\"{nc}\">"
    );
    let tag = match on {
        Data::Points => Some("PointData"),
        Data::Cells => Some("CellData"),
        Data::Nothing => None,
    };
    if let Some(tag) = tag {
        let _ = writeln!(g.xml, "      <{tag}>");
        data(&mut g);
        let _ = writeln!(g.xml, "      </{tag}>");
    }
    g.xml.push_str("      <Points>\n");
    g.floats("position", 3, points);
    g.xml.push_str("      </Points>\n      <Cells>\n");
    g.ints("connectivity", 0..np as i64);
    g.ints("offsets", (1..=nc as i64).map(|k| k * per_cell as i64));
    g.array("UInt8", "types", 1, &vec![cell_type; nc]);
    g.xml
        .push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n");
    g.file()
}

/// VTK cell types.
const VTK_VERTEX: u8 = 1;
const VTK_LINE: u8 = 3;
const VTK_HEXAHEDRON: u8 = 12;

/// The spheres of `state` with their net contact forces `force` (N), one per sphere.
pub fn particles_vtu(state: &State, force: &[[f64; 3]], when: When) -> Vec<u8> {
    let l = state.cell.length;
    let mut contacts = vec![0i64; state.len()];
    for c in &state.contacts {
        contacts[c.i as usize] += 1;
        contacts[c.j as usize] += 1;
    }
    let flat = |v: &[[f64; 3]]| v.concat();
    let points: Vec<f64> = state
        .pos
        .iter()
        .flat_map(|s| (0..3).map(move |k| s[k] * l[k]))
        .collect();
    grid(when, (&points, 1, VTK_VERTEX), Data::Points, |g| {
        g.ints("id", 0..state.len() as i64);
        g.floats("radius", 1, &state.radius);
        g.fields("velocity", 3, &flat(&state.vel));
        g.fields("angular_velocity", 3, &flat(&state.omega));
        g.ints("contacts", contacts.into_iter());
        g.fields("contact_force", 3, &flat(force));
    })
}

/// A contact counts as sliding in the snapshot when |ft| is within this fraction of μ fn, fn taken
/// at the snapshot's positions: the engine's own flag is not part of a `State`, and the positions
/// have drifted by one step since the force pass capped ft (on the 1000-sphere sample this agrees
/// with the series' sliding fraction to about 1 %).
const SLIDING_SLACK: f64 = 1e-3;

/// The contact network of `state` as line cells, one per contact (see the module's text). The
/// normal force is `ContactLaw::normal_force` at the snapshot's positions, along the unit branch
/// n from id1 to id2: the force on id1 is −fn n + ft, as the contact law gives it; `sliding` is
/// `ContactLaw::on_cap` with `SLIDING_SLACK`.
pub fn contacts_vtu(state: &State, law: &ContactLaw, when: When) -> Vec<u8> {
    let l = state.cell.length;
    let nc = state.contacts.len();
    let mut points = Vec::with_capacity(6 * nc);
    let mut normal = Vec::with_capacity(nc);
    let mut tangential = Vec::with_capacity(3 * nc);
    let mut total = Vec::with_capacity(3 * nc);
    let mut sliding = Vec::with_capacity(nc);
    for c in &state.contacts {
        let (i, j) = (c.i as usize, c.j as usize);
        let xi: [f64; 3] = std::array::from_fn(|k| state.pos[i][k] * l[k]);
        let (_, dx) = state.cell.branch(&state.pos[i], &state.pos[j]);
        points.extend_from_slice(&xi);
        points.extend((0..3).map(|k| xi[k] + dx[k]));
        let branch = DVec3::from(dx);
        let f_n = law.normal_force(state.radius[i], state.radius[j], branch.length());
        let ft = DVec3::from(c.ft);
        normal.push(f_n);
        tangential.extend_from_slice(&c.ft);
        total.extend_from_slice(&(ft - f_n * branch.normalize_or_zero()).to_array());
        sliding.push(law.on_cap(ft.length(), f_n, SLIDING_SLACK) as i64);
    }
    grid(when, (&points, 2, VTK_LINE), Data::Cells, |g| {
        g.ints("id1", state.contacts.iter().map(|c| c.i as i64));
        g.ints("id2", state.contacts.iter().map(|c| c.j as i64));
        g.fields("normal_force", 1, &normal);
        g.fields("tangential_force", 3, &tangential);
        g.fields("force", 3, &total);
        g.ints("sliding", sliding.into_iter());
    })
}

/// The periodic cell [0, L1] × [0, L2] × [0, L3] as one hexahedron.
pub fn cell_vtu(cell: &Cell, when: When) -> Vec<u8> {
    let [a, b, c] = cell.length;
    let corners = [
        [0.0, 0.0, 0.0],
        [a, 0.0, 0.0],
        [a, b, 0.0],
        [0.0, b, 0.0],
        [0.0, 0.0, c],
        [a, 0.0, c],
        [a, b, c],
        [0.0, b, c],
    ];
    let corners = corners.concat();
    grid(when, (&corners, 8, VTK_HEXAHEDRON), Data::Nothing, |_| {})
}

/// Series rows between two snapshots: `rows` (`--vtk-every N`) or the rows in `strain` of axial
/// strain (`--vtk-every-strain E`, a fraction) at `output_interval` (the shear's axial strain
/// between two rows: the paths drive ε1 at a fixed rate, so rows are evenly spaced in it),
/// rounded to whole rows (said when that moves it). None without either.
pub fn every_rows(
    rows: Option<u64>,
    strain: Option<f64>,
    output_interval: f64,
) -> Result<Option<u64>> {
    let Some(e) = strain else {
        return Ok(rows);
    };
    let k = (e / output_interval).round();
    if !(e.is_finite() && k >= 1.0) {
        return Err(crate::error::tag(
            anyhow::anyhow!(
                "--vtk-every-strain {e}: must be at least one series row of axial strain, shear.output_interval = {output_interval} (a fraction: 0.001 is 0.1 %)"
            ),
            crate::error::Class::BadInput,
        ));
    }
    if (k * output_interval - e).abs() > 1e-9 * e {
        crate::console::log(&format!(
            "--vtk-every-strain {e}: a snapshot every {k} series rows ({} of axial strain)",
            k * output_interval
        ));
    }
    Ok(Some(k as u64))
}

/// A growing snapshot collection in `dir`: `<name>.pvd` rewritten (atomically) after each one.
pub struct Collection {
    dir: PathBuf,
    name: String,
    /// The contact network too, with the contact law of its forces and sliding flags.
    network: Option<ContactLaw>,
    /// (time, files of the parts)
    entries: Vec<(f64, Vec<String>)>,
}

impl Collection {
    /// `network`: also write the contact network, with this contact law.
    pub fn new(dir: &Path, name: &str, network: Option<ContactLaw>) -> Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Collection {
            dir: dir.to_path_buf(),
            name: name.to_string(),
            network,
            entries: Vec::new(),
        })
    }

    /// The collection in `dir` as a run resumed at `step` left it: the snapshots listed in its
    /// .pvd up to that step (a killed run may have written later ones, which the resumed run
    /// writes again).
    pub fn resume(dir: &Path, name: &str, network: Option<ContactLaw>, step: u64) -> Result<Self> {
        let mut c = Self::new(dir, name, network)?;
        let text = std::fs::read_to_string(c.pvd_path()).unwrap_or_default();
        let attr = |line: &str, key: &str| -> Option<String> {
            let at = line.find(&format!("{key}=\""))? + key.len() + 2;
            Some(line[at..].split('"').next()?.to_string())
        };
        for line in text.lines().filter(|l| l.contains("<DataSet")) {
            let (Some(t), Some(part), Some(file)) = (
                attr(line, "timestep"),
                attr(line, "part"),
                attr(line, "file"),
            ) else {
                continue;
            };
            // File names end in _{step:09}.vtu.
            let at: Option<u64> = file
                .strip_suffix(".vtu")
                .and_then(|f| f.rsplit('_').next())
                .and_then(|s| s.parse().ok());
            let (Ok(t), Some(at)) = (t.parse::<f64>(), at) else {
                continue;
            };
            if at > step {
                continue;
            }
            if part == "0" {
                c.entries.push((t, Vec::new()));
            }
            if let Some(last) = c.entries.last_mut() {
                last.1.push(file);
            }
        }
        Ok(c)
    }

    pub fn pvd_path(&self) -> PathBuf {
        self.dir.join(format!("{}.pvd", self.name))
    }

    /// Write the snapshot of `state` at `step`, with `time` (the axial strain) in the collection.
    pub fn add(&mut self, step: u64, time: f64, state: &State, force: &[[f64; 3]]) -> Result<()> {
        let file = |part: &str| format!("{}_{part}_{step:09}.vtu", self.name);
        let when = When { step, eps1: time };
        let mut parts = vec![
            (file("particles"), particles_vtu(state, force, when)),
            (file("cell"), cell_vtu(&state.cell, when)),
        ];
        if let Some(law) = &self.network {
            parts.push((file("contacts"), contacts_vtu(state, law, when)));
        }
        for (name, bytes) in &parts {
            write_atomic(&self.dir.join(name), bytes)?;
        }
        self.entries
            .push((time, parts.into_iter().map(|(n, _)| n).collect()));
        let mut x = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n");
        for (t, files) in &self.entries {
            for (part, f) in files.iter().enumerate() {
                let _ = writeln!(
                    x,
                    "    <DataSet timestep=\"{t:e}\" part=\"{part}\" file=\"{f}\"/>"
                );
            }
        }
        x.push_str("  </Collection>\n</VTKFile>\n");
        write_atomic(&self.pvd_path(), x.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::ContactHistory;
    use std::io::Read as _;

    /// What VTK's reader makes of one compressed array at the start of `data`: its bytes, and
    /// the bytes it took.
    fn inflate(data: &[u8]) -> (Vec<u8>, usize) {
        let word =
            |k: usize| u64::from_le_bytes(data[8 * k..8 * k + 8].try_into().unwrap()) as usize;
        let (blocks, size, partial) = (word(0), word(1), word(2));
        let mut at = 8 * (3 + blocks);
        let mut out = Vec::new();
        for b in 0..blocks {
            let len = word(3 + b);
            let mut block = Vec::new();
            flate2::read::ZlibDecoder::new(&data[at..at + len])
                .read_to_end(&mut block)
                .unwrap();
            // vtkXMLDataParser::FindBlockSize: every block full but a partial last one.
            let want = if b + 1 == blocks && partial != 0 {
                partial
            } else {
                size
            };
            assert_eq!(block.len(), want, "block {b} of {blocks}");
            out.extend(block);
            at += len;
        }
        (out, at)
    }

    /// Every array of a .vtu by name: (type, components, bytes), its offsets checked to follow
    /// one another from 0 to the end of the appended data.
    fn arrays(file: &[u8]) -> Vec<(String, String, usize, Vec<u8>)> {
        let open = b"<AppendedData encoding=\"raw\">\n   _";
        let start = file.windows(open.len()).position(|w| w == open).unwrap();
        let head = std::str::from_utf8(&file[..start]).unwrap();
        let underscore = start + open.len();
        let tail = b"\n  </AppendedData>\n</VTKFile>\n";
        assert!(file.ends_with(tail));
        let data = &file[underscore..file.len() - tail.len()];
        let attr = |l: &str, k: &str| {
            let at = l.find(&format!(" {k}=\"")).unwrap() + k.len() + 3;
            l[at..].split('"').next().unwrap().to_string()
        };
        let mut at = 0;
        let mut out = Vec::new();
        for l in head.lines().filter(|l| l.contains("<DataArray")) {
            assert_eq!(attr(l, "offset").parse::<usize>().unwrap(), at, "{l}");
            let (bytes, used) = inflate(&data[at..]);
            at += used;
            out.push((
                attr(l, "Name"),
                attr(l, "type"),
                attr(l, "NumberOfComponents").parse().unwrap(),
                bytes,
            ));
        }
        assert_eq!(at, data.len(), "appended bytes no array owns");
        out
    }

    fn get<'a>(
        a: &'a [(String, String, usize, Vec<u8>)],
        name: &str,
    ) -> &'a (String, String, usize, Vec<u8>) {
        a.iter()
            .find(|x| x.0 == name)
            .unwrap_or_else(|| panic!("no array {name}"))
    }

    fn f64s(b: &[u8]) -> Vec<f64> {
        b.chunks(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    fn f32s(b: &[u8]) -> Vec<f32> {
        b.chunks(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    fn i64s(b: &[u8]) -> Vec<i64> {
        b.chunks(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    #[test]
    fn compressed_arrays_hold_their_bytes_in_vtk_blocks() {
        for n in [0, 1, 100, BLOCK, BLOCK + 1, 3 * BLOCK, 3 * BLOCK + 77] {
            let bytes: Vec<u8> = (0..n).map(|k| (k * 7919 % 251) as u8).collect();
            let c = compressed(&bytes);
            let (back, used) = inflate(&c);
            assert_eq!(back, bytes, "{n} bytes");
            assert_eq!(used, c.len());
        }
    }

    fn two_spheres() -> State {
        State {
            cell: Cell {
                length: [0.02, 0.03, 0.04],
            },
            radius: vec![2e-3, 2.5e-3],
            pos: vec![[0.1, 0.5, 0.5], [0.3, 0.5, 0.5]],
            vel: vec![[1.0, 2.0, 3.0], [-1.0, 0.5, 0.25]],
            omega: vec![[0.0; 3], [4.0, 5.0, 6.0]],
            contacts: vec![ContactHistory {
                i: 0,
                j: 1,
                ft: [0.0, 0.01, -0.02],
                fr: [0.0; 3],
            }],
        }
    }

    #[test]
    fn a_resumed_collection_lists_every_snapshot_once() {
        let dir = crate::output::scratch_dir("vtk-resume");
        let s = two_spheres();
        let force = [[0.0; 3]; 2];
        let mut first = Collection::new(&dir, "ctc", None).unwrap();
        for step in [0, 10, 20] {
            first.add(step, step as f64 * 1e-4, &s, &force).unwrap();
        }
        // Killed after step 20, resumed from its checkpoint at 10: 20 is taken again.
        let mut resumed = Collection::resume(&dir, "ctc", None, 10).unwrap();
        for step in [20, 30] {
            resumed.add(step, step as f64 * 1e-4, &s, &force).unwrap();
        }
        let pvd = std::fs::read_to_string(resumed.pvd_path()).unwrap();
        let files: Vec<&str> = pvd
            .lines()
            .filter_map(|l| l.split("file=\"").nth(1)?.split('"').next())
            .collect();
        let want: Vec<String> = [0, 10, 20, 30]
            .iter()
            .flat_map(|k| ["particles", "cell"].map(|p| format!("ctc_{p}_{k:09}.vtu")))
            .collect();
        assert_eq!(files, want, "{pvd}");
        assert!(pvd.contains("timestep=\"2e-3\""), "{pvd}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn spheres_carry_their_id_place_and_fields() {
        let s = two_spheres();
        let force = [[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]];
        let when = When {
            step: 1234,
            eps1: 0.015,
        };
        let a = arrays(&particles_vtu(&s, &force, when));
        // Each part says when it was taken.
        assert_eq!(f64s(&get(&a, "TimeValue").3), [0.015]);
        assert_eq!(i64s(&get(&a, "step").3), [1234]);
        let cell_file = cell_vtu(&s.cell, when);
        let cell = arrays(&cell_file);
        assert_eq!(f64s(&get(&cell, "TimeValue").3), [0.015]);
        // The cell has no data arrays, so no empty <CellData> element (valid, but noise).
        let head = String::from_utf8_lossy(&cell_file[..cell_file.len().min(2000)]).into_owned();
        assert!(
            !head.contains("CellData") && !head.contains("PointData"),
            "{head}"
        );
        assert_eq!(i64s(&get(&a, "id").3), [0, 1]);
        let p = get(&a, "position");
        assert_eq!((p.1.as_str(), p.2), ("Float64", 3));
        assert_eq!(f64s(&p.3), [0.002, 0.015, 0.02, 0.006, 0.015, 0.02]);
        assert_eq!(f64s(&get(&a, "radius").3), s.radius);
        let v = get(&a, "velocity");
        assert_eq!((v.1.as_str(), v.2), ("Float32", 3));
        assert_eq!(f32s(&v.3), [1.0, 2.0, 3.0, -1.0, 0.5, 0.25]);
        assert_eq!(i64s(&get(&a, "contacts").3), [1, 1]);
        assert_eq!(f32s(&get(&a, "contact_force").3)[..3], [0.5, 0.0, 0.0]);
        assert_eq!(i64s(&get(&a, "connectivity").3), [0, 1]);
        assert_eq!(i64s(&get(&a, "offsets").3), [1, 2]);
        assert_eq!(get(&a, "types").3, [VTK_VERTEX; 2]);
    }

    #[test]
    fn a_contact_carries_its_normal_tangential_and_total_force_on_its_first_sphere() {
        let s = two_spheres();
        let law = ContactLaw::linear(1e6, 1e6, 0.5);
        let when = When { step: 0, eps1: 0.0 };
        let a = arrays(&contacts_vtu(&s, &law, when));
        assert_eq!(i64s(&get(&a, "step").3), [0]);
        assert_eq!(
            (i64s(&get(&a, "id1").3), i64s(&get(&a, "id2").3)),
            (vec![0], vec![1])
        );
        // Centres 4 mm apart along x, radii 2 and 2.5 mm: 0.5 mm overlap, fn = 500 N.
        let f_n = f32s(&get(&a, "normal_force").3)[0];
        assert!((f_n - 500.0).abs() < 1e-3, "{f_n}");
        assert_eq!(f32s(&get(&a, "tangential_force").3), [0.0, 0.01, -0.02]);
        // The normal force pushes sphere 0 away from sphere 1 (−x).
        let total = f32s(&get(&a, "force").3);
        assert!(
            (total[0] + 500.0).abs() < 1e-3 && total[1..] == [0.01, -0.02],
            "{total:?}"
        );
        assert_eq!(i64s(&get(&a, "sliding").3), [0]);
        assert_eq!(get(&a, "types").3, [VTK_LINE]);
    }

    #[test]
    fn snapshots_every_strain_are_whole_rows() {
        assert_eq!(every_rows(Some(5), None, 1e-4).unwrap(), Some(5));
        assert_eq!(every_rows(None, None, 1e-4).unwrap(), None);
        assert_eq!(every_rows(None, Some(0.001), 1e-4).unwrap(), Some(10));
        assert_eq!(every_rows(None, Some(0.00026), 1e-4).unwrap(), Some(3));
        for bad in [0.0, 1e-5, -0.01, f64::NAN] {
            let e = every_rows(None, Some(bad), 1e-4).unwrap_err();
            assert_eq!(crate::error::class_of(&e), crate::error::Class::BadInput);
            assert!(format!("{e:#}").contains("shear.output_interval"), "{e:#}");
        }
    }
}
