//! Boundary detection by the alpha-shape (paper Sec. 2, docs/method.md §2).
//!
//! `h_min` is the smallest distance between two distinct particles and
//! `r = alpha * h_min` (eq. 4), rounded once by the caller.
//!
//! # Reference semantics: [`Method::Pairs`] (eqs. 1–6)
//!
//! For a pair `(i, j)` with `h = x_i - x_j` (eq. 1) and `|h| <= 2r`:
//! `n = (-h_y, h_x) / |h|` (eq. 2), `d = sqrt(r^2 - |h|^2/4)` (eq. 3),
//! `m = (x_i + x_j)/2 + d n` (eq. 5). The pair is a boundary segment if every
//! other particle `k` has `|x_k - m| >= r` (eq. 6). Both orderings are tested
//! (both circles of radius `r` through the pair). This runs in floating point,
//! accelerated by a uniform grid of cell size `2r` (semantics unchanged: the grid
//! only skips pairs farther than `2r` apart and particles farther than `r` from
//! `m`). It is the test oracle.
//!
//! Orientation: the circle of ordering `(i, j)` has its centre to the right of
//! the directed segment `i -> j` (`n` is `j - i` turned clockwise), so when that
//! circle is empty the body lies on the left of `i -> j`: the segment is `[i, j]`.
//! When both circles are empty the pair is "singular" and is emitted once as
//! `[min, max]`.
//!
//! # Production: [`Method::Delaunay`] (CGAL `Alpha_shape_2`, GENERAL mode, `alpha_CGAL = r^2`)
//!
//! On the Delaunay triangulation, with exact predicates:
//! * a triangle is in the alpha complex iff its circumradius `R <= r`;
//! * an edge is a **regular** segment iff exactly one of its (at most two)
//!   adjacent triangles is in the complex; it is oriented as in that triangle
//!   (counter-clockwise), so the body is on its left;
//! * an edge with no adjacent triangle in the complex is a **singular** segment
//!   iff `|e| <= 2r` and no opposite vertex of its adjacent triangles lies
//!   strictly inside its diametral circle (a "Gabriel" edge); it is oriented
//!   `[min index, max index]` (there is no body on either side).
//!
//! Outside exact ties this equals the pair method edge for edge and orientation
//! for orientation (the empty circles through a Delaunay edge form a continuous
//! family between the circumcircles of its two triangles). At a tie the rule is
//! the limit from above: the result at `r` equals the pair method's at `r + eps`
//! for small enough `eps` (every condition above is right-continuous in `r`).
//! For example a particle missing from a unit square grid at `r = 1`: its four
//! neighbours are co-circular with `R = 1 = r`, so the hole is meshed over and
//! has no segments, while the exact pair method would also accept the
//! diagonals of the hole (chords no triangulation holds).
//!
//! Segments are returned sorted lexicographically; `edge_kind[s]` belongs to
//! `segments[s]`.

use std::collections::HashMap;

use rayon::prelude::*;

use crate::geometry::delaunay::{
    find_duplicate, triangulate, triangulate_unordered, validate_points, GeometryError, Triangulation, Unordered,
};
use crate::geometry::predicates::{circumradius_le, edge_le_2r, orient2d, strictly_in_diametral_circle};
use crate::geometry::{dist, NONE};
use crate::Point;

/// Which algorithm computes the segments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Delaunay + exact classification, O(N log N). Production.
    #[default]
    Delaunay,
    /// The paper's pair test in floating point (grid-accelerated). Oracle.
    Pairs,
}

/// How a segment bounds the complex.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum EdgeKind {
    /// Exactly one adjacent triangle in the complex (pairs method: exactly one
    /// empty circle).
    Regular,
    /// No adjacent triangle in the complex, Gabriel and `|e| <= 2r` (pairs
    /// method: both circles empty). Bounds no triangle.
    Singular,
}

/// Result of boundary detection.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AlphaShape {
    /// Boundary segments, body on the left (singular: `[min, max]`), sorted.
    pub segments: Vec<[u32; 2]>,
    /// The alpha complex: Delaunay triangles with `R <= r`, counter-clockwise,
    /// in the canonical order of [`Triangulation`]. Empty for [`Method::Pairs`].
    pub triangles: Vec<[u32; 3]>,
    /// Kind of each segment.
    pub edge_kind: Vec<EdgeKind>,
}

