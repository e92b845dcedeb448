//! ParaView snapshots of a run: the spheres as a VTK XML UnstructuredGrid (`.vtu`, ASCII: one
//! vertex cell per sphere, point data radius, velocity, angular velocity, contact count and net
//! contact force; positions in metres, x = L ⊙ s), the periodic cell as a second `.vtu` (one
//! hexahedron, so the box is visible), and a `.pvd` collection listing every snapshot with the
//! axial strain as its time. In ParaView: open the .pvd, apply a Glyph filter (sphere, scale by
//! `radius`, scale factor 2) to the particles part.

use crate::cell::Cell;
use crate::engine::State;
use crate::output::write_atomic;
use anyhow::Result;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn data_array(out: &mut String, name: &str, kind: &str, comps: usize, values: &[f64]) {
    let _ = write!(
        out,
        "        <DataArray type=\"{kind}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"ascii\">\n         "
    );
    for v in values {
        let _ = write!(out, " {v:e}");
    }
    out.push_str("\n        </DataArray>\n");
}

fn int_array(out: &mut String, name: &str, values: impl Iterator<Item = i64>) {
    let _ = write!(
        out,
        "        <DataArray type=\"Int64\" Name=\"{name}\" format=\"ascii\">\n         "
    );
    for v in values {
        let _ = write!(out, " {v}");
    }
    out.push_str("\n        </DataArray>\n");
}

/// The spheres of `state` with their net contact forces `force` (N), one per sphere.
pub fn particles_vtu(state: &State, force: &[[f64; 3]]) -> String {
    let n = state.len();
    let l = state.cell.length;
    let mut contacts = vec![0i64; n];
    for c in &state.contacts {
        contacts[c.i as usize] += 1;
        contacts[c.j as usize] += 1;
    }
    let flat = |v: &[[f64; 3]]| v.iter().flatten().copied().collect::<Vec<f64>>();
    let points: Vec<f64> = state
        .pos
        .iter()
        .flat_map(|s| (0..3).map(move |k| s[k] * l[k]))
        .collect();
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n");
    let _ = writeln!(
        x,
        "    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">"
    );
    x.push_str("      <PointData Scalars=\"radius\" Vectors=\"velocity\">\n");
    data_array(&mut x, "radius", "Float64", 1, &state.radius);
    data_array(&mut x, "velocity", "Float64", 3, &flat(&state.vel));
    data_array(
        &mut x,
        "angular_velocity",
        "Float64",
        3,
        &flat(&state.omega),
    );
    int_array(&mut x, "contacts", contacts.into_iter());
    data_array(&mut x, "contact_force", "Float64", 3, &flat(force));
    x.push_str("      </PointData>\n      <Points>\n");
    data_array(&mut x, "position", "Float64", 3, &points);
    x.push_str("      </Points>\n      <Cells>\n");
    int_array(&mut x, "connectivity", 0..n as i64);
    int_array(&mut x, "offsets", 1..=n as i64);
    // VTK_VERTEX = 1
    let _ = write!(
        x,
        "        <DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n         "
    );
    for _ in 0..n {
        x.push_str(" 1");
    }
    x.push_str(
        "\n        </DataArray>\n      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n",
    );
    x
}

/// A contact counts as sliding in the snapshot when |ft| is within this fraction of μ fn, fn taken
/// at the snapshot's positions: the engine's own flag is not part of a `State`, and the positions
/// have drifted by one step since the force pass capped ft (on the 1000-sphere sample this agrees
/// with the series' sliding fraction to about 1 %).
const SLIDING_SLACK: f64 = 1e-3;

/// The contact network of `state` as line cells, one per contact, from the centre of i to the
/// centre of j's nearest image (so a contact across the periodic boundary sticks out of the box
/// instead of spanning it). Cell data: `normal_force` = kn × overlap (N, the linear law's), and
/// `sliding` = 1 where the tangential spring sits on the Coulomb cap (see `SLIDING_SLACK`).
pub fn contacts_vtu(state: &State, kn: f64, friction: f64) -> String {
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
        let d = (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]).sqrt();
        let f_n = kn * (state.radius[i] + state.radius[j] - d).max(0.0);
        let ft = (c.ft[0] * c.ft[0] + c.ft[1] * c.ft[1] + c.ft[2] * c.ft[2]).sqrt();
        normal.push(f_n);
        sliding.push((friction > 0.0 && ft >= friction * f_n * (1.0 - SLIDING_SLACK)) as i64);
    }
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n");
    let _ = writeln!(
        x,
        "    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{nc}\">",
        2 * nc
    );
    x.push_str("      <CellData Scalars=\"normal_force\">\n");
    data_array(&mut x, "normal_force", "Float64", 1, &normal);
    int_array(&mut x, "sliding", sliding.into_iter());
    x.push_str("      </CellData>\n      <Points>\n");
    data_array(&mut x, "position", "Float64", 3, &points);
    x.push_str("      </Points>\n      <Cells>\n");
    int_array(&mut x, "connectivity", 0..2 * nc as i64);
    int_array(&mut x, "offsets", (1..=nc as i64).map(|k| 2 * k));
    // VTK_LINE = 3
    x.push_str("        <DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n         ");
    for _ in 0..nc {
        x.push_str(" 3");
    }
    x.push_str(
        "\n        </DataArray>\n      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n",
    );
    x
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
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n    <Piece NumberOfPoints=\"8\" NumberOfCells=\"1\">\n      <Points>\n");
    data_array(&mut x, "position", "Float64", 3, &corners.concat());
    x.push_str("      </Points>\n      <Cells>\n");
    int_array(&mut x, "connectivity", 0..8);
    int_array(&mut x, "offsets", std::iter::once(8));
    // VTK_HEXAHEDRON = 12
    x.push_str("        <DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n          12\n        </DataArray>\n      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
    x
}

/// A growing snapshot collection in `dir`: `<name>.pvd` rewritten (atomically) after each one.
pub struct Collection {
    dir: PathBuf,
    name: String,
    /// The contact network too, with (kn, μ) for its forces and sliding flags.
    network: Option<(f64, f64)>,
    /// (time, files of the parts)
    entries: Vec<(f64, Vec<String>)>,
}

impl Collection {
    /// `network`: also write the contact network, with the contact law's (kn, μ).
    pub fn new(dir: &Path, name: &str, network: Option<(f64, f64)>) -> Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Collection {
            dir: dir.to_path_buf(),
            name: name.to_string(),
            network,
            entries: Vec::new(),
        })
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
        if let Some((kn, mu)) = self.network {
            parts.push((file("contacts"), contacts_vtu(state, kn, mu)));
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
