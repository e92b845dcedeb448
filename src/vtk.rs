//! ParaView snapshots of a run: the spheres as a VTK XML UnstructuredGrid (`.vtu`, ASCII: one
//! vertex cell per sphere, point data radius, velocity, angular velocity, contact count and net
//! contact force; positions in metres, x = L ⊙ s), the periodic cell as a second `.vtu` (one
//! hexahedron, so the box is visible), and a `.pvd` collection listing every snapshot with the
//! axial strain as its time. In ParaView: open the .pvd, apply a Glyph filter (sphere, scale by
//! `radius`, scale factor 2) to the particles part.

use crate::cell::Cell;
use crate::contact::ContactLaw;
use crate::engine::State;
use crate::output::write_atomic;
use anyhow::Result;
use glam::DVec3;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One `<DataArray>` of `comps` components, its values written by `body`.
fn array(out: &mut String, kind: &str, name: &str, comps: usize, body: impl FnOnce(&mut String)) {
    let _ = write!(
        out,
        "        <DataArray type=\"{kind}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"ascii\">\n         "
    );
    body(out);
    out.push_str("\n        </DataArray>\n");
}

fn floats(out: &mut String, name: &str, comps: usize, values: &[f64]) {
    array(out, "Float64", name, comps, |o| {
        for v in values {
            let _ = write!(o, " {v:e}");
        }
    });
}

fn ints(out: &mut String, kind: &str, name: &str, values: impl Iterator<Item = i64>) {
    array(out, kind, name, 1, |o| {
        for v in values {
            let _ = write!(o, " {v}");
        }
    });
}

/// Where a grid's data arrays belong.
enum Data {
    Points,
    Cells,
}

/// An UnstructuredGrid of `points` (x, y, z in metres, flat) in cells of `per_cell` consecutive
/// points of VTK type `cell_type`, with the data arrays `data` writes (on points or cells).
fn grid(
    points: &[f64],
    per_cell: usize,
    cell_type: i64,
    on: Data,
    data: impl FnOnce(&mut String),
) -> String {
    let np = points.len() / 3;
    let nc = np / per_cell;
    let mut x = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n");
    let _ = writeln!(
        x,
        "    <Piece NumberOfPoints=\"{np}\" NumberOfCells=\"{nc}\">"
    );
    let tag = match on {
        Data::Points => "PointData",
        Data::Cells => "CellData",
    };
    let _ = writeln!(x, "      <{tag}>");
    data(&mut x);
    let _ = writeln!(x, "      </{tag}>\n      <Points>");
    floats(&mut x, "position", 3, points);
    x.push_str("      </Points>\n      <Cells>\n");
    ints(&mut x, "Int64", "connectivity", 0..np as i64);
    ints(
        &mut x,
        "Int64",
        "offsets",
        (1..=nc as i64).map(|k| k * per_cell as i64),
    );
    ints(&mut x, "UInt8", "types", std::iter::repeat_n(cell_type, nc));
    x.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
    x
}

/// VTK cell types.
const VTK_VERTEX: i64 = 1;
const VTK_LINE: i64 = 3;
const VTK_HEXAHEDRON: i64 = 12;

/// The spheres of `state` with their net contact forces `force` (N), one per sphere.
pub fn particles_vtu(state: &State, force: &[[f64; 3]]) -> String {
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
    grid(&points, 1, VTK_VERTEX, Data::Points, |x| {
        floats(x, "radius", 1, &state.radius);
        floats(x, "velocity", 3, &flat(&state.vel));
        floats(x, "angular_velocity", 3, &flat(&state.omega));
        ints(x, "Int64", "contacts", contacts.into_iter());
        floats(x, "contact_force", 3, &flat(force));
    })
}

/// A contact counts as sliding in the snapshot when |ft| is within this fraction of μ fn, fn taken
/// at the snapshot's positions: the engine's own flag is not part of a `State`, and the positions
/// have drifted by one step since the force pass capped ft (on the 1000-sphere sample this agrees
/// with the series' sliding fraction to about 1 %).
const SLIDING_SLACK: f64 = 1e-3;

/// The contact network of `state` as line cells, one per contact, from the centre of i to the
/// centre of j's nearest image (so a contact across the periodic boundary sticks out of the box
/// instead of spanning it). Cell data: `normal_force` (`ContactLaw::normal_force`, N), and
/// `sliding` = 1 where the tangential spring sits on the Coulomb cap (`ContactLaw::on_cap`, with
/// `SLIDING_SLACK`).
pub fn contacts_vtu(state: &State, law: &ContactLaw) -> String {
    let l = state.cell.length;
    let nc = state.contacts.len();
    let mut points = Vec::with_capacity(6 * nc);
    let mut normal = Vec::with_capacity(nc);
    let mut sliding = Vec::with_capacity(nc);
    for c in &state.contacts {
        let (i, j) = (c.i as usize, c.j as usize);
        let xi: [f64; 3] = std::array::from_fn(|k| state.pos[i][k] * l[k]);
        let (_, dx) = state.cell.branch(&state.pos[i], &state.pos[j]);
        points.extend_from_slice(&xi);
        points.extend((0..3).map(|k| xi[k] + dx[k]));
        let f_n = law.normal_force(state.radius[i], state.radius[j], DVec3::from(dx).length());
        normal.push(f_n);
        sliding.push(law.on_cap(DVec3::from(c.ft).length(), f_n, SLIDING_SLACK) as i64);
    }
    grid(&points, 2, VTK_LINE, Data::Cells, |x| {
        floats(x, "normal_force", 1, &normal);
        ints(x, "Int64", "sliding", sliding.into_iter());
    })
}

/// The periodic cell [0, L1] × [0, L2] × [0, L3] as one hexahedron.
pub fn cell_vtu(cell: &Cell) -> String {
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
    grid(&corners.concat(), 8, VTK_HEXAHEDRON, Data::Cells, |_| {})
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
        let mut parts = vec![
            (file("particles"), particles_vtu(state, force)),
            (file("cell"), cell_vtu(&state.cell)),
        ];
        if let Some(law) = &self.network {
            parts.push((file("contacts"), contacts_vtu(state, law)));
        }
        for (name, text) in &parts {
            write_atomic(&self.dir.join(name), text.as_bytes())?;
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
