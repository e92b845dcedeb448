//! ParaView snapshots as other readers see them: meshio (and VTK's own reader, where the `vtk`
//! Python package is installed) read every binary .vtu of a short run, with the sphere ids and
//! the contact forces; `--vtk-every-strain` takes the snapshots `--vtk-every` would.

mod common;

use std::path::Path;

/// A 0.2 % CTC of the committed sample into `out` with `extra` flags; it must succeed.
fn short_ctc(out: &Path, extra: &[&str]) {
    let mut flags = vec!["--set", "shear.max_axial_strain=0.002", "--vtk-contacts"];
    flags.extend(extra);
    let a = common::cli::ctc_of_sample1000(out, &flags);
    common::cli::run(&a).expect_ok();
}

/// Whether `python3 -c 'import MODULE'` works; if not, the reason, printed.
fn python_has(module: &str) -> bool {
    let ok = std::process::Command::new("python3")
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        println!("skipped: python3 with {module} is not importable (pip install {module})");
    }
    ok
}

/// Run a Python script with the snapshot directory as argv[1]; it must exit 0.
fn python(script: &str, dir: &Path) {
    let o = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Checks every snapshot of a 1000-sphere run: ids 0..N, the fields' shapes, the contacts'
/// total force as the tangential minus the normal along the line from id1 to id2.
const MESHIO_CHECK: &str = r#"
import glob, sys
import meshio, numpy as np
d = sys.argv[1]
files = sorted(glob.glob(d + "/*.vtu"))
assert len(files) == 15, files
for f in files:
    m = meshio.read(f)
    if "_particles_" in f:
        assert m.points.shape == (1000, 3), m.points.shape
        assert (m.point_data["id"].ravel() == np.arange(1000)).all()
        for k, c in [("radius", 1), ("velocity", 3), ("angular_velocity", 3), ("contacts", 1), ("contact_force", 3)]:
            assert m.point_data[k].reshape(1000, -1).shape[1] == c, k
        assert (m.point_data["radius"] > 0).all()
        assert m.cells[0].type == "vertex"
    elif "_contacts_" in f:
        c = {k: v[0] for k, v in m.cell_data.items()}
        n = len(c["id1"])
        assert n > 1000 and m.points.shape == (2 * n, 3), (n, m.points.shape)
        p = m.points.reshape(n, 2, 3)
        unit = (p[:, 1] - p[:, 0]) / np.linalg.norm(p[:, 1] - p[:, 0], axis=1)[:, None]
        fn = c["normal_force"].reshape(n)
        ft = c["tangential_force"].reshape(n, 3)
        total = c["force"].reshape(n, 3)
        assert (fn > 0).all()
        # Float32 fields: 7 digits of forces of about 1 N.
        assert np.abs(total - (ft - fn[:, None] * unit)).max() < 1e-5 * fn.max()
        assert (c["id1"] != c["id2"]).all() and c["id2"].max() < 1000
    else:
        assert m.points.shape == (8, 3) and m.cells[0].type == "hexahedron"
print("ok", len(files))
"#;

/// VTK's XML reader (ParaView's) on every file: the arrays it finds.
const VTK_CHECK: &str = r#"
import glob, sys
import vtk
for f in sorted(glob.glob(sys.argv[1] + "/*.vtu")):
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(f)
    r.Update()
    assert r.GetErrorCode() == 0, f
    g = r.GetOutput()
    assert g.GetNumberOfPoints() > 0, f
    # Each file says when it was taken: its step (as its name) and ε1 (the .pvd's time).
    fd = g.GetFieldData()
    step = int(f.rsplit("_", 1)[1][:-4])
    assert fd.GetArray("step").GetValue(0) == step, f
    assert abs(fd.GetArray("TimeValue").GetValue(0) - 2e-7 * step) < 1e-9, f
    if "_particles_" in f:
        ids = g.GetPointData().GetArray("id")
        assert g.GetNumberOfPoints() == 1000 and ids.GetValue(999) == 999, f
    if "_contacts_" in f:
        assert g.GetCellData().GetArray("tangential_force").GetNumberOfComponents() == 3, f
print("ok")
"#;

#[test]
fn snapshots_every_strain_are_binary_and_readable_by_meshio_and_vtk() {
    let d = common::cli::TempDir::new("vtk-readers");
    short_ctc(&d.join("rows"), &["--vtk-every", "5"]);
    short_ctc(&d.join("strain"), &["--vtk-every-strain", "0.0005"]);
    let (rows, strain) = (d.join("rows/vtk"), d.join("strain/vtk"));
    // Every 0.05 % of strain is every 5 rows of 0.01 %: the same snapshots, byte for byte.
    assert_eq!(
        std::fs::read(rows.join("ctc.pvd")).unwrap(),
        std::fs::read(strain.join("ctc.pvd")).unwrap()
    );
    let mut names: Vec<_> = std::fs::read_dir(&rows)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert_eq!(names.len(), 16);
    for n in &names {
        assert_eq!(
            std::fs::read(rows.join(n)).unwrap(),
            std::fs::read(strain.join(n)).unwrap(),
            "{n:?}"
        );
    }
    let head = std::fs::read(rows.join("ctc_particles_000005000.vtu")).unwrap();
    let text = String::from_utf8_lossy(&head[..400]);
    assert!(
        text.contains("compressor=\"vtkZLibDataCompressor\""),
        "{text}"
    );
    if python_has("meshio") {
        python(MESHIO_CHECK, &rows);
    }
    if python_has("vtk") {
        python(VTK_CHECK, &rows);
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_strain_below_one_row_is_refused_with_the_row_named() {
    let d = common::cli::TempDir::new("vtk-strain-bad");
    let mut a: Vec<String> = [
        "shear",
        concat!(env!("CARGO_MANIFEST_DIR"), "/configs/paper.toml"),
        "--sample",
        concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/sample1000.bin"),
        "--path",
        "ctc",
        "--vtk-every-strain",
        "0.00001",
        "--out",
    ]
    .map(String::from)
    .to_vec();
    a.push(d.join("run").to_string_lossy().into_owned());
    common::cli::run(&a)
        .expect_code(2)
        .says("shear.output_interval");
    assert!(!d.join("run").exists(), "a refused run wrote its directory");
    std::fs::remove_dir_all(&d).unwrap();
}
