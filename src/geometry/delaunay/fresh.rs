//! The fresh build: spade's bulk load with exact predicates, arbitrary at
//! ties, converted to a [`MutTriangulation`] in spade's vertex numbering and
//! then made the unique perturbed-Delaunay triangulation by a Lawson pass
//! (only tie edges flip; see the module docs of [`crate::geometry::delaunay`]),
//! [`Unordered`]; [`triangulate`] writes its canonical form.

use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation as _};

use super::lawson::MutTriangulation;
use super::{find_duplicate, shortest_edge_of, validate_points, GeometryError, Triangulation};
use crate::geometry::NONE;
use crate::Point;

#[derive(Clone, Copy)]
struct Vtx {
    pos: Point2<f64>,
    idx: u32,
}

impl HasPosition for Vtx {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.pos
    }
}

/// Delaunay triangulation of `points` (exact predicates, ties broken by the
/// symbolic perturbation of [`super::perturbed_flip`], see the module docs of
/// [`crate::geometry::delaunay`]).
///
/// Errors: fewer than 3 points, a non-finite coordinate, a coordinate outside the
/// exact range, duplicate points (naming both indices), all points collinear.
pub fn triangulate(points: &[Point]) -> Result<Triangulation, GeometryError> {
    Ok(triangulate_counting(points)?.0)
}

/// [`triangulate`], also returning the number of tie-break flips made after
/// spade's construction (edges of co-circular quadrilaterals whose diagonal
/// spade chose differently from the perturbation rule).
pub fn triangulate_counting(points: &[Point]) -> Result<(Triangulation, usize), GeometryError> {
    let u = triangulate_unordered(points)?;
    let flips = u.flips;
    Ok((u.into_canonical(), flips))
}

/// The Delaunay triangulation of [`triangulate`] before its canonical form:
/// the same triangles (so the same edges, alpha shape and `h_min`), in
/// spade's vertex numbering and face order, which are local in space
/// (spade inserts the points by their distance from the centre and makes its
/// faces in that order), whatever the order of the input. What needs only the
/// set of triangles (the alpha-shape segments of a `pfem detect` whose
/// triangulation is not kept) works on it without the canonical form's
/// sort, and without the cache misses of the input order (a shuffled input
/// makes neighbouring triangles' input indices, and so their points, far apart
/// in memory).
#[derive(Debug, Clone)]
pub struct Unordered {
    /// Triangles and neighbours in spade's vertex numbering.
    work: MutTriangulation,
    /// `pos[v]`: the position of spade vertex `v`.
    pos: Vec<Point>,
    /// `idx[v]`: the input index of spade vertex `v`.
    idx: Vec<u32>,
    /// Tie-break flips made after spade's construction.
    flips: usize,
}

impl Unordered {
    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.work.tri.len()
    }

    /// True if there are no triangles (never, for a successful build).
    pub fn is_empty(&self) -> bool {
        self.work.tri.is_empty()
    }

    /// Tie-break flips made after spade's construction.
    pub fn tie_flips(&self) -> usize {
        self.flips
    }

    /// The parts in spade's numbering: counter-clockwise triangles (any
    /// rotation), `neighbors[t][k]` across `(triangles[t][k],
    /// triangles[t][(k+1) % 3])` or [`NONE`], the positions `pos[v]` of the
    /// vertices and their input indices `idx[v]`.
    #[allow(clippy::type_complexity)]
    pub fn parts(&self) -> (&[[u32; 3]], &[[u32; 3]], &[Point], &[u32]) {
        (&self.work.tri, &self.work.nbr, &self.pos, &self.idx)
    }

    /// Shortest edge length (as [`Triangulation::shortest_edge`], the same value).
    pub fn shortest_edge(&self) -> f64 {
        shortest_edge_of(&self.work.tri, &self.pos)
    }

    /// The canonical form, in input indices: exactly [`triangulate`]'s result.
    pub fn into_canonical(self) -> Triangulation {
        let Unordered { mut work, idx, .. } = self;
        for t in work.tri.iter_mut() {
            *t = t.map(|v| idx[v as usize]);
        }
        work.into_canonical(idx.len())
    }

    /// The canonical form of the part of the triangulation whose triangles
    /// `t` have `keep[t]` (in this triangulation's order; e.g. the alpha
    /// complex), in input indices, with the neighbours within the part
    /// ([`NONE`] across an edge to a dropped triangle): the triangles of the
    /// part in the order of [`triangulate`]'s (a subsequence of it: the
    /// canonical order is the lexicographic one), without the canonical form
    /// of the whole.
    pub fn into_canonical_part(self, keep: &[bool]) -> Triangulation {
        let Unordered { mut work, idx, .. } = self;
        assert_eq!(keep.len(), work.tri.len(), "one flag per triangle");
        for t in 0..keep.len() {
            if keep[t] {
                work.tri[t] = work.tri[t].map(|v| idx[v as usize]);
                work.nbr[t] = work.nbr[t].map(|g| if g != NONE && keep[g as usize] { g } else { NONE });
            } else {
                work.tri[t] = [NONE; 3];
            }
        }
        work.into_canonical(idx.len())
    }
}

