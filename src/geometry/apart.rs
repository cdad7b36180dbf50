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

use super::NONE;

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
