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
    /// (time, particles file, cell file)
    entries: Vec<(f64, String, String)>,
}

impl Collection {
    pub fn new(dir: &Path, name: &str) -> Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Collection {
            dir: dir.to_path_buf(),
            name: name.to_string(),
            entries: Vec::new(),
        })
    }

    pub fn pvd_path(&self) -> PathBuf {
        self.dir.join(format!("{}.pvd", self.name))
    }

    /// Write the snapshot of `state` at `step`, with `time` (the axial strain) in the collection.
    pub fn add(&mut self, step: u64, time: f64, state: &State, force: &[[f64; 3]]) -> Result<()> {
        let p = format!("{}_particles_{step:09}.vtu", self.name);
        let c = format!("{}_cell_{step:09}.vtu", self.name);
        write_atomic(&self.dir.join(&p), particles_vtu(state, force).as_bytes())?;
        write_atomic(&self.dir.join(&c), cell_vtu(&state.cell).as_bytes())?;
        self.entries.push((time, p, c));
        let mut x = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n");
        for (t, p, c) in &self.entries {
            let _ = writeln!(
                x,
                "    <DataSet timestep=\"{t:e}\" part=\"0\" file=\"{p}\"/>"
            );
            let _ = writeln!(
                x,
                "    <DataSet timestep=\"{t:e}\" part=\"1\" file=\"{c}\"/>"
            );
        }
        x.push_str("  </Collection>\n</VTKFile>\n");
        write_atomic(&self.pvd_path(), x.as_bytes())
    }
}