/// The centres of the two circles of radius `r` through `a` and `b`, the
/// first for the ordering `(a, b)`, the second for `(b, a)`; `None` when
/// `|h| > 2r` (no such circle). Paper eqs. (1)–(5):
/// `h = a - b`, `n = (-h_y, h_x) / |h|`, `d = sqrt(r^2 - |h|^2 / 4)`,
/// `m = (a + b) / 2 ± d n`.
pub fn circle_centres(a: Point, b: Point, r: f64) -> Option<[Point; 2]> {
    let h = [a[0] - b[0], a[1] - b[1]]; // eq. (1)
    let hn = (h[0] * h[0] + h[1] * h[1]).sqrt();
    if hn > 2.0 * r {
        return None;
    }
    let n = [-h[1] / hn, h[0] / hn]; // eq. (2)
    let d = (r * r - hn * hn / 4.0).max(0.0).sqrt(); // eq. (3)
    let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    Some([
        [mid[0] + d * n[0], mid[1] + d * n[1]],
        [mid[0] - d * n[0], mid[1] - d * n[1]],
    ]) // eq. (5)
}

/// `h_min`: the smallest distance between two distinct particles, as the
/// shortest Delaunay edge. Same validation as [`triangulate`].
pub fn h_min(points: &[Point]) -> Result<f64, GeometryError> {
    Ok(triangulate_unordered(points)?.shortest_edge())
}

fn check_radius(r: f64) -> Result<(), GeometryError> {
    if r.is_finite() && r > 0.0 {
        Ok(())
    } else {
        Err(GeometryError::InvalidRadius { r })
    }
}

/// Alpha-shape boundary of `points` at radius `r` (see module docs).
pub fn alpha_shape(points: &[Point], r: f64, method: Method) -> Result<AlphaShape, GeometryError> {
    check_radius(r)?;
    match method {
        Method::Delaunay => {
            let tri = triangulate(points)?;
            Ok(classify(&tri.triangles, &tri.neighbors, points, None, r))
        }
        Method::Pairs => alpha_shape_pairs(points, r),
    }
}

/// The Delaunay method on an existing triangulation of `points`
/// (e.g. to reuse it for `h_min`). `r` must be finite and > 0.
pub fn alpha_shape_of(tri: &Triangulation, points: &[Point], r: f64) -> Result<AlphaShape, GeometryError> {
    check_radius(r)?;
    Ok(classify(&tri.triangles, &tri.neighbors, points, None, r))
}

/// The Delaunay method on the [`Unordered`] triangulation of `points`
/// (`triangulate_unordered`): the same segments and kinds as
/// [`alpha_shape_of`] on the canonical triangulation (they depend only on the
/// set of triangles); `triangles`, the complex, in the unordered
/// triangulation's order (each counter-clockwise, any rotation), in input
/// indices. `r` must be finite and > 0.
pub fn alpha_shape_unordered(tri: &Unordered, r: f64) -> Result<AlphaShape, GeometryError> {
    check_radius(r)?;
    let (t, nbr, pos, idx) = tri.parts();
    Ok(classify(t, nbr, pos, Some(idx), r))
}

/// The alpha complex of the [`Unordered`] triangulation as flags: `inside[t]`
/// iff its triangle `t` has circumradius `R <= r` (exact), computed in
/// parallel. With [`Unordered::into_canonical_part`] this gives the complex
/// of [`alpha_shape_of`] on the canonical triangulation and its neighbours
/// (`topology::complex_neighbors`). `r` must be finite and > 0.
pub fn complex_flags(tri: &Unordered, r: f64) -> Result<Vec<bool>, GeometryError> {
    check_radius(r)?;
    let (t, _, pos, _) = tri.parts();
    Ok(inside_flags(t, pos, r))
}

/// `circumradius_le(r)` of every triangle, in parallel.
fn inside_flags(tri: &[[u32; 3]], points: &[Point], r: f64) -> Vec<bool> {
    let p = |i: u32| points[i as usize];
    tri.par_iter()
        .with_min_len(CHUNK)
        .map(|t| circumradius_le(p(t[0]), p(t[1]), p(t[2]), r))
        .collect()
}

