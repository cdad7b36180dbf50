//! `solver.transfer = "carry"` (the default): in each step every triangle the
//! previous mesh had too keeps its exact Gauss-point F as `F_old`; only the
//! new triangles interpolate it from the projected nodal F (eq. 19).
//! `"project"` interpolates for every triangle.

#[path = "cli_common.rs"]
mod common;

use std::collections::BTreeMap;

use common::*;
use pfem::Mat2;

/// Checks step `k` of a run folder against step `k - 1` and returns
/// (carried, interpolated) triangle counts.
fn check_step(dir: &std::path::Path, k: u32, carry: bool) -> (usize, usize) {
    let prev = read(&dir.join(format!("step-{:04}.h5", k - 1)));
    let now = read(&dir.join(format!("step-{k:04}.h5")));
    let n = now.i64s("/particles/id").unwrap().len();
    let tris = now.index_rows::<3>("/mesh/triangles", n).unwrap();
    let f_old = now.tensors("/gauss/F_old").unwrap();
    let nodal = prev.tensors("/particles/F").unwrap();
    let carried_before: BTreeMap<[u32; 3], Mat2> = if carry && prev.has("/transfer/triangles") {
        let t = prev.index_rows::<3>("/transfer/triangles", n).unwrap();
        let f = prev.tensors("/transfer/gauss_F").unwrap();
        assert_eq!(t, prev.index_rows::<3>("/mesh/triangles", n).unwrap(), "step {}: /transfer holds that step's mesh", k - 1);
        t.iter().map(|t| { let mut s = *t; s.sort_unstable(); s }).zip(f).collect()
    } else {
        BTreeMap::new()
    };
    let (mut c, mut i) = (0, 0);
    for (e, t) in tris.iter().enumerate() {
        let mut key = *t;
        key.sort_unstable();
        match carried_before.get(&key) {
            Some(f) => {
                assert_eq!(f_old[e], *f, "step {k}, triangle {t:?}: carried F_old must be the previous Gauss F bit for bit");
                c += 1;
            }
            None => {
                let mean = (nodal[t[0] as usize] + nodal[t[1] as usize] + nodal[t[2] as usize]) / 3.0;
                assert!((f_old[e] - mean).norm() <= 1e-14 * mean.norm(), "step {k}, triangle {t:?}: new triangles interpolate the nodal F");
                i += 1;
            }
        }
    }
    assert_eq!(now.attr_i64("/solution", "f_old_carried"), Some(c as i64), "step {k}");
    let source = now.attr_str("/solution", "f_old_source").unwrap().to_string();
    let expect = if c == 0 { "interpolated" } else if i == 0 { "carried" } else { "partly carried" };
    assert_eq!(source, expect, "step {k}");
    (c, i)
}

#[test]
fn carry_keeps_the_gauss_f_of_every_kept_triangle_and_projects_the_new_ones() {
    // The punched strip, coarse: the ring at the hole changes the mesh in every
    // step, most triangles stay.
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/pipelines/punched-strip/scene.toml")).unwrap();
    let d = scene_dir(&text);
    let p = d.path();
    for transfer in ["carry", "project"] {
        pfem(p, &["run", "scene.toml", "-o", transfer, "-q", "--until", "6", "--set", "particles.spacing=0.5", "--set", &format!("solver.transfer={transfer}")]).ok();
    }
    let (mut partly, mut carried_total) = (0, 0);
    for k in 2..=6 {
        let (c, i) = check_step(&p.join("carry"), k, true);
        partly += (c > 0 && i > 0) as u32;
        carried_total += c;
        let (c, _) = check_step(&p.join("project"), k, false);
        assert_eq!(c, 0);
    }
    assert!(carried_total > 0 && partly > 0, "the scene must exercise a partial carry-over (carried {carried_total}, partial steps {partly})");
}
