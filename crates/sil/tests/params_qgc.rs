//! `sil params export` / `import`: the parameter file `sil up` flies with, to and from the
//! `.params` files QGroundControl saves and loads.

use std::path::Path;
use std::process::{Command, Output};

fn sil(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sil"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("sil starts")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn export_then_import_into_a_fresh_parameter_file_gives_the_same_values() {
    let d = tempfile::tempdir().unwrap();
    // A parameter file holding one value changed in an earlier session.
    let mut saved = fcs::params::ParamStore::new();
    saved.set("DOBC_A2", 15.0).unwrap();
    saved.set("FD_TRIG_S", 0.25).unwrap();
    std::fs::write(d.path().join("params.txt"), saved.to_text()).unwrap();
    let out = sil(
        &[
            "params",
            "export",
            "--params",
            "params.txt",
            "--out",
            "saved.params",
        ],
        d.path(),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let qgc = std::fs::read_to_string(d.path().join("saved.params")).unwrap();
    assert!(
        qgc.contains("1\t1\tDOBC_A2\t15.000000000000000000\t9\n"),
        "{qgc}"
    );
    assert!(
        qgc.contains("1\t1\tFD_TRIG_S\t0.250000000000000000\t9\n"),
        "{qgc}"
    );

    // Into a new log directory: the file written loads back to every value exported.
    let out = sil(
        &[
            "params",
            "import",
            "saved.params",
            "--params",
            "new/params.txt",
        ],
        d.path(),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("DOBC_A2 10 -> 15"), "{stdout}");
    assert!(stdout.contains("FD_TRIG_S 0.1 -> 0.25"), "{stdout}");
    let written = std::fs::read_to_string(d.path().join("new/params.txt")).unwrap();
    let (back, report) = fcs::params::ParamStore::from_text(&written).unwrap();
    assert!(report.problems.is_empty(), "{:?}", report.problems);
    let mut exported = fcs::params::ParamStore::new();
    assert!(exported.load_qgc_params(&qgc).problems.is_empty());
    assert_eq!(back, exported);
}

#[test]
fn import_reports_each_line_it_skips_and_refuses_inconsistent_values_whole() {
    let d = tempfile::tempdir().unwrap();
    // Saved from a PX4 vehicle: a parameter ftquad lacks, a value out of range, one that fits.
    std::fs::write(
        d.path().join("px4.params"),
        "# Onboard parameters for Vehicle 1\n#\n# Vehicle-Id Component-Id Name Value Type\n\
         1\t1\tEKF2_HGT_REF\t1\t6\n\
         1\t1\tDOBC_A1\t1000.000000000000000000\t9\n\
         1\t1\tDOBC_A3\t12.000000000000000000\t9\n",
    )
    .unwrap();
    let out = sil(&["params", "import", "px4.params"], d.path());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stderr = text(&out.stderr);
    assert!(
        stderr.contains("px4.params: line 4 (EKF2_HGT_REF): unknown parameter"),
        "{stderr}"
    );
    assert!(stderr.contains("px4.params: line 5 (DOBC_A1)"), "{stderr}");
    // The default --params is where `sil up` reads it.
    let written = std::fs::read_to_string(d.path().join("out/up/params.txt")).unwrap();
    let (p, _) = fcs::params::ParamStore::from_text(&written).unwrap();
    assert_eq!(
        (p.get("DOBC_A3"), p.get("DOBC_A1")),
        (Some(12.0), Some(10.0))
    );

    // Values each in range but inconsistent together (the takeoff altitude above the
    // altitude envelope): nothing is written, the old file stays.
    std::fs::write(
        d.path().join("bad.params"),
        "1\t1\tMIS_TAKEOFF_ALT\t90.0\t9\n1\t1\tSHP_ALT_MAX\t50.0\t9\n",
    )
    .unwrap();
    let out = sil(&["params", "import", "bad.params"], d.path());
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("refused, nothing written"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(
        std::fs::read_to_string(d.path().join("out/up/params.txt")).unwrap(),
        written
    );
}