/// [`triangulate`] without the canonical form ([`Unordered`]): spade's bulk
/// load, then the tie-break Lawson pass in spade's numbering
/// (`MutTriangulation::lawson_ties`: a parallel test of every edge, flips only
/// where the rule flips; the tie rule compares the input indices, so the flips
/// are those of the pass in input numbering). Same errors as [`triangulate`].
pub fn triangulate_unordered(points: &[Point]) -> Result<Unordered, GeometryError> {
    validate_points(points)?;
    let n = points.len();
    let verts: Vec<Vtx> = points
        .iter()
        .enumerate()
        .map(|(i, p)| Vtx {
            pos: Point2::new(p[0], p[1]),
            idx: i as u32,
        })
        .collect();
    // validate_points guarantees spade's coordinate checks pass
    let dt: DelaunayTriangulation<Vtx> = DelaunayTriangulation::bulk_load(verts).expect("coordinates validated");
    if dt.num_vertices() < n {
        drop(dt);
        return Err(find_duplicate(points).expect("spade merged coincident vertices"));
    }
    if dt.num_inner_faces() == 0 {
        return Err(GeometryError::AllCollinear { n });
    }
    let mut u = from_spade(&dt);
    drop(dt);
    u.flips = u.work.lawson_ties(&u.pos, Some(&u.idx));
    Ok(u)
}

