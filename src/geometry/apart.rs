//! Material that separated stays separated (docs/method.md §7 (pieces stay apart)): the
//! triangles of a new alpha-complex that would weld together particles the
//! mesh of the step before held in different pieces.
//!
//! The alpha shape of a step knows only the particles' positions: two pieces
//! that came apart (an off-cut and the clamped part, a chip and the
//! workpiece) are meshed into one again as soon as their particles come
//! within the alpha radius of one another, and the weld is a bond the
//! material never had. With the rule on, a triangle is kept only when its
//! three particles carry the same label of the previous mesh
//! ([`particle_labels`]): the labels are the previous mesh's connected
//! pieces (particles joined through shared triangles, edges or vertices),
//! and every particle in no triangle of the previous mesh (a free particle)
//! has a label of its own. So no piece of the new mesh holds particles of two
//! labels ([`welding`]): pieces may split, never join, and a free particle
//! stays free. Purely combinatorial (no geometry): the labels are integers.
//!
//! # Faces of one piece far apart along its boundary (`tool.self_contact`)
//! The labels cannot keep apart two faces of **one** piece: an off-cut still
//! hanging on its ligament that swings into the clamped part, a kerf that
//! closes behind a blade. Such faces are far apart along the piece's
//! boundary and near in space. [`far_boundary_pairs`] lists, from the mesh
//! the step starts from, the pairs of its boundary particles in one piece,
//! within `reach` (the alpha radius' `2 r`: an alpha-complex edge is no
//! longer) of each other at the current positions, not joined by an edge of
//! that mesh, and more than [`FAR_STEPS`] boundary steps apart
//! ([`boundary_steps`]: the breadth-first distance over the boundary's
//! edges, so a pinch vertex joins its loops); [`joins_far_pair`] flags the
//! triangles of the new complex with an edge on such a pair. A notch of a few
//! particles that the alpha shape closes (a boundary particle between its
//! neighbours, the root of a crack) is within [`FAR_STEPS`] and is meshed as
//! before.

use super::NONE;
use crate::Point;

/// Boundary steps beyond which two boundary particles of one piece are far
/// apart along its boundary ([`far_boundary_pairs`]): 8, four spacings
/// each way from a notch's deepest particle. Measured on the dynamic
/// vertical cut at spacing 0.125 (docs/cutting-failures.md, self-contact):
/// no new edge of the alpha shape joined boundary particles more than 3
/// steps apart before the off-cut reached the clamped part; then 25 joined
/// particles hundreds of steps apart.
pub const FAR_STEPS: u32 = 8;

/// The boundary edges of `triangles` (the edges of exactly one triangle) as
/// sorted pairs `[min, max]`, sorted.
pub fn boundary_edges(triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    singles(&sorted_edges(triangles))
}

/// Every edge of every triangle as `[min, max]`, sorted (an interior edge
/// twice).
fn sorted_edges(triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut e: Vec<[u32; 2]> = triangles
        .iter()
        .flat_map(|t| (0..3).map(move |k| [t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3])]))
        .collect();
    e.sort_unstable();
    e
}

/// The entries of the sorted `e` that occur once.
fn singles(e: &[[u32; 2]]) -> Vec<[u32; 2]> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < e.len() {
        let mut j = i + 1;
        while j < e.len() && e[j] == e[i] {
            j += 1;
        }
        if j == i + 1 {
            out.push(e[i]);
        }
        i = j;
    }
    out
}

/// For each of `n` particles, the particles within `k` steps of it over the
/// `edges` (breadth-first distance `<= k`, itself included), sorted; empty
/// for a particle on no edge.
pub fn boundary_steps(n: usize, edges: &[[u32; 2]], k: u32) -> Vec<Vec<u32>> {
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    for &[a, b] in edges {
        adj[a as usize].push(b);
        adj[b as usize].push(a);
    }
    (0..n)
        .map(|p| {
            if adj[p].is_empty() {
                return Vec::new();
            }
            let mut seen = vec![p as u32];
            let mut front = vec![p as u32];
            for _ in 0..k {
                let mut next = Vec::new();
                for &q in &front {
                    for &r in &adj[q as usize] {
                        if !seen.contains(&r) {
                            seen.push(r);
                            next.push(r);
                        }
                    }
                }
                front = next;
            }
            seen.sort_unstable();
            seen
        })
        .collect()
}