/// Triangles per task of the parallel passes (results do not depend on it,
/// nor on the number of threads).
const CHUNK: usize = 1 << 14;

/// One pass over the triangles and one over their edges (each interior edge is
/// visited from its lower-numbered triangle), both in parallel; the segments
/// are then sorted, so the result does not depend on the number of threads.
/// `tri`/`nbr` index `points`; `rename[v]` is the input index of point `v`
/// (`None`: `v` itself), the numbering of the result (a singular segment is
/// `[min, max]` in it).
fn classify(tri: &[[u32; 3]], nbr: &[[u32; 3]], points: &[Point], rename: Option<&[u32]>, r: f64) -> AlphaShape {
    let p = |i: u32| points[i as usize];
    let name = |v: u32| rename.map_or(v, |m| m[v as usize]);
    let inside = &inside_flags(tri, points, r);
    let mut segs: Vec<([u32; 2], EdgeKind)> = (0..tri.len())
        .into_par_iter()
        .with_min_len(CHUNK)
        .flat_map_iter(|t| {
            let tr = tri[t];
            (0..3).filter_map(move |k| {
                let g = nbr[t][k];
                if g != NONE && (g as usize) < t {
                    return None; // visited from g
                }
                let (a, b) = (tr[k], tr[(k + 1) % 3]);
                let in_t = inside[t];
                let in_g = g != NONE && inside[g as usize];
                let (na, nb) = (name(a), name(b));
                if in_t && !in_g {
                    Some(([na, nb], EdgeKind::Regular))
                } else if in_g && !in_t {
                    Some(([nb, na], EdgeKind::Regular))
                } else if !in_t && !in_g {
                    // singular candidate
                    if !edge_le_2r(p(a), p(b), r) {
                        return None;
                    }
                    let opp_t = tr[(k + 2) % 3];
                    if strictly_in_diametral_circle(p(a), p(b), p(opp_t)) {
                        return None;
                    }
                    if g != NONE {
                        let gt = tri[g as usize];
                        let opp_g = gt
                            .iter()
                            .copied()
                            .find(|&v| v != a && v != b)
                            .expect("neighbour shares the edge");
                        if strictly_in_diametral_circle(p(a), p(b), p(opp_g)) {
                            return None;
                        }
                    }
                    Some(([na.min(nb), na.max(nb)], EdgeKind::Singular))
                } else {
                    None
                }
            })
        })
        .collect();
    segs.par_sort_unstable();
    let triangles = tri
        .iter()
        .zip(inside)
        .filter(|(_, &i)| i)
        .map(|(t, _)| t.map(name))
        .collect();
    AlphaShape {
        segments: segs.iter().map(|s| s.0).collect(),
        edge_kind: segs.iter().map(|s| s.1).collect(),
        triangles,
    }
}

/// Same validation as [`triangulate`], without building the triangulation.
fn validate_all(points: &[Point]) -> Result<(), GeometryError> {
    validate_points(points)?;
    if let Some(e) = find_duplicate(points) {
        return Err(e);
    }
    let (a, b) = (points[0], points[1]);
    if points.iter().all(|&c| orient2d(a, b, c) == 0.0) {
        return Err(GeometryError::AllCollinear { n: points.len() });
    }
    Ok(())
}

