//! `pfem xdmf` through the binary: the sidecar of a state file, a run folder
//! (also written by `pfem run` and `pfem resume`) and an archive (also
//! written by `pfem archive`); every HDF5 reference names a dataset of the
//! file with the shape its `Dimensions` say; the time values are load
//! factors; errors name the file and write nothing.

use std::fs;
use std::path::Path;

use serde_json::Value;

use super::support::*;

/// Every `file:/path` reference of `xml` with its `Dimensions`.
fn refs(xml: &str) -> Vec<(String, String, String)> {
    let mut out = Vec::new();
    for part in xml.split("<DataItem ").skip(1) {
        let head = &part[..part.find('>').unwrap()];
        if !head.contains(r#"Format="HDF""#) {
            continue;
        }
        let dims = head.split("Dimensions=\"").nth(1).unwrap().split('"').next().unwrap();
        let text = &part[part.find('>').unwrap() + 1..part.find("</DataItem>").unwrap()];
        let (f, p) = text.split_once(':').unwrap();
        out.push((f.to_string(), p.to_string(), dims.to_string()));
    }
    out
}

/// Each reference exists in the file it names (relative to `dir`) with that shape.
fn check(dir: &Path, xml: &str) -> usize {
    let rs = refs(xml);
    with_h5(|| {
        for (f, p, dims) in &rs {
            let h = hdf5::File::open(dir.join(f)).unwrap();
            let d = h.dataset(p).unwrap_or_else(|e| panic!("{f}:{p}: {e}"));
            let shape: Vec<String> = d.shape().iter().map(|k| k.to_string()).collect();
            assert_eq!(&shape.join(" "), dims, "{f}:{p}");
        }
    });
    rs.len()
}

fn times(xml: &str) -> Vec<f64> {
    xml.split("<Time Value=\"")
        .skip(1)
        .map(|s| s.split('"').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn run_resume_archive_and_the_command_write_sidecars_that_reference_the_files() {
    let d = scene_dir(SMALL);
    let steps = 4;
    pfem(d.path(), &["run", "scene.toml", "-o", "run", "-q", "--until", "2"]).ok();
    let sidecar = d.path().join("run/run.xdmf");
    let xml = fs::read_to_string(&sidecar).unwrap();
    assert_eq!(times(&xml), [0.0, 0.25, 0.5], "pfem run: steps 0..=2");
    pfem(d.path(), &["resume", "run", "-q"]).ok();
    let xml = fs::read_to_string(&sidecar).unwrap();
    let t: Vec<f64> = (0..=steps).map(|k| k as f64 / steps as f64).collect();
    assert_eq!(times(&xml), t, "pfem resume rewrites it");
    assert!(check(&d.path().join("run"), &xml) > 20);
    assert!(xml.contains(r#"CollectionType="Temporal""#));
    assert!(xml.contains("step-0003.h5:/mesh/triangles"));

    // pfem xdmf of the folder writes the same text; --json summarises it.
    fs::remove_file(&sidecar).unwrap();
    let r = pfem(d.path(), &["xdmf", "run", "--json"]).ok();
    assert_eq!(fs::read_to_string(&sidecar).unwrap(), xml);
    assert!(r.stderr.contains("run (run, 5 steps) -> run/run.xdmf"), "{}", r.stderr);
    let v: Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(v["source"], "run");
    assert_eq!(v["steps"], serde_json::json!([0, 1, 2, 3, 4]));
    assert_eq!(v["time_values"][4], 1.0);

    // A state file: SRC.xdmf beside it; -o elsewhere names it relatively.
    pfem(d.path(), &["xdmf", "run/step-0002.h5"]).ok();
    let one = fs::read_to_string(d.path().join("run/step-0002.h5.xdmf")).unwrap();
    assert_eq!(times(&one), [0.5]);
    assert!(!one.contains("Temporal"));
    assert!(check(&d.path().join("run"), &one) > 10);
    fs::create_dir(d.path().join("elsewhere")).unwrap();
    pfem(d.path(), &["xdmf", "run/step-0002.h5", "-o", "elsewhere/s.xdmf"]).ok();
    let moved = fs::read_to_string(d.path().join("elsewhere/s.xdmf")).unwrap();
    assert!(moved.contains("../run/step-0002.h5:/particles/x"));
    check(&d.path().join("elsewhere"), &moved);

    // An archive: pfem archive writes ARCHIVE.xdmf, referencing /steps/NNNN.
    pfem(d.path(), &["archive", "run", "-o", "a.h5"]).ok();
    let a = fs::read_to_string(d.path().join("a.h5.xdmf")).unwrap();
    assert_eq!(times(&a), t);
    assert!(a.contains("a.h5:/steps/0004/particles/x"));
    assert!(check(d.path(), &a) > 20);
    let r = pfem(d.path(), &["xdmf", "a.h5", "-o", "b.xdmf", "--json"]).ok();
    assert_eq!(fs::read_to_string(d.path().join("b.xdmf")).unwrap(), a);
    let v: Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(v["source"], "archive");
}

#[test]
fn bad_sources_and_outputs_are_one_line_errors_and_write_nothing() {
    let d = scene_dir(SMALL);
    fs::write(d.path().join("junk.h5"), b"not hdf5").unwrap();
    fs::create_dir(d.path().join("empty")).unwrap();
    let before = listing(d.path());
    assert_error(
        &pfem(d.path(), &["xdmf", "junk.h5"]),
        2,
        &["junk.h5", "not an HDF5 file"],
    );
    assert_error(&pfem(d.path(), &["xdmf", "missing.h5"]), 2, &["missing.h5"]);
    assert_error(&pfem(d.path(), &["xdmf", "empty"]), 2, &["empty", "no step-NNNN.h5"]);
    assert_eq!(listing(d.path()), before, "nothing written");
    pfem(d.path(), &["init", "scene.toml", "-o", "s.h5"]).ok();
    let before_out = listing(d.path());
    assert_error(
        &pfem(d.path(), &["xdmf", "s.h5", "-o", "nofolder/s.xdmf"]),
        4,
        &["nofolder"],
    );
    assert_eq!(listing(d.path()), before_out);
    // The step-0 state: the particles as vertices, no boundary grid.
    pfem(d.path(), &["xdmf", "s.h5"]).ok();
    let xml = fs::read_to_string(d.path().join("s.h5.xdmf")).unwrap();
    assert!(xml.contains(r#"TopologyType="Polyvertex" NumberOfElements="25""#));
    assert!(!xml.contains(r#"Name="boundary""#));
    check(d.path(), &xml);
}
