//! Self-contact (`tool.self_contact = true`, docs/method.md §7) through the
//! binary, on the dynamic vertical-cutting scene at spacing 0.5 with
//! keep_apart, contact between pieces and released material: at every step
//! from 2, detect's `/boundary/self_apart` holds only pairs of particles
//! that were on the boundary of one piece of the step before's mesh, within
//! `2 r` of each other, not joined by an edge of it and more than 8
//! boundary steps apart (recomputed here by a breadth-first search); no
//! triangle of the step's mesh has an edge on a pair; neither the mesh
//! stage's output nor the step file keeps the dataset. The 44 steps run to
//! their end and the off-cut comes apart at step 32 and stays apart (the
//! numbers of `pipelines/vertical-cutting/README.md`). Without the switch
//! the dataset is not written.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::Path;

use crate::support::*;

fn run(dir: &Path, out: &str, on: bool, until: &str) {
    let set = format!("tool.self_contact={on}");
    let sets = [
        "particles.spacing=0.5",
        "tool.contact_pieces=true",
        "tool.release_material=true",
        set.as_str(),
    ];
    run_dynamic_cut(dir, out, &sets, until);
}

/// Boundary steps (breadth-first over the boundary edges) from `a` to `b`, if at most `cap`.
fn steps(adj: &BTreeMap<u32, Vec<u32>>, a: u32, b: u32, cap: u32) -> Option<u32> {
    let mut seen = BTreeMap::from([(a, 0u32)]);
    let mut queue = VecDeque::from([a]);
    while let Some(q) = queue.pop_front() {
        let d = seen[&q];
        if q == b {
            return Some(d);
        }
        if d == cap {
            continue;
        }
        for &r in adj.get(&q).into_iter().flatten() {
            if let std::collections::btree_map::Entry::Vacant(e) = seen.entry(r) {
                e.insert(d + 1);
                queue.push_back(r);
            }
        }
    }
    None
}

#[test]
fn faces_of_one_piece_are_not_welded() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let last = 44u32;
    run(p, "self", true, &last.to_string());
    run(p, "plain", false, "3");
    let (mut n_pairs, mut apart_at) = (0, None);
    for k in 2..=last {
        let detected = read(&p.join(format!("self/stages/step-{k:04}-detect.h5")));
        let mesh = read(&p.join(format!("self/stages/step-{k:04}-mesh.h5")));
        let n = mesh.rows("/particles/id").unwrap();
        let before = read(&p.join(format!("self/step-{:04}.h5", k - 1)));
        let prev: Vec<[u32; 3]> = before.index_rows("/mesh/triangles", n).unwrap();
        let x = detected.points("/particles/x").unwrap();
        let r = detected.attr_f64("/boundary", "r").unwrap();
        let label = pfem::testing::connected_pieces(n, &prev);
        let mut count: BTreeMap<(u32, u32), u32> = BTreeMap::new();
        for t in &prev {
            for m in 0..3 {
                let (a, b) = (t[m].min(t[(m + 1) % 3]), t[m].max(t[(m + 1) % 3]));
                *count.entry((a, b)).or_default() += 1;
            }
        }
        let mut adj: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for (&(a, b), &c) in &count {
            if c == 1 {
                adj.entry(a).or_default().push(b);
                adj.entry(b).or_default().push(a);
            }
        }
        let pairs: Vec<[u32; 2]> = detected.index_rows("/boundary/self_apart", n).unwrap();
        for &[a, b] in &pairs {
            let (xa, xb) = (x[a as usize], x[b as usize]);
            assert!(
                adj.contains_key(&a) && adj.contains_key(&b),
                "step {k}: {a} {b} not on the boundary"
            );
            assert_eq!(label[a as usize], label[b as usize], "step {k}: {a} {b} in two pieces");
            assert!(!count.contains_key(&(a.min(b), a.max(b))), "step {k}: {a} {b} an edge");
            assert!(
                (xa[0] - xb[0]).hypot(xa[1] - xb[1]) <= 2.0 * r,
                "step {k}: {a} {b} beyond 2 r"
            );
            assert!(
                steps(&adj, a, b, 8).is_none(),
                "step {k}: {a} {b} within 8 boundary steps"
            );
        }
        n_pairs += pairs.len();
        let set: BTreeSet<(u32, u32)> = pairs.iter().map(|q| (q[0].min(q[1]), q[0].max(q[1]))).collect();
        let tris: Vec<[u32; 3]> = mesh.index_rows("/mesh/triangles", n).unwrap();
        for t in &tris {
            for m in 0..3 {
                let (a, b) = (t[m].min(t[(m + 1) % 3]), t[m].max(t[(m + 1) % 3]));
                assert!(!set.contains(&(a, b)), "step {k}: triangle {t:?} joins a far pair");
            }
        }
        assert!(!mesh.has("/boundary/self_apart"), "step {k}: mesh removes it");
        let step = read(&p.join(format!("self/step-{k:04}.h5")));
        assert!(!step.has("/boundary/self_apart"), "step {k}");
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
    eprintln!("self-contact at 0.5: {n_pairs} far pairs over {last} steps, apart at {apart_at:?}");
    assert_eq!(apart_at, Some(32), "the off-cut comes apart at step 32");
    for k in 1..=3u32 {
        let plain = read(&p.join(format!("plain/stages/step-{k:04}-detect.h5")));
        assert!(!plain.has("/boundary/self_apart"), "step {k}");
    }
    let first = read(&p.join("self/stages/step-0001-detect.h5"));
    assert!(!first.has("/boundary/self_apart"), "no mesh before step 1");
}