/// [`Method::Pairs`]: eqs. (1)–(6) in floating point (see module docs).
pub fn alpha_shape_pairs(points: &[Point], r: f64) -> Result<AlphaShape, GeometryError> {
    check_radius(r)?;
    validate_all(points)?;
    let (x0, y0) = points
        .iter()
        .fold((f64::INFINITY, f64::INFINITY), |(x, y), p| (x.min(p[0]), y.min(p[1])));
    // Cells of size >= 2r; at most 2^30 per axis, so that cell keys stay far
    // from i64 saturation and exact enough (a tiny r next to a huge extent,
    // e.g. 1e-300 against 1e12, made `floor(.) as i64` saturate and `cx + 1`
    // overflow). Larger cells only compare more pairs.
    let extent = points.iter().fold(0.0f64, |e, p| e.max(p[0] - x0).max(p[1] - y0));
    let cell = (2.0 * r).max(extent / (1u64 << 30) as f64);
    let key = |q: Point| (((q[0] - x0) / cell).floor() as i64, ((q[1] - y0) / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
    for (i, q) in points.iter().enumerate() {
        grid.entry(key(*q)).or_default().push(i as u32);
    }
    // eq. (6): no particle other than i, j strictly closer than r to m
    let empty = |m: Point, i: u32, j: u32| -> bool {
        let (cx, cy) = key(m);
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(list) = grid.get(&(cx + dx, cy + dy)) {
                    for &k in list {
                        if k == i || k == j {
                            continue;
                        }
                        let q = points[k as usize];
                        if dist(q, m) < r {
                            return false;
                        }
                    }
                }
            }
        }
        true
    };
    let mut segs: Vec<([u32; 2], EdgeKind)> = Vec::new();
    for (i, xi) in points.iter().enumerate() {
        let i = i as u32;
        let (cx, cy) = key(*xi);
        for dx in -1..=1 {
            for dy in -1..=1 {
                let Some(list) = grid.get(&(cx + dx, cy + dy)) else {
                    continue;
                };
                for &j in list {
                    if j <= i {
                        continue;
                    }
                    let xj = points[j as usize];
                    let Some([m_ij, m_ji]) = circle_centres(*xi, xj, r) else {
                        continue;
                    };
                    let e_ij = empty(m_ij, i, j);
                    let e_ji = empty(m_ji, i, j);
                    match (e_ij, e_ji) {
                        (true, true) => segs.push(([i, j], EdgeKind::Singular)),
                        (true, false) => segs.push(([i, j], EdgeKind::Regular)),
                        (false, true) => segs.push(([j, i], EdgeKind::Regular)),
                        (false, false) => {}
                    }
                }
            }
        }
    }
    segs.sort_unstable();
    Ok(AlphaShape {
        segments: segs.iter().map(|s| s.0).collect(),
        edge_kind: segs.iter().map(|s| s.1).collect(),
        triangles: Vec::new(),
    })
}

/// Boundary flag per particle: `true` if the particle is an end of a segment.
pub fn boundary_flags(n: usize, segments: &[[u32; 2]]) -> Vec<bool> {
    let mut f = vec![false; n];
    for s in segments {
        f[s[0] as usize] = true;
        f[s[1] as usize] = true;
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_triangle_tie_and_below() {
        // 3-4-5 right triangle, R = 2.5
        let pts = [[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]];
        let s = alpha_shape(&pts, 2.5, Method::Delaunay).unwrap();
        assert_eq!(s.triangles, vec![[0, 1, 2]]);
        assert_eq!(s.segments, vec![[0, 1], [1, 2], [2, 0]]);
        assert!(s.edge_kind.iter().all(|&k| k == EdgeKind::Regular));
        // just below: triangle out, legs (3, 4 <= 2r) are Gabriel -> singular,
        // hypotenuse 5 > 2r -> not a segment
        let s = alpha_shape(&pts, f64::from_bits(2.5f64.to_bits() - 1), Method::Delaunay).unwrap();
        assert!(s.triangles.is_empty());
        assert_eq!(s.segments, vec![[0, 1], [0, 2]]);
        assert!(s.edge_kind.iter().all(|&k| k == EdgeKind::Singular));
        let p = alpha_shape(&pts, 2.4, Method::Pairs).unwrap();
        assert_eq!(p.segments, vec![[0, 1], [0, 2]]);
        let p = alpha_shape(&pts, 2.6, Method::Pairs).unwrap();
        assert_eq!(p.segments, vec![[0, 1], [1, 2], [2, 0]]);
    }

    #[test]
    fn bad_radius() {
        let pts = [[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]];
        for r in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            for m in [Method::Delaunay, Method::Pairs] {
                assert!(matches!(
                    alpha_shape(&pts, r, m),
                    Err(GeometryError::InvalidRadius { .. })
                ));
            }
        }
    }

    #[test]
    fn boundary_flags_marks_ends() {
        assert_eq!(boundary_flags(4, &[[0, 2]]), vec![true, false, true, false]);
    }
}
