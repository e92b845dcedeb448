//! What a run leaves for its reader: ParaView snapshots, one peak everywhere, the report's labels.

use super::*;

/// Parse an XML file (well-formed, or the test fails) into (element name, attributes) in order;
/// of a binary .vtu, the XML before its appended data.
fn xml_elements(path: &std::path::Path) -> Vec<(String, Vec<(String, String)>)> {
    let mut bytes = std::fs::read(path).unwrap();
    let appended = b"<AppendedData";
    if let Some(at) = bytes.windows(appended.len()).position(|w| w == appended) {
        bytes.truncate(at);
        bytes.extend_from_slice(b"</VTKFile>");
    }
    let mut out = Vec::new();
    for e in xml::reader::EventReader::new(bytes.as_slice()) {
        if let xml::reader::XmlEvent::StartElement {
            name, attributes, ..
        } = e.unwrap()
        {
            out.push((
                name.local_name,
                attributes
                    .into_iter()
                    .map(|a| (a.name.local_name, a.value))
                    .collect(),
            ));
        }
    }
    out
}

#[test]
fn paraview_snapshots_hold_every_sphere_and_leave_the_run_unchanged() {
    let d = tmp("vtk");
    let run = |out: &std::path::Path, vtk: &[&str]| {
        let mut extra = vec!["--set", "shear.max_axial_strain=0.002"];
        extra.extend(vtk);
        let a = cli::ctc_of_sample1000(out, &extra);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        let (ok, _, err) = triax(&a);
        assert!(ok, "{err}");
    };
    run(&d.join("a"), &["--vtk-every", "5", "--vtk-contacts"]);
    run(&d.join("b"), &[]);
    // A strain flag reads a percentage as --set does: 0.05 % is every 5 rows of 0.01 %.
    run(&d.join("c"), &["--vtk-every-strain", "0.05%"]);
    let snapshots = |dir: &str| -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(d.join(dir))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".vtu") && !n.contains("contacts"))
            .collect();
        names.sort();
        names
    };
    assert_eq!(snapshots("c/vtk"), snapshots("a/vtk"));
    let wrong = cli::ctc_of_sample1000(&d.join("w"), &["--vtk-every-strain", "10kPa"]);
    cli::run(wrong)
        .expect_code(2)
        .says("kPa is a unit of pressure");
    assert_eq!(
        std::fs::read(d.join("a/series.csv")).unwrap(),
        std::fs::read(d.join("b/series.csv")).unwrap(),
        "snapshots changed the run"
    );
    let vtk = d.join("a/vtk");
    let pvd = xml_elements(&vtk.join("ctc.pvd"));
    let sets: Vec<_> = pvd.iter().filter(|(n, _)| n == "DataSet").collect();
    // 0.2 % at one row per 0.01 %: rows 0, 5, …, 20, particles, cell and contacts each.
    assert_eq!(sets.len(), 3 * 5);
    let attr = |a: &[(String, String)], k: &str| a.iter().find(|(n, _)| n == k).unwrap().1.clone();
    let rows =
        triax::records::read_rows(std::fs::File::open(d.join("a/series.csv")).unwrap()).unwrap();
    for (_, a) in &sets {
        let file = vtk.join(attr(a, "file"));
        assert!(file.exists(), "{}", file.display());
        let piece = xml_elements(&file)
            .into_iter()
            .find(|(n, _)| n == "Piece")
            .unwrap()
            .1;
        let (points, cells) = (
            attr(&piece, "NumberOfPoints"),
            attr(&piece, "NumberOfCells"),
        );
        match attr(a, "part").as_str() {
            "0" => assert_eq!((points.as_str(), cells.as_str()), ("1000", "1000")),
            "1" => assert_eq!((points.as_str(), cells.as_str()), ("8", "1")),
            _ => {
                // One line per contact, two points each: the contacts of the row at that strain.
                let lines: u64 = cells.parse().unwrap();
                assert_eq!(points.parse::<u64>().unwrap(), 2 * lines);
                let at: f64 = attr(a, "timestep").parse().unwrap();
                let row = rows
                    .iter()
                    .find(|r| r.eps1 == at)
                    .expect("a row at the snapshot");
                assert_eq!(lines, row.n_contacts, "contacts at ε1 = {at}");
            }
        }
    }
    let last: f64 = attr(&sets.last().unwrap().1, "timestep").parse().unwrap();
    // The f64 rounding of 1e4 length increments: measured 2.1e-13, bar 4.7×.
    assert!(
        (last - 0.002).abs() < 1e-12,
        "time is the axial strain: {last}"
    );
}