/// Spade's DCEL -> [`Unordered`] (triangles in spade's face order and vertex
/// numbering, neighbours as positions in that order), O(N).
fn from_spade(dt: &DelaunayTriangulation<Vtx>) -> Unordered {
    let nv = dt.num_vertices();
    let mut pos: Vec<Point> = Vec::with_capacity(nv);
    let mut idx: Vec<u32> = Vec::with_capacity(nv);
    for v in dt.vertices() {
        debug_assert_eq!(v.fix().index(), pos.len());
        let d = v.data();
        pos.push([d.pos.x, d.pos.y]);
        idx.push(d.idx);
    }
    let nf = dt.num_inner_faces();
    // Spade's inner faces are 1..=nf (0 is the outer face); raw triangle j is
    // spade face j + 1 (checked, falling back to an explicit map).
    let mut tri: Vec<[u32; 3]> = Vec::with_capacity(nf);
    let mut nbr: Vec<[u32; 3]> = Vec::with_capacity(nf);
    let mut dense = true;
    let mut face_pos: Vec<u32> = Vec::new();
    for f in dt.inner_faces() {
        let fi = f.fix().index();
        if dense && fi != tri.len() + 1 {
            dense = false;
            face_pos = vec![NONE; dt.num_all_faces()];
            for j in 0..tri.len() {
                face_pos[j + 1] = j as u32;
            }
        }
        if !dense {
            face_pos[fi] = tri.len() as u32;
        }
        let e = f.adjacent_edges();
        tri.push(e.map(|h| h.from().fix().index() as u32));
        nbr.push(e.map(|h| {
            let g = h.rev().face();
            if g.is_outer() {
                NONE
            } else {
                g.fix().index() as u32
            }
        }));
    }
    for x in nbr.iter_mut() {
        for g in x.iter_mut() {
            if *g != NONE {
                *g = if dense { *g - 1 } else { face_pos[*g as usize] };
            }
        }
    }
    Unordered {
        work: MutTriangulation { tri, nbr },
        pos,
        idx,
        flips: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::super::lawson::oracle::{brute_delaunay, circle25, triangulations, work_of};
    use super::*;
    use crate::testing::Rng;

    #[test]
    fn square_two_triangles() {
        let pts = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let t = triangulate(&pts).unwrap();
        assert_eq!(t.len(), 2);
        t.check(&pts).unwrap();
        for tri in &t.triangles {
            assert!(tri[0] < tri[1] && tri[0] < tri[2]);
        }
        assert!(t.triangles.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(t.shortest_edge(&pts), 1.0);
    }

    #[test]
    fn errors() {
        assert_eq!(
            triangulate(&[[0.0, 0.0], [1.0, 0.0]]),
            Err(GeometryError::TooFewPoints { n: 2 })
        );
        assert!(matches!(
            triangulate(&[[0.0, 0.0], [1.0, f64::NAN], [0.0, 1.0]]),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            triangulate(&[[0.0, 0.0], [1.0, 0.0], [f64::NEG_INFINITY, 1.0]]),
            Err(GeometryError::NonFinite { index: 2, .. })
        ));
        assert!(matches!(
            triangulate(&[[0.0, 0.0], [1e61, 0.0], [0.0, 1.0]]),
            Err(GeometryError::OutOfRange { index: 1, .. })
        ));
        assert!(matches!(
            triangulate(&[[0.0, 0.0], [1.0, 1e-50], [0.0, 1.0]]),
            Err(GeometryError::OutOfRange { index: 1, .. })
        ));
        assert_eq!(
            triangulate(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 2.0], [1.0, 0.0]]),
            Err(GeometryError::Duplicate {
                first: 1,
                second: 4,
                x: 1.0,
                y: 0.0
            })
        );
        assert!(matches!(
            triangulate(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-0.0, 0.0]]),
            Err(GeometryError::Duplicate {
                first: 0,
                second: 3,
                ..
            })
        ));
        assert_eq!(
            triangulate(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]),
            Err(GeometryError::AllCollinear { n: 4 })
        );
        let msg = GeometryError::Duplicate {
            first: 1,
            second: 4,
            x: 1.0,
            y: 0.0,
        }
        .to_string();
        assert!(msg.contains('1') && msg.contains('4'));
    }

    #[test]
    fn perturbed_rule_matches_sign_argument_on_a_square() {
        // unit square, ccw corners labelled so that each corner in turn holds
        // the smallest index: the diagonal avoids the smallest index
        let sq: [Point; 4] = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        for rot in 0..4usize {
            // label[i] = index of corner i
            let label: Vec<u32> = (0..4).map(|i| ((i + 4 - rot) % 4) as u32).collect();
            let mut p = [[0.0; 2]; 4];
            for i in 0..4 {
                p[label[i] as usize] = sq[i];
            }
            let tri = triangulate(&p).unwrap();
            // index 0 sits at corner `rot`; the diagonal joins the two corners
            // adjacent to it, so 0 has exactly one triangle
            let with0 = tri.triangles.iter().filter(|t| t.contains(&0)).count();
            assert_eq!(with0, 1, "rotation {rot}: {:?}", tri.triangles);
            assert_eq!(tri.triangles, brute_delaunay(&p));
        }
    }

    #[test]
    fn cocircular_polygons_lawson_reaches_the_brute_force_from_every_start() {
        let c = circle25();
        let mut rng = Rng(7);
        // subsets of the 12 co-circular points (ccw), random labels
        for (size, trials) in [(4usize, 6usize), (5, 6), (6, 8), (7, 4), (8, 2)] {
            for _ in 0..trials {
                // choose `size` of the 12 positions, keep ccw order
                let mut pos: Vec<usize> = (0..12).collect();
                rng.shuffle(&mut pos);
                let mut chosen: Vec<usize> = pos[..size].to_vec();
                chosen.sort();
                // random labels
                let mut lab: Vec<u32> = (0..size as u32).collect();
                rng.shuffle(&mut lab);
                let mut p = vec![[0.0; 2]; size];
                for (i, &q) in chosen.iter().enumerate() {
                    p[lab[i] as usize] = c[q];
                }
                let poly: Vec<u32> = lab.clone(); // ccw order of labels
                let want = brute_delaunay(&p);
                assert_eq!(want.len(), size - 2, "brute force is a triangulation");
                for start in triangulations(&poly) {
                    let mut w = work_of(&start);
                    w.lawson(&p);
                    let got = w.into_canonical(size);
                    assert_eq!(got.triangles, want, "size {size}, labels {lab:?}");
                    got.check(&p).unwrap();
                }
                assert_eq!(triangulate(&p).unwrap().triangles, want);
            }
        }
    }

    /// Shuffled and spatially sorted input give the same triangles (as
    /// position triples): without co-circular quadruples the Delaunay
    /// triangulation does not depend on the order (spade sorts the points
    /// itself, by distance from their median, before its sweep).
    #[test]
    fn shuffled_and_sorted_input_give_the_same_triangles() {
        let mut rng = Rng(21);
        let sorted = crate::testing::jitter(&crate::testing::grid(40, 30, 1.0), 0.2, &mut rng);
        let mut perm: Vec<usize> = (0..sorted.len()).collect();
        rng.shuffle(&mut perm);
        let shuffled: Vec<Point> = perm.iter().map(|&i| sorted[i]).collect();
        let a = triangulate(&sorted).unwrap();
        let b = triangulate(&shuffled).unwrap();
        // b's vertex k is a's vertex perm[k]: rename, rotate to the smallest, sort
        let mut renamed: Vec<[u32; 3]> = b
            .triangles
            .iter()
            .map(|t| {
                let u = t.map(|k| perm[k as usize] as u32);
                let m = (0..3).min_by_key(|&m| u[m]).unwrap();
                [u[m], u[(m + 1) % 3], u[(m + 2) % 3]]
            })
            .collect();
        renamed.sort_unstable();
        assert_eq!(renamed, a.triangles);
        b.check(&shuffled).unwrap();
    }

    /// The exact unit grid `nx x ny` with its points in a random order
    /// (seeded): the point of cell `(i, j)` gets the index `lab[j nx + i]` of a
    /// shuffled labelling.
    fn shuffled_grid(nx: usize, ny: usize, seed: u64) -> Vec<Point> {
        let mut lab: Vec<usize> = (0..nx * ny).collect();
        Rng(seed).shuffle(&mut lab);
        let mut p = vec![[0.0; 2]; nx * ny];
        for (k, q) in crate::testing::grid(nx, ny, 1.0).into_iter().enumerate() {
            p[lab[k]] = q;
        }
        p
    }

    /// The tie-break pass of the fresh build (a parallel test of every edge,
    /// then flips from the edges it found, in spade's numbering with the
    /// input indices as ranks) makes exactly the flips of the full sweep in
    /// input numbering, and reaches the same triangulation, on shuffled exact
    /// grids (every cell a tie, about half of spade's diagonals flipped).
    #[test]
    fn tie_pass_makes_the_flips_of_the_full_sweep() {
        for (nx, ny, seed) in [(30usize, 20usize, 5u64), (17, 23, 6), (6, 5, 7)] {
            let n = nx * ny;
            let p = shuffled_grid(nx, ny, seed);
            let verts: Vec<Vtx> = p
                .iter()
                .enumerate()
                .map(|(i, q)| Vtx {
                    pos: Point2::new(q[0], q[1]),
                    idx: i as u32,
                })
                .collect();
            let dt: DelaunayTriangulation<Vtx> = DelaunayTriangulation::bulk_load(verts).unwrap();
            let u = from_spade(&dt);
            let mut sweep = u.work.clone();
            for t in sweep.tri.iter_mut() {
                *t = t.map(|v| u.idx[v as usize]);
            }
            let f_sweep = sweep.lawson(&p);
            let mut ties = u.clone();
            let f_ties = ties.work.lawson_ties(&ties.pos, Some(&ties.idx));
            assert_eq!(f_ties, f_sweep, "{nx}x{ny}");
            assert!(f_sweep > 0, "{nx}x{ny}: spade's diagonals are not all the rule's");
            let t = ties.into_canonical();
            assert_eq!(t, sweep.into_canonical(n), "{nx}x{ny}");
            assert_eq!(t, triangulate(&p).unwrap());
            if n <= 30 {
                assert_eq!(t.triangles, brute_delaunay(&p));
            }
        }
    }

    #[test]
    fn fresh_grid_is_the_brute_force_perturbed_delaunay() {
        // 4x4 grid and a 3x5 grid with a scattered labelling
        for (nx, ny, seed) in [(4usize, 4usize, 1u64), (3, 5, 2), (5, 3, 3)] {
            let p = shuffled_grid(nx, ny, seed);
            let t = triangulate(&p).unwrap();
            assert_eq!(t.triangles, brute_delaunay(&p), "{nx}x{ny}");
            t.check(&p).unwrap();
        }
    }
}
