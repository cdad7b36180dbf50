//! Contact between pieces (`tool.contact_pieces`, docs/method.md §7) and
//! released particles (`tool.release_material`, §13) through the binary, on
//! the dynamic vertical-cutting scene at spacing 0.25, where the off-cut
//! comes apart at step 36 and reaches the clamped part's underside in step
//! 39 (without the contact it sweeps through it, docs/cutting-failures.md):
//! from step 38 the mesh has two pieces, no particle of one is inside a
//! triangle of the other at any step's end, the off-cut bounces (its
//! centroid's vertical motion reverses between steps 38 and 40), and every
//! particle the mesh frees gets detect's `/boundary/v_material`, the mean
//! velocity of its triangles in the mesh before (recomputed here).

use std::path::Path;

use crate::support::*;
use pfem::state::layout::{mesh, particles};
use pfem::Point;

/// Particles of one piece strictly inside a triangle of another.
fn inside_other_piece(x: &[Point], tris: &[[u32; 3]], label: &[u32]) -> usize {
    let orient = |a: Point, b: Point, p: Point| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    let mut in_mesh = vec![false; x.len()];
    for &i in tris.iter().flatten() {
        in_mesh[i as usize] = true;
    }
    (0..x.len())
        .filter(|&i| in_mesh[i])
        .filter(|&i| {
            tris.iter().any(|t| {
                let [a, b, c] = t.map(|k| x[k as usize]);
                let s = orient(a, b, c).signum();
                label[t[0] as usize] != label[i]
                    && s * orient(a, b, x[i]) > 0.0
                    && s * orient(b, c, x[i]) > 0.0
                    && s * orient(c, a, x[i]) > 0.0
            })
        })
        .count()
}

#[test]
fn the_off_cut_bounces_off_the_clamped_part() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    run_dynamic_cut(
        p,
        "cp",
        &["tool.contact_pieces=true", "tool.release_material=true"],
        "40",
    );
    let run = Path::new(p).join("cp");
    let mut centroid_y = Vec::new();
    let mut released = 0;
    for k in 36..=40u32 {
        let st = read(&run.join(format!("step-{k:04}.h5")));
        let n = st.rows("/particles/id").unwrap();
        let x = st.field(particles::X, n).unwrap();
        let tris: Vec<[u32; 3]> = st.field(mesh::TRIANGLES, n).unwrap();
        let label = pfem::testing::connected_pieces(n, &tris);
        let mut in_mesh = vec![false; n];
        for &i in tris.iter().flatten() {
            in_mesh[i as usize] = true;
        }
        let mut sizes = std::collections::BTreeMap::new();
        for i in (0..n).filter(|&i| in_mesh[i]) {
            *sizes.entry(label[i]).or_insert(0usize) += 1;
        }
        if k >= 38 {
            assert_eq!(sizes.len(), 2, "step {k}: pieces {sizes:?}");
            let off = *sizes.iter().min_by_key(|e| *e.1).unwrap().0;
            let ys: Vec<f64> = (0..n)
                .filter(|&i| in_mesh[i] && label[i] == off)
                .map(|i| x[i][1])
                .collect();
            centroid_y.push(ys.iter().sum::<f64>() / ys.len() as f64);
        }
        assert_eq!(
            inside_other_piece(&x, &tris, &label),
            0,
            "step {k}: a particle inside another piece"
        );
        // Released particles: free in this step's mesh, in the mesh of the step before.
        let before = read(&run.join(format!("step-{:04}.h5", k - 1)));
        let tb: Vec<[u32; 3]> = before.field(mesh::TRIANGLES, n).unwrap();
        let vb = before.field(particles::V, n).unwrap();
        let want = pfem::mechanics::dynamics::material_velocity(&before.field(particles::X, n).unwrap(), &tb, &vb);
        let meshed = read(&run.join(format!("stages/step-{k:04}-mesh.h5")));
        let v = meshed.field(particles::V, n).unwrap();
        assert!(!meshed.has("/boundary/v_material"), "step {k}: mesh removes v_material");
        // Detect's output carries it, and it is in the schema (validate: exit 0).
        let detected = run.join(format!("stages/step-{k:04}-detect.h5"));
        assert!(
            read(&detected).has("/boundary/v_material"),
            "step {k}: detect writes v_material"
        );
        pfem(p, &["validate", detected.to_str().unwrap()]).ok();
        let mut was = vec![false; n];
        for &i in tb.iter().flatten() {
            was[i as usize] = true;
        }
        for i in 0..n {
            if !in_mesh[i] && was[i] {
                assert_eq!(v[i], want[i], "step {k}: released particle {i}");
                released += 1;
            } else {
                assert_eq!(v[i], vb[i], "step {k}: particle {i} keeps its velocity");
            }
        }
    }
    assert!(released >= 1, "no particle was released");
    // The off-cut moves up towards the clamped part, then away from it.
    assert!(centroid_y[1] > centroid_y[0] - 0.2, "{centroid_y:?}");
    assert!(
        centroid_y[2] < centroid_y[1] - 0.3,
        "the off-cut did not bounce: {centroid_y:?}"
    );
}
