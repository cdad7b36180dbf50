//! The cut of a mesh by a rigid tool (docs/method.md §3): the triangles the
//! tool polygon occupies.
//!
//! A triangle is cut when
//!
//! 1. a convex vertex (a corner) of the tool lies strictly inside it
//!    ([`predicates::strictly_in_triangle`]), or
//! 2. its interior meets the interior of the tool **eroded** by a tolerance
//!    `delta` (every edge moved inwards by `delta`, [`erode`]).
//!
//! The erosion leaves the triangles whose vertices are inside the tool by
//! less than `delta` (the particles in penalty contact, docs/method.md §7);
//! without it every triangle at the contact surface would be cut and the
//! tool would eat its way through the body instead of pushing it. Test 1
//! keeps the corners sharp: no tool corner stays inside a triangle, however
//! small its depth. The tool is split into convex pieces ([`convex_pieces`]:
//! itself when convex, else an ear-clipping triangulation), each eroded on
//! its own (for a non-convex tool this also erodes the diagonals between
//! pieces, a band of width `2 delta` inside the tool); a triangle overlaps
//! the tool when it overlaps a piece, which
//! [`predicates::convex_interiors_overlap`] decides exactly for the given
//! (eroded) polygon.

use super::predicates::{self, orient2d};
use crate::Point;

/// Convex pieces whose union is the simple counter-clockwise polygon `poly`
/// and whose interiors are disjoint: `[poly]` when no vertex turns right,
/// else the ears of an ear-clipping triangulation (exact orientations; a
/// vertex is an ear when it turns left and no other vertex lies in or on
/// its triangle). Vertices where the boundary runs straight on are dropped
/// first (they change neither the polygon nor its interior). `None` if no
/// ear is found (not a simple counter-clockwise polygon).
pub fn convex_pieces(poly: &[Point]) -> Option<Vec<Vec<Point>>> {
    let n = poly.len();
    if n < 3 {
        return None;
    }
    let turn = |p: &[Point], i: usize| {
        let m = p.len();
        orient2d(p[(i + m - 1) % m], p[i], p[(i + 1) % m])
    };
    if (0..n).all(|i| turn(poly, i) >= 0.0) {
        return Some(vec![poly.to_vec()]);
    }
    let mut rest: Vec<Point> = poly.to_vec();
    let mut pieces = Vec::new();
    while rest.len() > 3 {
        if let Some(i) = (0..rest.len()).find(|&i| turn(&rest, i) == 0.0) {
            rest.remove(i);
            continue;
        }
        let m = rest.len();
        let ear = (0..m).find(|&i| {
            let (a, b, c) = (rest[(i + m - 1) % m], rest[i], rest[(i + 1) % m]);
            orient2d(a, b, c) > 0.0
                && rest.iter().all(|&v| {
                    v == a
                        || v == b
                        || v == c
                        || !(orient2d(a, b, v) >= 0.0 && orient2d(b, c, v) >= 0.0 && orient2d(c, a, v) >= 0.0)
                })
        })?;
        pieces.push(vec![rest[(ear + m - 1) % m], rest[ear], rest[(ear + 1) % m]]);
        rest.remove(ear);
    }
    if rest.len() == 3 && orient2d(rest[0], rest[1], rest[2]) > 0.0 {
        pieces.push(rest);
    }
    Some(pieces)
}

/// The tool as the cut sees it: its convex pieces eroded by `delta` and its
/// convex vertices ([`CutShape::new`]).
#[derive(Clone, Debug)]
pub struct CutShape {
    /// Convex pieces of the tool, each eroded by `delta` (empty ones dropped).
    pub eroded: Vec<Vec<Point>>,
    /// The tool's convex vertices (turning left), not moved.
    pub corners: Vec<Point>,
}

impl CutShape {
    /// The cut shape of the simple counter-clockwise polygon `poly` with the
    /// tolerance `delta >= 0`; `None` if `poly` cannot be split
    /// ([`convex_pieces`]).
    pub fn new(poly: &[Point], delta: f64) -> Option<CutShape> {
        let pieces = convex_pieces(poly)?;
        let m = poly.len();
        let corners = (0..m)
            .filter(|&i| orient2d(poly[(i + m - 1) % m], poly[i], poly[(i + 1) % m]) > 0.0)
            .map(|i| poly[i])
            .collect();
        let eroded = pieces
            .iter()
            .map(|p| erode(p, delta))
            .filter(|p| p.len() >= 3)
            .collect();
        Some(CutShape { eroded, corners })
    }
}