/// The pairs `[i, j]` (`i < j`, sorted) of boundary particles of the mesh
/// `triangles` in one of its pieces, within `reach` of each other at the
/// positions `x`, not joined by an edge of `triangles`, and more than `k`
/// boundary steps apart (module doc).
pub fn far_boundary_pairs(x: &[Point], triangles: &[[u32; 3]], reach: f64, k: u32) -> Vec<[u32; 2]> {
    let n = x.len();
    let label = particle_labels(n, triangles);
    let mut all_edges = sorted_edges(triangles);
    let edges = singles(&all_edges);
    all_edges.dedup();
    let near = boundary_steps(n, &edges, k);
    let mut on: Vec<u32> = (0..n as u32).filter(|&i| !near[i as usize].is_empty()).collect();
    // Sweep in x: candidates within reach in x of each other.
    on.sort_by(|&a, &b| x[a as usize][0].total_cmp(&x[b as usize][0]).then(a.cmp(&b)));
    let mut pairs = Vec::new();
    for (m, &i) in on.iter().enumerate() {
        let xi = x[i as usize];
        for &j in &on[m + 1..] {
            let xj = x[j as usize];
            if xj[0] - xi[0] > reach {
                break;
            }
            let pair = [i.min(j), i.max(j)];
            if label[i as usize] == label[j as usize]
                && super::dist(xi, xj) <= reach
                && near[i as usize].binary_search(&j).is_err()
                && all_edges.binary_search(&pair).is_err()
            {
                pairs.push(pair);
            }
        }
    }
    pairs.sort_unstable();
    pairs
}

/// For each triangle, whether one of its edges is one of the sorted `pairs`
/// ([`far_boundary_pairs`]).
pub fn joins_far_pair(triangles: &[[u32; 3]], pairs: &[[u32; 2]]) -> Vec<bool> {
    triangles
        .iter()
        .map(|t| {
            (0..3).any(|k| {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                pairs.binary_search(&[a.min(b), a.max(b)]).is_ok()
            })
        })
        .collect()
}

/// The label of each of `n` particles in the mesh `triangles`: the
/// connected pieces of the mesh through shared vertices (a union-find over
/// the triangles' particles), numbered `0, 1, ...` in the order of their
/// smallest particle index; a particle in no triangle gets the next number
/// of its own, in the same order (so labels are `0 .. n_labels`, dense, and
/// the same for the same mesh whatever the order of its triangles).
pub fn particle_labels(n: usize, triangles: &[[u32; 3]]) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn root(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            let up = parent[parent[i as usize] as usize];
            parent[i as usize] = up;
            i = up;
        }
        i
    }
    for t in triangles {
        for k in 1..3 {
            let (a, b) = (root(&mut parent, t[0]), root(&mut parent, t[k]));
            if a != b {
                // The smaller index is the root: roots are the pieces' smallest particles.
                let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                parent[hi as usize] = lo;
            }
        }
    }
    let mut label = vec![NONE; n];
    let mut next = 0u32;
    for i in 0..n as u32 {
        let r = root(&mut parent, i);
        if label[r as usize] == NONE {
            label[r as usize] = next;
            next += 1;
        }
        label[i as usize] = label[r as usize];
    }
    label
}

