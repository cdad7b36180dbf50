//! The tool's cut of the mesh (`tool.cut = true`, docs/method.md §3) through
//! the binary, on the vertical-cutting scene at spacing 0.5: every step's
//! mesh has no tool corner strictly inside a triangle at the step's start
//! (checked here with `f64` orientations on the state's own positions and
//! the tool's start polygon, independently of the exact predicates), the
//! kept and the cut triangles together are the alpha-complex of step 1,
//! `@n_tool_cut` counts `/mesh/tool_cut`, and without the switch neither is
//! written.

use std::path::Path;

use crate::support::*;

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/pipelines/vertical-cutting/scene.toml");

fn run(dir: &Path, out: &str, cut: bool) {
    let mut sets = vec!["particles.spacing=0.5", "steps.count=18"];
    if cut {
        sets.push("tool.cut=true");
    }
    run_scene(dir, SCENE, out, &sets, "6");
}

fn orient(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

#[test]
fn no_tool_corner_inside_a_triangle_of_a_cut_mesh() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    run(p, "cut", true);
    run(p, "plain", false);
    let mut removed_total = 0;
    for k in 1..=6u32 {
        let mesh = read(&p.join(format!("cut/stages/step-{k:04}-mesh.h5")));
        let n = mesh.rows("/particles/id").unwrap();
        let x = mesh.points("/particles/x").unwrap();
        let tris: Vec<[u32; 3]> = mesh.index_rows("/mesh/triangles", n).unwrap();
        let cut: Vec<[u32; 3]> = mesh.index_rows("/mesh/tool_cut", n).unwrap();
        assert_eq!(mesh.attr_i64("/mesh", "n_tool_cut"), Some(cut.len() as i64), "step {k}");
        removed_total += cut.len();
        // the tool at the step's start: the end pose of the step before (step 1: as given)
        let poly = if k == 1 {
            vec![[12.0, 6.05], [13.5, 6.8], [13.5, 10.0], [12.0, 10.0]]
        } else {
            read(&p.join(format!("cut/step-{:04}.h5", k - 1)))
                .points("/contact/polygon")
                .unwrap()
        };
        let m = poly.len();
        for i in 0..m {
            let v = poly[i];
            if orient(poly[(i + m - 1) % m], v, poly[(i + 1) % m]) <= 0.0 {
                continue;
            }
            for t in &tris {
                let (a, b, c) = (x[t[0] as usize], x[t[1] as usize], x[t[2] as usize]);
                let inside = orient(a, b, v) > 1e-12 && orient(b, c, v) > 1e-12 && orient(c, a, v) > 1e-12;
                assert!(!inside, "step {k}: tool corner {v:?} inside triangle {t:?}");
            }
        }
        if k == 1 {
            // step 1 starts from the same particles: kept + cut = the plain mesh
            let plain = read(&p.join("plain/stages/step-0001-mesh.h5"));
            let mut all: Vec<[u32; 3]> = tris.iter().chain(&cut).copied().collect();
            let mut want: Vec<[u32; 3]> = plain.index_rows("/mesh/triangles", n).unwrap();
            all.sort_unstable();
            want.sort_unstable();
            assert_eq!(all, want);
            assert!(!plain.has("/mesh/tool_cut") && plain.attr_i64("/mesh", "n_tool_cut").is_none());
        }
    }
    assert!(removed_total > 0, "the blade cut no triangle in 6 steps");
}