impl CutShape {
    /// The cut shape of paths (docs/method.md §3, the tip's path): each
    /// segment `p -> q` of each polyline a thin counter-clockwise rectangle
    /// `p - w n, q - w n, q + w n, p + w n` (`n` the unit normal left of
    /// `p -> q`, `w = half_width > 0`), no corners; segments of zero length
    /// are skipped. [`overlapping`] then flags the triangles whose interior
    /// comes within `w` of a path.
    pub fn of_paths(paths: &[Vec<Point>], half_width: f64) -> CutShape {
        let mut eroded = Vec::new();
        for path in paths {
            for s in path.windows(2) {
                let (p, q) = (s[0], s[1]);
                let l = (q[0] - p[0]).hypot(q[1] - p[1]);
                if l == 0.0 || !l.is_finite() {
                    continue;
                }
                let n = [-(q[1] - p[1]) / l * half_width, (q[0] - p[0]) / l * half_width];
                eroded.push(vec![
                    [p[0] - n[0], p[1] - n[1]],
                    [q[0] - n[0], q[1] - n[1]],
                    [q[0] + n[0], q[1] + n[1]],
                    [p[0] + n[0], p[1] + n[1]],
                ]);
            }
        }
        CutShape {
            eroded,
            corners: Vec::new(),
        }
    }
}