/// For each triangle, whether it welds: two of its particles carry
/// different `label`s ([`particle_labels`] of the previous mesh). A
/// triangle that does not weld has one label on all three particles; so
/// every connected piece of the triangles that do not weld lies within one
/// label. Particles whose index is not below `label.len()` are an error of
/// the caller (panics).
pub fn welding(triangles: &[[u32; 3]], label: &[u32]) -> Vec<bool> {
    triangles
        .iter()
        .map(|t| {
            let l = label[t[0] as usize];
            label[t[1] as usize] != l || label[t[2] as usize] != l
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::alpha_shape::{alpha_shape, Method};
    use crate::testing::{connected_pieces, grid, Rng};
    use crate::Point;

    /// Random triangle soups (seeded; a few hundred particles, some in no
    /// triangle) against the search, and the same labels for the triangles
    /// in reverse order with their vertices rotated.
    #[test]
    fn labels_match_a_breadth_first_search() {
        let mut rng = Rng(14);
        for _ in 0..200 {
            let n = 1 + rng.below(300);
            let m = rng.below(n);
            let tris: Vec<[u32; 3]> = (0..m)
                .map(|_| [rng.below(n) as u32, rng.below(n) as u32, rng.below(n) as u32])
                .collect();
            let l = particle_labels(n, &tris);
            assert_eq!(l, connected_pieces(n, &tris));
            let rotated: Vec<[u32; 3]> = tris.iter().rev().map(|t| [t[1], t[2], t[0]]).collect();
            assert_eq!(l, particle_labels(n, &rotated));
        }
    }

    /// Degenerate inputs: no particles, no triangles (every particle its own
    /// label), one triangle, and two triangles sharing only a vertex (one
    /// piece: a vertex is a joint of the material).
    #[test]
    fn degenerate_meshes() {
        assert!(particle_labels(0, &[]).is_empty());
        assert_eq!(particle_labels(3, &[]), vec![0, 1, 2]);
        assert_eq!(particle_labels(4, &[[3, 1, 2]]), vec![0, 1, 1, 1]);
        assert_eq!(particle_labels(4, &[[3, 2, 3]]), vec![0, 1, 2, 2]);
        assert_eq!(particle_labels(5, &[[0, 1, 2], [2, 3, 4]]), vec![0; 5]);
        assert!(welding(&[], &[]).is_empty());
    }

    /// Two square blocks meshed apart (a gap of 3 h, far beyond the alpha
    /// radius), then moved together to a gap of one spacing: the alpha-complex
    /// of the moved particles has triangles across the gap, and exactly
    /// those weld; the others leave the two blocks as two pieces, each as its
    /// own mesh. Unmoved, nothing welds. A free particle put into the gap is
    /// meshed with both blocks by the alpha shape and stays free.
    #[test]
    fn blocks_that_touch_stay_two() {
        let h = 0.25;
        let block = grid(6, 6, h);
        let place = |dx: f64| -> Vec<Point> {
            let mut x = block.clone();
            x.extend(block.iter().map(|p| [p[0] + 5.0 * h + dx, p[1]]));
            x
        };
        let r = 0.8 * h; // alpha 0.8 on h_min = h
        let apart = place(3.0 * h);
        let before = alpha_shape(&apart, r, Method::Delaunay).unwrap().triangles;
        let label = particle_labels(apart.len(), &before);
        assert_eq!(label.iter().max(), Some(&1), "two pieces before");
        assert!(welding(&before, &label).iter().all(|w| !w));

        let touching = place(h);
        let after = alpha_shape(&touching, r, Method::Delaunay).unwrap().triangles;
        assert!(after.len() > before.len(), "the alpha shape joins the blocks");
        let weld = welding(&after, &label);
        let n_block = block.len() as u32;
        for (t, w) in after.iter().zip(&weld) {
            let left = t.iter().filter(|&&p| p < n_block).count();
            assert_eq!(*w, left == 1 || left == 2, "{t:?}");
        }
        let kept: Vec<[u32; 3]> = after.iter().zip(&weld).filter(|(_, w)| !**w).map(|(t, _)| *t).collect();
        assert_eq!(kept, before, "what is kept is the two blocks' own meshes");

        // A free particle in the middle of the gap.
        let mut with_free = touching.clone();
        with_free.push([5.5 * h, 2.5 * h]);
        let mut label_free = label.clone();
        label_free.push(2);
        let tris = alpha_shape(&with_free, r, Method::Delaunay).unwrap().triangles;
        let free = with_free.len() as u32 - 1;
        assert!(tris.iter().any(|t| t.contains(&free)), "the alpha shape meshes it");
        for (t, w) in tris.iter().zip(welding(&tris, &label_free)) {
            if t.contains(&free) {
                assert!(w, "{t:?} holds the free particle and welds");
            }
        }
    }

    /// A U of particles (a square lattice of spacing h, arms 3 wide and 8
    /// high over a base 4 high, 3 columns missing between the arms: a slot 4
    /// h wide) meshed, then the right arm turned rigidly about the foot of
    /// its inner face until its top is 0.9 h from the left arm: the new
    /// alpha-complex has triangles across the slot. The far pairs are all
    /// between the two arms' inner faces; every triangle across the slot
    /// joins a far pair and is dropped, every dropped
    /// triangle is across the slot, and the triangles of the unmoved part
    /// are all kept. Unmoved, no pair is within reach; on the U's outline
    /// every particle has its two neighbours one step away.
    #[test]
    fn a_u_whose_arms_touch_is_not_welded() {
        let h = 1.0;
        let r = 0.8 * h;
        let mut x: Vec<Point> = Vec::new();
        for j in 0..12 {
            for i in 0..9 {
                let slot = j >= 4 && (3..6).contains(&i);
                if !slot {
                    x.push([i as f64 * h, j as f64 * h]);
                }
            }
        }
        let before = alpha_shape(&x, r, Method::Delaunay).unwrap().triangles;
        assert_eq!(connected_pieces(x.len(), &before).iter().max(), Some(&0), "one piece");
        assert!(far_boundary_pairs(&x, &before, 2.0 * r, FAR_STEPS).is_empty());
        let sin = 3.1 / 7.0;
        let cos = (1.0f64 - sin * sin).sqrt();
        let moved: Vec<Point> = x
            .iter()
            .map(|p| {
                if p[0] >= 6.0 * h && p[1] >= 4.0 * h {
                    let (dx, dy) = (p[0] - 6.0 * h, p[1] - 4.0 * h);
                    [6.0 * h + cos * dx - sin * dy, 4.0 * h + sin * dx + cos * dy]
                } else {
                    *p
                }
            })
            .collect();
        let pairs = far_boundary_pairs(&moved, &before, 2.0 * r, FAR_STEPS);
        assert!(pairs.len() >= 3, "{} pairs", pairs.len());
        for &[i, j] in &pairs {
            let (a, b) = (x[i as usize], x[j as usize]);
            let faces = [a[0], b[0]];
            assert!(faces.contains(&(2.0 * h)) && faces.contains(&(6.0 * h)), "{a:?} {b:?}");
            assert!(a[1] >= 4.0 * h && b[1] >= 4.0 * h, "{a:?} {b:?}");
        }
        let after = alpha_shape(&moved, r, Method::Delaunay).unwrap().triangles;
        let join = joins_far_pair(&after, &pairs);
        let canon = |t: &[u32; 3]| {
            let mut t = *t;
            t.sort_unstable();
            t
        };
        let across = |t: &[u32; 3]| {
            let left = t.iter().filter(|&&p| x[p as usize][0] <= 2.0 * h).count();
            let right = t.iter().filter(|&&p| x[p as usize][0] >= 6.0 * h).count();
            left > 0 && right > 0
        };
        let (mut n_across, mut n_dropped) = (0, 0);
        let mut kept: Vec<[u32; 3]> = Vec::new();
        for (t, &j) in after.iter().zip(&join) {
            if across(t) {
                n_across += 1;
                assert!(j, "{t:?} welds the arms and is kept");
            }
            if j {
                n_dropped += 1;
                assert!(across(t), "{t:?} dropped but not across the slot");
            } else {
                kept.push(canon(t));
            }
        }
        assert!(
            n_across >= 2 && n_dropped >= n_across,
            "{n_across} across, {n_dropped} dropped"
        );
        kept.sort_unstable();
        for t in &before {
            if t.iter().all(|&p| moved[p as usize] == x[p as usize]) {
                assert!(kept.binary_search(&canon(t)).is_ok(), "{t:?} of the unmoved part lost");
            }
        }
        let edges = boundary_edges(&before);
        let near = boundary_steps(x.len(), &edges, 1);
        for (i, nb) in near.iter().enumerate() {
            assert!(nb.is_empty() || nb.len() == 3, "particle {i}: {nb:?}");
        }
    }

    /// Boundary edges and steps on small cases: one triangle (its three edges,
    /// every particle within one step of the others), two triangles sharing
    /// an edge (the shared edge is not on the boundary; the far corners are
    /// two steps apart), and a particle on no edge.
    #[test]
    fn boundary_edges_and_steps() {
        assert_eq!(boundary_edges(&[[2, 0, 1]]), vec![[0, 1], [0, 2], [1, 2]]);
        let two = [[0, 1, 2], [1, 3, 2]];
        assert_eq!(boundary_edges(&two), vec![[0, 1], [0, 2], [1, 3], [2, 3]]);
        let s1 = boundary_steps(5, &boundary_edges(&two), 1);
        assert_eq!(s1[0], vec![0, 1, 2]);
        assert_eq!(s1[3], vec![1, 2, 3]);
        assert!(s1[4].is_empty());
        let s2 = boundary_steps(5, &boundary_edges(&two), 2);
        assert_eq!(s2[0], vec![0, 1, 2, 3]);
        assert!(joins_far_pair(&two, &[[0, 3]]) == vec![false, false]);
        assert!(joins_far_pair(&two, &[[1, 2]]) == vec![true, true]);
    }

    /// The invariant on random meshes: after removing the welding triangles
    /// of random labels, every connected piece of what is kept lies within
    /// one label (checked with the search).
    #[test]
    fn kept_pieces_lie_within_one_label() {
        let mut rng = Rng(7);
        for _ in 0..100 {
            let n = 3 + rng.below(200);
            let n_labels = 1 + rng.below(5) as u32;
            let label: Vec<u32> = (0..n).map(|_| rng.below(n_labels as usize) as u32).collect();
            let tris: Vec<[u32; 3]> = (0..rng.below(2 * n))
                .map(|_| [rng.below(n) as u32, rng.below(n) as u32, rng.below(n) as u32])
                .collect();
            let kept: Vec<[u32; 3]> = tris
                .iter()
                .zip(welding(&tris, &label))
                .filter(|(_, w)| !*w)
                .map(|(t, _)| *t)
                .collect();
            let piece = connected_pieces(n, &kept);
            for i in 0..n {
                for j in 0..n {
                    if piece[i] == piece[j] {
                        assert_eq!(label[i], label[j]);
                    }
                }
            }
        }
    }
}