/// One peak: the console's shear line, the paper's summary on stdout, summary.json (its old names
/// aliases of `peak`) and the report's table give one peak of σI/σIII, at one strain.
#[test]
fn one_peak_on_the_console_in_summary_json_and_in_the_report() {
    let d = tmp("one-peak");
    let paper = Args::new("paper").opt("--sample", SAMPLE1000).cpu();
    let out = cli::run(paper.sets(&["shear.max_axial_strain=0.002"]).out(&d));
    out.expect_ok();
    let (stdout, stderr) = (&out.stdout, &out.stderr);
    let report = std::fs::read_to_string(d.join("report.md")).unwrap();
    for path in ["ctc", "psc"] {
        let s: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join(path).join("summary.json")).unwrap(),
        )
        .unwrap();
        let (ratio, eps1) = (
            s["peak"]["ratio"].as_f64().unwrap(),
            s["peak"]["eps1"].as_f64().unwrap(),
        );
        assert_eq!(s["peak_ratio"].as_f64(), Some(ratio), "{path}: the alias");
        assert_eq!(s["eps1_at_peak"].as_f64(), Some(eps1), "{path}: the alias");
        assert_eq!(s["b_at_peak"], s["peak"]["b"], "{path}: the alias");
        assert_eq!(s["ratio_at_end"], s["end"]["ratio"], "{path}: the alias");
        let console = format!("{path}: peak σI/σIII = {ratio:.3} (φ");
        assert!(stderr.contains(&console), "{console} in\n{stderr}");
        let at = format!("at ε1 = {:.2} %", 100.0 * eps1);
        assert!(
            stderr
                .lines()
                .any(|l| l.contains(&console) && l.contains(&at)),
            "{stderr}"
        );
        let printed = format!(
            "{path}: peak σI/σIII {ratio:.3} at ε1 {:.2} %",
            100.0 * eps1
        );
        assert!(stdout.contains(&printed), "{printed} in\n{stdout}");
        let row = format!("| {} peak σI/σIII | not given", path.to_uppercase());
        let line = report
            .lines()
            .find(|l| l.starts_with(&row))
            .unwrap_or_else(|| panic!("{row} in\n{report}"));
        assert!(line.contains(&format!("| {ratio:.3} |")), "{line}");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

/// `triax report` of two CTC runs: told apart by their directories unless `--label` names them,
/// PNGs at `--dpi`, and the conditions of the runs in report.md.
#[test]
fn report_labels_two_runs_of_one_path_and_draws_at_the_dpi_asked() {
    let d = tmp("report-labels");
    let a = cli::ctc_of_sample1000(&d.join("dense"), &["--set", "shear.max_axial_strain=0.001"]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let (ok, _, err) = triax(&a);
    assert!(ok, "{err}");
    copy_dir(&d.join("dense"), &d.join("loose"));
    let (dense, loose, out) = (d.join("dense"), d.join("loose"), d.join("out"));
    let report = |extra: &[&str]| {
        let mut args = vec!["report", dense.to_str().unwrap(), loose.to_str().unwrap()];
        args.extend(["--out", out.to_str().unwrap()]);
        args.extend(extra);
        let (ok, _, err) = triax(&args);
        assert!(ok, "{err}");
        std::fs::read_to_string(out.join("report.md")).unwrap()
    };
    let md = report(&[]);
    assert_holds(&md, &["| CTC (dense) | CTC |", "| CTC (loose) | CTC |"]);
    assert!(
        md.contains("*What was run:* N = 1000 · σ3 = 100 kPa"),
        "{md}"
    );
    assert!(md.contains("`shear.max_axial_strain=0.001`"), "{md}");
    let png = std::fs::read(out.join("paths_ratio.png")).unwrap();
    assert_eq!(
        &png[16..24],
        &[0, 0, 4, 176, 0, 0, 3, 132],
        "1200 × 900 at 150 dpi"
    );
    let md = report(&["--label", "μ 0.5", "--label", "μ 0.3", "--dpi", "100"]);
    assert_holds(&md, &["| μ 0.5 | CTC |", "| μ 0.3 | CTC |"]);
    let svg = std::fs::read_to_string(out.join("paths_ratio.svg")).unwrap();
    assert!(svg.contains("μ 0.5") && svg.contains("μ 0.3"), "the legend");
    let png = std::fs::read(out.join("paths_ratio.png")).unwrap();
    assert_eq!(
        &png[16..24],
        &[0, 0, 3, 32, 0, 0, 2, 88],
        "800 × 600 at 100 dpi"
    );
    let (code, err) = triax_code([
        "report",
        dense.to_str().unwrap(),
        "--label",
        "a",
        "--label",
        "b",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--label given 2 times for 1 runs"), "{err}");
    std::fs::remove_dir_all(&d).unwrap();
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

#[test]
fn a_report_of_a_run_named_relatively_says_where_it_wrote() {
    // `triax report ctc` from the run's parent: written there, and said as ".", not as nothing.
    let d = tmp("relreport");
    let ctc = cli::ctc_of_sample1000(&d.join("ctc"), &["--set", "shear.max_axial_strain=0.0004"]);
    cli::run(ctc).expect_ok();
    let out = cli::output({
        let mut c = cli::triax(["report", "ctc"]);
        c.current_dir(d.path());
        c
    });
    out.expect_ok();
    assert!(out.stdout.contains("report.md to .\n"), "{}", out.stdout);
    assert!(d.join("report.md").exists());
}