/// The convex counter-clockwise polygon `p` with every edge moved inwards
/// by `d >= 0`: `p` clipped by the half-planes `n_e . (y - a_e) <= -d`
/// (`n_e` the outward unit normal of edge `a_e -> b_e`), by
/// Sutherland-Hodgman in `f64`. Empty (fewer than 3 vertices) when `p` is
/// thinner than `2 d`. `d = 0` returns `p` itself.
pub fn erode(p: &[Point], d: f64) -> Vec<Point> {
    if d == 0.0 {
        return p.to_vec();
    }
    let mut out: Vec<Point> = p.to_vec();
    let n = p.len();
    for i in 0..n {
        let (a, b) = (p[i], p[(i + 1) % n]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        if len == 0.0 {
            continue;
        }
        // signed distance inside the moved edge line: > 0 keeps
        let side = |y: Point| ((b[0] - a[0]) * (y[1] - a[1]) - (b[1] - a[1]) * (y[0] - a[0])) / len - d;
        let inp = std::mem::take(&mut out);
        for k in 0..inp.len() {
            let (u, v) = (inp[k], inp[(k + 1) % inp.len()]);
            let (su, sv) = (side(u), side(v));
            if su >= 0.0 {
                out.push(u);
            }
            if (su >= 0.0) != (sv >= 0.0) {
                let w = su / (su - sv);
                out.push([u[0] + w * (v[0] - u[0]), u[1] + w * (v[1] - u[1])]);
            }
        }
        if out.len() < 3 {
            return Vec::new();
        }
    }
    out
}

/// For each triangle of `triangles` (rows into `x`), whether the tool cuts
/// it (the module doc): a corner strictly inside it, or its interior
/// meeting an eroded piece's. Bounding boxes come first (a box that touches
/// a piece's box only on its border cannot overlap it); the answers are the
/// exact ones of [`predicates::strictly_in_triangle`] and
/// [`predicates::convex_interiors_overlap`].
pub fn overlapping(x: &[Point], triangles: &[[u32; 3]], tool: &CutShape) -> Vec<bool> {
    let boxes: Vec<[f64; 4]> = tool.eroded.iter().map(|p| bbox(p)).collect();
    triangles
        .iter()
        .map(|t| {
            let tri = [x[t[0] as usize], x[t[1] as usize], x[t[2] as usize]];
            let b = bbox(&tri);
            tool.corners.iter().any(|&v| {
                b[0] < v[0]
                    && v[0] < b[2]
                    && b[1] < v[1]
                    && v[1] < b[3]
                    && predicates::strictly_in_triangle(tri[0], tri[1], tri[2], v)
            }) || tool.eroded.iter().zip(&boxes).any(|(p, pb)| {
                b[0] < pb[2]
                    && pb[0] < b[2]
                    && b[1] < pb[3]
                    && pb[1] < b[3]
                    && predicates::convex_interiors_overlap(&tri, p)
            })
        })
        .collect()
}

/// `[xmin, ymin, xmax, ymax]` of the points.
fn bbox(p: &[Point]) -> [f64; 4] {
    p.iter().fold(
        [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY],
        |b, q| [b[0].min(q[0]), b[1].min(q[1]), b[2].max(q[0]), b[3].max(q[1])],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;

    fn area(p: &[Point]) -> f64 {
        let n = p.len();
        (0..n)
            .map(|i| p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1])
            .sum::<f64>()
            / 2.0
    }

    /// Area of the intersection of a triangle with a convex polygon by
    /// Sutherland-Hodgman clipping: the brute-force oracle of the overlap
    /// (positive area = interiors meet), away from ties.
    fn clipped_area(tri: &[Point], convex: &[Point]) -> f64 {
        let mut out: Vec<Point> = tri.to_vec();
        let n = convex.len();
        for i in 0..n {
            let (a, b) = (convex[i], convex[(i + 1) % n]);
            let side = |p: Point| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
            let inp = std::mem::take(&mut out);
            for k in 0..inp.len() {
                let (p, q) = (inp[k], inp[(k + 1) % inp.len()]);
                let (sp, sq) = (side(p), side(q));
                if sp >= 0.0 {
                    out.push(p);
                }
                if (sp >= 0.0) != (sq >= 0.0) {
                    let w = sp / (sp - sq);
                    out.push([p[0] + w * (q[0] - p[0]), p[1] + w * (q[1] - p[1])]);
                }
            }
            if out.is_empty() {
                return 0.0;
            }
        }
        area(&out)
    }

    /// A sharp tool corner (11 deg wedge) poking into a triangle between
    /// two of its vertices overlaps it; the same corner pulled back onto the
    /// edge, onto a vertex, or just outside does not.
    #[test]
    fn sharp_corner_and_its_degenerate_positions() {
        let x: Vec<Point> = vec![[0.0, 0.0], [1.0, 0.0], [0.5, 1.0]];
        let tris = [[0u32, 1, 2]];
        // wedge pointing down, tip at (0.5, tip_y), half-angle 5.5 deg
        let wedge = |tip_y: f64| -> Vec<Point> {
            let w = 5.5f64.to_radians().tan() * 3.0;
            vec![[0.5, tip_y], [0.5 + w, tip_y + 3.0], [0.5 - w, tip_y + 3.0]]
        };
        let cut = |poly: &[Point]| overlapping(&x, &tris, &CutShape::new(poly, 0.0).unwrap())[0];
        // tip inside the triangle from above (through the apex region): overlap
        assert!(cut(&wedge(0.4)));
        // tip poking through the bottom edge from below: tool above -> wedge the other way
        let up = |tip_y: f64| -> Vec<Point> {
            let w = 5.5f64.to_radians().tan() * 3.0;
            vec![[0.5, tip_y], [0.5 - w, tip_y - 3.0], [0.5 + w, tip_y - 3.0]]
        };
        assert!(cut(&up(0.01)), "a tip 0.01 inside the bottom edge cuts");
        assert!(!cut(&up(0.0)), "a tip exactly on the edge touches only");
        assert!(!cut(&up(-1e-12)), "a tip just outside does not cut");
        // tip exactly on a vertex (0, 0), pointing up-right into the triangle along the edge 0 -> 1: touches only
        let along: Vec<Point> = vec![[0.0, 0.0], [-1.0, 0.0], [-1.0, -0.1]];
        assert!(!cut(&along), "a corner on a vertex, outside, touches only");
        // a corner on the vertex whose wedge opens into the triangle: overlap
        let into: Vec<Point> = vec![[0.0, 0.0], [1.0, 0.2], [0.9, 0.3]];
        assert!(cut(&into));
        // a tool whose edge lies on the triangle's edge (shared edge, outside): no overlap
        let below: Vec<Point> = vec![[0.0, 0.0], [-1.0, -1.0], [2.0, -1.0], [1.0, 0.0]];
        assert!(!cut(&below));
        // the same tool moved up by 1e-16: overlap
        let inside: Vec<Point> = below.iter().map(|p| [p[0], p[1] + 1e-16]).collect();
        assert!(cut(&inside));
        // the identical triangle as the tool: overlap; a degenerate triangle never overlaps
        assert!(cut(&x));
        let flat = [[0u32, 1, 1]];
        assert!(!overlapping(&x, &flat, &CutShape::new(&wedge(0.4), 0.0).unwrap())[0]);
    }

    /// A non-convex tool (an L) is split into ears that cover it; the overlap
    /// of random triangles with it agrees with the clipped-area oracle
    /// wherever that area is clearly zero or clearly positive.
    #[test]
    fn non_convex_tool_against_clipping() {
        let l: Vec<Point> = vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 0.5],
            [1.0, 0.5],
            [0.5, 0.5],
            [0.5, 2.0],
            [0.0, 2.0],
        ];
        let pieces = convex_pieces(&l).unwrap();
        assert!(pieces.len() >= 4);
        let total: f64 = pieces.iter().map(|p| area(p)).sum();
        assert!((total - area(&l)).abs() < 1e-12, "pieces cover the polygon: {total}");
        assert!(pieces.iter().all(|p| area(p) > 0.0));
        assert_eq!(convex_pieces(&pieces[0]).unwrap().len(), 1);
        let mut rng = Rng(14);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..4000 {
            let c = [1.0 + 1.5 * rng.s(), 1.0 + 1.5 * rng.s()];
            let mut p: Vec<Point> = (0..3).map(|_| [c[0] + 0.3 * rng.s(), c[1] + 0.3 * rng.s()]).collect();
            if area(&p) < 0.0 {
                p.swap(1, 2);
            }
            if area(&p) < 1e-6 {
                continue;
            }
            let oracle: f64 = pieces.iter().map(|q| clipped_area(&p, q)).sum();
            let got = overlapping(&p, &[[0, 1, 2]], &CutShape::new(&l, 0.0).unwrap())[0];
            if oracle > 1e-9 {
                assert!(got, "triangle {p:?} overlaps by {oracle}");
                hits += 1;
            } else if oracle == 0.0 {
                assert!(!got, "triangle {p:?} is outside");
                misses += 1;
            }
        }
        assert!(hits > 500 && misses > 500, "{hits} {misses}");
    }

    /// Erosion: a square of side 2 moved in by 0.25 is the square of side
    /// 1.5 (area 2.25); thinner than 2 d it is empty; d = 0 is the polygon.
    #[test]
    fn erosion_of_a_square() {
        let sq: Vec<Point> = vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        let e = erode(&sq, 0.25);
        assert!((area(&e) - 2.25).abs() < 1e-12, "{e:?}");
        assert!(e
            .iter()
            .all(|p| (0.25..=1.75).contains(&p[0]) && (0.25..=1.75).contains(&p[1])));
        assert!(erode(&sq, 1.0 + 1e-9).is_empty());
        assert_eq!(erode(&sq, 0.0), sq);
        // a wedge of half-angle 30 deg loses 2 d of its tip (d / sin 30)
        let w: Vec<Point> = vec![[0.0, 0.0], [3f64.sqrt(), 1.0], [3f64.sqrt(), -1.0]];
        let w: Vec<Point> = vec![w[0], w[2], w[1]];
        let e = erode(&w, 0.01);
        let tip = e.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
        assert!((tip - 0.02).abs() < 1e-12, "{tip}");
    }

    /// With the tolerance: the triangles of particles inside a flat tool by
    /// less than `delta` are kept, deeper ones are cut; a corner strictly
    /// inside a triangle cuts it at any depth.
    #[test]
    fn tolerance_keeps_penetrating_contact_but_not_corners() {
        // a row of triangles under a flat tool face y = 0 (tool above)
        let tool: Vec<Point> = vec![[-1.0, 0.0], [5.0, 0.0], [5.0, 2.0], [-1.0, 2.0]];
        let delta = 0.01;
        let shape = CutShape::new(&tool, delta).unwrap();
        for (g, cut) in [
            (0.0, false),
            (0.004, false),
            (0.0099, false),
            (0.0101, true),
            (0.2, true),
        ] {
            // particles at y = +g (inside the tool by g) on top, y = -1 below
            let x: Vec<Point> = vec![[0.0, -1.0], [1.0, -1.0], [2.0, -1.0], [0.5, g], [1.5, g]];
            let tris = [[0u32, 1, 3], [1, 4, 3], [1, 2, 4]];
            let over = overlapping(&x, &tris, &shape);
            assert_eq!(over, [cut; 3], "penetration {g}");
        }
        // a sharp corner 1e-9 inside a triangle: cut, even with delta
        let x: Vec<Point> = vec![[0.0, 0.0], [1.0, 0.0], [0.5, -1.0]];
        let wedge = |tip_y: f64| -> Vec<Point> { vec![[0.5, tip_y], [0.6, tip_y + 3.0], [0.4, tip_y + 3.0]] };
        let cut = |y: f64| overlapping(&x, &[[0, 2, 1]], &CutShape::new(&wedge(y), delta).unwrap())[0];
        assert!(cut(-1e-9));
        assert!(!cut(0.0), "on the edge");
        assert!(!cut(1e-9), "outside");
        // the tip on a vertex of the triangle is not strictly inside it, but the eroded
        // wedge (its tip 0.3 up: 0.01 / sin 1.9 deg) still crosses the triangle
        let on_vertex = overlapping(&x, &[[0, 2, 1]], &CutShape::new(&wedge(-1.0), delta).unwrap())[0];
        assert!(on_vertex, "the wedge's body still crosses the triangle");
    }

    /// Not a counter-clockwise simple polygon: no ear.
    #[test]
    fn clockwise_polygon_has_no_ear() {
        let cw: Vec<Point> = vec![[0.0, 0.0], [0.0, 1.0], [0.5, 0.5], [1.0, 1.0], [1.0, 0.0]];
        assert!(convex_pieces(&cw).is_none());
        assert!(convex_pieces(&[[0.0, 0.0], [1.0, 0.0]]).is_none());
    }

    /// A path's cut shape ([`CutShape::of_paths`]) flags a triangle exactly
    /// when the path meets its interior: against the oracle "an end of a
    /// segment strictly inside, or a segment crossing an edge properly"
    /// (general position: random triangles and polylines, the rectangles'
    /// half-width 1e-9 of the size), and a segment along an edge or
    /// touching a vertex only flags nothing beyond its half-width.
    #[test]
    fn path_cut_flags_the_triangles_a_path_crosses() {
        let mut rng = Rng(41);
        let crosses = |p: Point, q: Point, a: Point, b: Point| {
            let (d1, d2) = (orient2d(p, q, a), orient2d(p, q, b));
            let (d3, d4) = (orient2d(a, b, p), orient2d(a, b, q));
            d1 * d2 < 0.0 && d3 * d4 < 0.0
        };
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..3000 {
            let mut t: Vec<Point> = (0..3).map(|_| [rng.s(), rng.s()]).collect();
            if area(&t) < 0.0 {
                t.swap(1, 2);
            }
            if area(&t) < 1e-3 {
                continue;
            }
            let path: Vec<Point> = (0..3).map(|_| [1.5 * rng.s(), 1.5 * rng.s()]).collect();
            let oracle = path.windows(2).any(|s| {
                let inside = |v: Point| predicates::strictly_in_triangle(t[0], t[1], t[2], v);
                inside(s[0]) || inside(s[1]) || (0..3).any(|k| crosses(s[0], s[1], t[k], t[(k + 1) % 3]))
            });
            let got = overlapping(&t, &[[0, 1, 2]], &CutShape::of_paths(&[path], 1e-9))[0];
            assert_eq!(got, oracle, "triangle {t:?}");
            if got {
                hits += 1;
            } else {
                misses += 1;
            }
        }
        assert!(hits > 300 && misses > 300, "{hits} {misses}");
        // Along an edge, and ending on a vertex from outside: nothing at 1e-9;
        // through the middle: the triangle.
        let tri = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let along = CutShape::of_paths(&[vec![[-0.5, -1e-6], [1.5, -1e-6]]], 1e-9);
        assert!(!overlapping(&tri, &[[0, 1, 2]], &along)[0]);
        let to_vertex = CutShape::of_paths(&[vec![[-1.0, -1.0], [0.0, 0.0]]], 1e-9);
        assert!(!overlapping(&tri, &[[0, 1, 2]], &to_vertex)[0]);
        let through = CutShape::of_paths(&[vec![[-1.0, 0.2], [0.1, 0.2]]], 1e-9);
        assert!(overlapping(&tri, &[[0, 1, 2]], &through)[0]);
        // A zero-length segment has no rectangle.
        assert!(CutShape::of_paths(&[vec![[0.2, 0.2], [0.2, 0.2]]], 1e-9)
            .eroded
            .is_empty());
    }
}
