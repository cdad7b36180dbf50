//! Pieces stay apart (`tool.keep_apart = true`, docs/method.md §7) through
//! the binary, on the dynamic vertical-cutting scene at spacing 0.5, where
//! the off-cut comes apart from the clamped part at step 32: at every step
//! from 2, `/boundary/piece_before` is the connected pieces of the step
//! before's mesh (recomputed here with a breadth-first search, a free
//! particle a label of its own), every triangle of the step's mesh has one
//! label on its three particles, every triangle of `/mesh/kept_apart` has
//! two, `@n_kept_apart` counts them, and the number of pieces never grows
//! back to one once the off-cut is off. Without the switch neither dataset
//! is written.

use std::path::Path;

use crate::support::*;

fn run(dir: &Path, out: &str, apart: bool, until: &str) {
    let set = format!("tool.keep_apart={apart}");
    run_dynamic_cut(dir, out, &["particles.spacing=0.5", set.as_str()], until);
}

/// The oracle of the labels ([`pfem::testing::connected_pieces`]) as i64.
fn labels(n: usize, tris: &[[u32; 3]]) -> Vec<i64> {
    pfem::testing::connected_pieces(n, tris)
        .into_iter()
        .map(i64::from)
        .collect()
}

#[test]
fn separated_pieces_are_not_meshed_into_one_another() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let last = 36u32;
    run(p, "apart", true, &last.to_string());
    run(p, "plain", false, "3");
    let mut removed_total = 0;
    let mut apart_at = None;
    for k in 2..=last {
        let mesh = read(&p.join(format!("apart/stages/step-{k:04}-mesh.h5")));
        let n = mesh.rows("/particles/id").unwrap();
        let before = read(&p.join(format!("apart/step-{:04}.h5", k - 1)));
        let want = labels(n, &before.index_rows("/mesh/triangles", n).unwrap());
        let label = mesh.i64s("/boundary/piece_before").unwrap();
        assert_eq!(label, want, "step {k}: the labels are the pieces of the step before");
        let tris: Vec<[u32; 3]> = mesh.index_rows("/mesh/triangles", n).unwrap();
        let one =
            |t: &[u32; 3]| label[t[0] as usize] == label[t[1] as usize] && label[t[1] as usize] == label[t[2] as usize];
        assert!(tris.iter().all(one), "step {k}: a kept triangle welds two pieces");
        let welds: Vec<[u32; 3]> = mesh.index_rows("/mesh/kept_apart", n).unwrap();
        assert!(
            welds.iter().all(|t| !one(t)),
            "step {k}: a removed triangle did not weld"
        );
        assert_eq!(
            mesh.attr_i64("/mesh", "n_kept_apart"),
            Some(welds.len() as i64),
            "step {k}"
        );
        removed_total += welds.len();
        let pieces = mesh.attr_i64("/mesh", "n_pieces").unwrap();
        match apart_at {
            None if pieces >= 2 => apart_at = Some(k),
            Some(_) => assert!(
                pieces >= 2,
                "step {k}: the off-cut was meshed into the clamped part again"
            ),
            None => {}
        }
    }
    assert!(removed_total > 0, "no triangle was kept apart in {last} steps");
    assert_eq!(apart_at, Some(32), "the off-cut comes apart at step 32");
    for k in 1..=3u32 {
        let plain = read(&p.join(format!("plain/stages/step-{k:04}-mesh.h5")));
        assert!(
            !plain.has("/boundary/piece_before") && !plain.has("/mesh/kept_apart"),
            "step {k}"
        );
        assert!(plain.attr_i64("/mesh", "n_kept_apart").is_none(), "step {k}");
    }
    // step 1 has no mesh before it: nothing to keep apart
    let first = read(&p.join("apart/stages/step-0001-mesh.h5"));
    assert!(!first.has("/boundary/piece_before") && !first.has("/mesh/kept_apart"));
}
