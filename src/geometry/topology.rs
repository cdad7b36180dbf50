//! Topology of the mesh that the mesh stage (docs/method.md §3, in the pipeline)
//! writes: the alpha complex as a finite element mesh, its quality figures,
//! connected pieces, free particles and dangling segments.
//!
//! * **Pieces** are connected through shared **edges** (two triangles touching at
//!   a single vertex are different pieces: such a hinge is a mechanism, so each
//!   side needs its own support). Labels are deterministic: piece 0 contains
//!   triangle 0, piece `k` contains the smallest triangle index not in pieces
//!   `0..k`.
//! * **Free** particles belong to no triangle.
//! * **Dangling** segments are detected segments that are not an edge of any
//!   triangle (the singular segments of the alpha shape).
//! * **Slivers** are triangles whose smallest angle is below
//!   [`SLIVER_ANGLE_DEG`] = 5 degrees.
//!
//! Edge adjacency is built in O(T) by bucketing directed edges by their origin
//! vertex (no hashing, no comparison sort).

use rayon::prelude::*;

use crate::geometry::predicates::{circumradius_le, orient2d};
use crate::Point;

/// Marks "no triangle across this edge" in [`edge_neighbors`] (and a triangle
/// not yet given a piece): the geometry's one sentinel.
pub use crate::geometry::NONE;

/// Triangles with a smallest angle below this (degrees) are counted as slivers.
pub const SLIVER_ANGLE_DEG: f64 = 5.0;

/// Quality and topology of a mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshReport {
    /// Number of triangles.
    pub n_triangles: usize,
    /// Smallest / largest triangle area (0 if there are no triangles).
    pub min_area: f64,
    pub max_area: f64,
    /// Sum of the triangle areas.
    pub total_area: f64,
    /// Smallest interior angle over all triangles, degrees (0 if none).
    pub min_angle_deg: f64,
    /// Triangles with smallest angle `< SLIVER_ANGLE_DEG`.
    pub n_slivers: usize,
    /// Connected piece of each triangle (through shared edges).
    pub piece: Vec<u32>,
    /// Number of pieces.
    pub n_pieces: usize,
    /// Particles in no triangle, ascending.
    pub free: Vec<u32>,
    /// Segments that are not an edge of any triangle, in the given order.
    pub dangling: Vec<[u32; 2]>,
}

/// Directed-edge index: for each vertex, the directed edges `(v, w)` leaving it,
/// as `(w, 3 * triangle + k)`. CSR layout.
struct EdgeIndex {
    start: Vec<u32>,
    entries: Vec<(u32, u32)>,
}

impl EdgeIndex {
    fn new(n: usize, triangles: &[[u32; 3]]) -> Self {
        let mut start = vec![0u32; n + 1];
        for t in triangles {
            for &v in t {
                start[v as usize + 1] += 1;
            }
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut entries = vec![(0u32, 0u32); start[n] as usize];
        for (ti, t) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let s = &mut fill[a as usize];
                entries[*s as usize] = (b, (3 * ti + k) as u32);
                *s += 1;
            }
        }
        EdgeIndex { start, entries }
    }

    /// Directed edges `a -> b` as `3 * triangle + k`.
    fn find(&self, a: u32, b: u32) -> impl Iterator<Item = u32> + '_ {
        let (s, e) = (self.start[a as usize] as usize, self.start[a as usize + 1] as usize);
        self.entries[s..e].iter().filter(move |x| x.0 == b).map(|x| x.1)
    }
}

/// For each triangle and edge `k` (from `t[k]` to `t[(k+1)%3]`), the triangle that
/// holds the reversed edge, or [`NONE`]. For a consistently oriented manifold
/// mesh (as the alpha complex is) this is the edge neighbour. O(T).
pub fn edge_neighbors(n_points: usize, triangles: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let idx = EdgeIndex::new(n_points, triangles);
    triangles
        .iter()
        .map(|t| {
            let mut nb = [NONE; 3];
            for k in 0..3 {
                if let Some(h) = idx.find(t[(k + 1) % 3], t[k]).next() {
                    nb[k] = h / 3;
                }
            }
            nb
        })
        .collect()
}

/// Triangle quality figures, pieces, free particles and dangling segments.
/// O(N + T + S). Indices must be `< points.len()` (panics otherwise; see
/// [`check_mesh_invariants`] for a non-panicking check).
pub fn mesh_report(points: &[Point], triangles: &[[u32; 3]], segments: &[[u32; 2]]) -> MeshReport {
    let n = points.len();
    let idx = EdgeIndex::new(n, triangles);
    let q = quality(points, triangles);
    // pieces: flood fill through shared edges, seeds in ascending order
    let (piece, n_pieces) = flood_pieces(triangles.len(), |t, out| {
        let tr = triangles[t as usize];
        for k in 0..3 {
            let (a, b) = (tr[k], tr[(k + 1) % 3]);
            // neighbours across this edge, either orientation
            out.extend(idx.find(b, a).chain(idx.find(a, b)).map(|h| h / 3));
        }
    });
    // free particles
    let free = (0..n as u32)
        .filter(|&v| idx.start[v as usize] == idx.start[v as usize + 1])
        .collect();
    let dangling = segments
        .iter()
        .copied()
        .filter(|s| idx.find(s[0], s[1]).next().is_none() && idx.find(s[1], s[0]).next().is_none())
        .collect();
    q.report(piece, n_pieces, free, dangling)
}

/// [`mesh_report`] of a part of a triangulation (the alpha complex of a
/// Delaunay triangulation), given `neighbors[t][k]`: the triangle of the list
/// across edge `k` of `t`, or [`NONE`] ([`complex_neighbors`]). The same report
/// as [`mesh_report`] (in a triangulation an edge has at most the two
/// triangles that are neighbours across it, so the pieces are the same; free
/// particles and dangling segments do not depend on the adjacency), without
/// the directed-edge index: at 1e6 particles in a random order the index's
/// lookups, one cache miss each, were most of the mesh stage.
pub fn mesh_report_with_neighbors(
    points: &[Point],
    triangles: &[[u32; 3]],
    neighbors: &[[u32; 3]],
    segments: &[[u32; 2]],
) -> MeshReport {
    let figures = triangle_figures(points, triangles);
    mesh_report_with_figures(points, triangles, neighbors, &figures, segments)
}

/// [`mesh_report_with_neighbors`] with the triangles' figures already
/// computed ([`triangle_figures`]; the mesh stage stores the areas too).
pub fn mesh_report_with_figures(
    points: &[Point],
    triangles: &[[u32; 3]],
    neighbors: &[[u32; 3]],
    figures: &[(f64, f64)],
    segments: &[[u32; 2]],
) -> MeshReport {
    assert_eq!(neighbors.len(), triangles.len(), "one neighbour triple per triangle");
    assert_eq!(figures.len(), triangles.len(), "one figure pair per triangle");
    let n = points.len();
    let q = quality_of(figures);
    let (piece, n_pieces) = flood_pieces(triangles.len(), |t, out| {
        out.extend(neighbors[t as usize].iter().copied().filter(|&g| g != NONE));
    });
    let mut used = vec![false; n];
    for t in triangles {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let free = (0..n as u32).filter(|&v| !used[v as usize]).collect();
    // dangling: segments that are no triangle's edge, either orientation
    let key = |a: u32, b: u32| (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
    let mut on_seg = vec![false; n];
    let mut seg_keys: Vec<u64> = Vec::with_capacity(segments.len());
    for s in segments {
        on_seg[s[0] as usize] = true;
        on_seg[s[1] as usize] = true;
        seg_keys.push(key(s[0], s[1]));
    }
    seg_keys.sort_unstable();
    seg_keys.dedup();
    let mut is_edge = vec![false; seg_keys.len()];
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if on_seg[a as usize] && on_seg[b as usize] {
                if let Ok(i) = seg_keys.binary_search(&key(a, b)) {
                    is_edge[i] = true;
                }
            }
        }
    }
    let dangling = segments
        .iter()
        .copied()
        .filter(|s| {
            !is_edge[seg_keys
                .binary_search(&key(s[0], s[1]))
                .expect("every segment has a key")]
        })
        .collect();
    q.report(piece, n_pieces, free, dangling)
}

/// For the triangles `part` of the triangulation `tri` (a subsequence of
/// `tri.triangles`, in its order, as [`crate::geometry::alpha_shape::AlphaShape::triangles`]
/// is), the neighbour of each across each edge within `part` (or [`NONE`]).
/// O(T): one merge of the two sorted lists.
pub fn complex_neighbors(tri: &crate::geometry::delaunay::Triangulation, part: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let mut pos = vec![NONE; tri.triangles.len()];
    let mut j = 0usize;
    for (t, x) in tri.triangles.iter().enumerate() {
        if j < part.len() && part[j] == *x {
            pos[t] = j as u32;
            j += 1;
        }
    }
    assert_eq!(j, part.len(), "part is not a subsequence of the triangulation");
    let mut out = Vec::with_capacity(part.len());
    for (t, &p) in pos.iter().enumerate() {
        if p != NONE {
            out.push(tri.neighbors[t].map(|g| if g == NONE { NONE } else { pos[g as usize] }));
        }
    }
    out
}

/// Connected pieces by flood fill, seeds in ascending triangle order (piece
/// `k` holds the smallest triangle not in pieces `0..k`); `adjacent(t, out)`
/// pushes the triangles adjacent to `t`.
fn flood_pieces(m: usize, mut adjacent: impl FnMut(u32, &mut Vec<u32>)) -> (Vec<u32>, u32) {
    let mut piece = vec![NONE; m];
    let mut n_pieces = 0u32;
    let mut stack: Vec<u32> = Vec::new();
    let mut adj: Vec<u32> = Vec::new();
    for seed in 0..m {
        if piece[seed] != NONE {
            continue;
        }
        piece[seed] = n_pieces;
        stack.push(seed as u32);
        while let Some(t) = stack.pop() {
            adj.clear();
            adjacent(t, &mut adj);
            for &g in &adj {
                if piece[g as usize] == NONE {
                    piece[g as usize] = n_pieces;
                    stack.push(g);
                }
            }
        }
        n_pieces += 1;
    }
    (piece, n_pieces)
}

/// The quality figures of [`MeshReport`].
struct Quality {
    n_triangles: usize,
    min_area: f64,
    max_area: f64,
    total_area: f64,
    min_angle_deg: f64,
    n_slivers: usize,
}

impl Quality {
    fn report(self, piece: Vec<u32>, n_pieces: u32, free: Vec<u32>, dangling: Vec<[u32; 2]>) -> MeshReport {
        MeshReport {
            n_triangles: self.n_triangles,
            min_area: self.min_area,
            max_area: self.max_area,
            total_area: self.total_area,
            min_angle_deg: self.min_angle_deg,
            n_slivers: self.n_slivers,
            piece,
            n_pieces: n_pieces as usize,
            free,
            dangling,
        }
    }
}

fn quality(points: &[Point], triangles: &[[u32; 3]]) -> Quality {
    quality_of(&triangle_figures(points, triangles))
}

/// `(area, smallest angle in degrees)` of every triangle
/// ([`area_and_min_angle`]), computed in parallel: the same values in the same
/// order with any number of threads.
pub fn triangle_figures(points: &[Point], triangles: &[[u32; 3]]) -> Vec<(f64, f64)> {
    triangles
        .par_iter()
        .with_min_len(1 << 14)
        .map(|t| area_and_min_angle(points[t[0] as usize], points[t[1] as usize], points[t[2] as usize]))
        .collect()
}

/// The quality figures from the triangles' figures, folded in the triangles'
/// order (so the total area is the same sum whatever computed the figures).
fn quality_of(figures: &[(f64, f64)]) -> Quality {
    let mut min_area = f64::INFINITY;
    let mut max_area: f64 = 0.0;
    let mut total_area = 0.0;
    let mut min_angle = f64::INFINITY;
    let mut n_slivers = 0;
    for &(area, ang) in figures {
        min_area = min_area.min(area);
        max_area = max_area.max(area);
        total_area += area;
        min_angle = min_angle.min(ang);
        if ang < SLIVER_ANGLE_DEG {
            n_slivers += 1;
        }
    }
    if figures.is_empty() {
        min_area = 0.0;
        min_angle = 0.0;
    }
    Quality {
        n_triangles: figures.len(),
        min_area,
        max_area,
        total_area,
        min_angle_deg: min_angle,
        n_slivers,
    }
}

/// Area `|(b-a) x (c-a)| / 2` and the smallest interior angle in degrees (the
/// angle opposite the shortest edge, `atan2(|cross|, dot)` at its vertex).
pub fn area_and_min_angle(a: Point, b: Point, c: Point) -> (f64, f64) {
    let cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    let l2 = |p: Point, q: Point| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
    let (lab, lbc, lca) = (l2(a, b), l2(b, c), l2(c, a));
    // vertex opposite the shortest edge
    let (v, p, q) = if lab <= lbc && lab <= lca {
        (c, a, b)
    } else if lbc <= lca {
        (a, b, c)
    } else {
        (b, c, a)
    };
    let u = [p[0] - v[0], p[1] - v[1]];
    let w = [q[0] - v[0], q[1] - v[1]];
    let dot = u[0] * w[0] + u[1] * w[1];
    let ang = cross.abs().atan2(dot).to_degrees();
    (cross.abs() * 0.5, ang)
}

/// The piece of each particle (`None` for free particles). A particle shared
/// by several pieces (at a hinge vertex) gets the smallest label.
pub fn piece_of_particles(n: usize, triangles: &[[u32; 3]], piece: &[u32]) -> Vec<Option<u32>> {
    let mut out: Vec<Option<u32>> = vec![None; n];
    for (t, tr) in triangles.iter().enumerate() {
        for &v in tr {
            let o = &mut out[v as usize];
            *o = Some(o.map_or(piece[t], |p| p.min(piece[t])));
        }
    }
    out
}

/// Sanity check of a mesh against the alpha-shape rule: indices in range,
/// every triangle counter-clockwise (exact) with circumradius `<= r` (exact),
/// no directed edge used twice (consistent orientation, manifold), and every
/// edge with exactly one triangle is a segment with the same orientation
/// (`mesh boundary ⊆ segments`). Returns every violation found (empty = valid).
pub fn check_mesh_invariants(points: &[Point], triangles: &[[u32; 3]], segments: &[[u32; 2]], r: f64) -> Vec<String> {
    let n = points.len();
    let mut bad = Vec::new();
    for (t, tr) in triangles.iter().enumerate() {
        if tr.iter().any(|&v| v as usize >= n) {
            bad.push(format!("triangle {t} {tr:?} has an index out of range (n = {n})"));
        }
    }
    for (s, sg) in segments.iter().enumerate() {
        if sg.iter().any(|&v| v as usize >= n) {
            bad.push(format!("segment {s} {sg:?} has an index out of range (n = {n})"));
        }
    }
    if !bad.is_empty() {
        return bad;
    }
    let idx = EdgeIndex::new(n, triangles);
    let seg_idx = EdgeIndex::new(
        n,
        &segments.iter().map(|s| [s[0], s[1], s[0]]).collect::<Vec<_>>(), // edge k=0 is (s0,s1)
    );
    for (t, tr) in triangles.iter().enumerate() {
        let [a, b, c] = tr.map(|i| points[i as usize]);
        if orient2d(a, b, c) <= 0.0 {
            bad.push(format!("triangle {t} {tr:?} is not counter-clockwise"));
        }
        if !circumradius_le(a, b, c, r) {
            bad.push(format!("triangle {t} {tr:?} has circumradius > r = {r}"));
        }
        for k in 0..3 {
            let (u, v) = (tr[k], tr[(k + 1) % 3]);
            if idx.find(u, v).count() > 1 {
                bad.push(format!(
                    "directed edge ({u}, {v}) of triangle {t} is used by more than one triangle"
                ));
            }
            if idx.find(v, u).next().is_none() {
                // boundary edge of the mesh: must be a segment u -> v
                if !seg_idx.find(u, v).any(|h| h % 3 == 0) {
                    bad.push(format!(
                        "mesh boundary edge ({u}, {v}) of triangle {t} is not a segment"
                    ));
                }
            }
        }
    }
    bad
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_pieces_touching_at_a_vertex() {
        // two triangles sharing only vertex 2, plus a free particle 5
        let pts = [[0.0, 0.0], [1.0, 0.0], [0.5, 1.0], [0.0, 2.0], [1.0, 2.0], [5.0, 5.0]];
        let tris = [[0, 1, 2], [2, 4, 3]];
        let segs = [[0, 1], [1, 2], [2, 0], [2, 4], [4, 3], [3, 2], [1, 5]];
        let rep = mesh_report(&pts, &tris, &segs);
        assert_eq!(rep.n_pieces, 2);
        assert_eq!(rep.piece, vec![0, 1]);
        assert_eq!(rep.free, vec![5]);
        assert_eq!(rep.dangling, vec![[1, 5]]);
        assert!((rep.total_area - 1.0).abs() < 1e-15);
        assert_eq!(rep.min_area, 0.5);
        assert_eq!(
            piece_of_particles(6, &tris, &rep.piece),
            vec![Some(0), Some(0), Some(0), Some(1), Some(1), None]
        );
        assert!(check_mesh_invariants(&pts, &tris, &segs, 10.0).is_empty());
        // missing segment and cw triangle are reported
        let v = check_mesh_invariants(&pts, &[[0, 2, 1]], &segs, 10.0);
        assert!(v.iter().any(|m| m.contains("counter-clockwise")));
        let v = check_mesh_invariants(&pts, &tris, &segs[1..], 10.0);
        assert!(v.iter().any(|m| m.contains("(0, 1)")));
    }

    #[test]
    fn angles_closed_form() {
        // equilateral: 60 degrees; right isoceles: 45
        let (a, ang) = area_and_min_angle([0.0, 0.0], [1.0, 0.0], [0.5, 3f64.sqrt() / 2.0]);
        assert!((ang - 60.0).abs() < 1e-12 && (a - 3f64.sqrt() / 4.0).abs() < 1e-15);
        let (_, ang) = area_and_min_angle([0.0, 0.0], [1.0, 0.0], [0.0, 1.0]);
        assert!((ang - 45.0).abs() < 1e-12);
        // sliver: angle atan(0.01/0.5)*... below 5 degrees
        let pts = [[0.0, 0.0], [1.0, 0.0], [0.5, 0.01]];
        let rep = mesh_report(&pts, &[[0, 1, 2]], &[]);
        assert_eq!(rep.n_slivers, 1);
        assert!((rep.min_angle_deg - (0.02f64).atan().to_degrees()).abs() < 1e-9);
    }

    /// The neighbour-based report equals the directed-edge one on alpha
    /// complexes with several pieces, hinges, free particles and dangling
    /// (singular) segments: sparse random points at several radii, shuffled
    /// and gridded sets.
    #[test]
    fn report_with_neighbors_is_the_edge_index_report() {
        use crate::geometry::alpha_shape::alpha_shape_of;
        use crate::geometry::delaunay::triangulate;
        use crate::testing::{self, Rng};
        let mut rng = Rng(11);
        let mut sets: Vec<(Vec<Point>, Vec<f64>)> = vec![
            (testing::uniform(400, 20.0, &mut rng), vec![0.3, 0.6, 0.9, 1.5, 40.0]),
            (testing::grid(12, 9, 1.0), vec![0.7072, 1.0, 3.0]),
        ];
        let mut sh = testing::jitter(&testing::grid(30, 30, 1.0), 0.2, &mut rng);
        rng.shuffle(&mut sh);
        sets.push((sh, vec![0.55, 0.7, 1.0]));
        let mut seen_pieces = 0;
        let mut seen_dangling = 0;
        for (pts, radii) in &sets {
            let tri = triangulate(pts).unwrap();
            for &r in radii {
                let shape = alpha_shape_of(&tri, pts, r).unwrap();
                let nb = complex_neighbors(&tri, &shape.triangles);
                assert_eq!(nb, edge_neighbors(pts.len(), &shape.triangles), "r = {r}");
                let want = mesh_report(pts, &shape.triangles, &shape.segments);
                let got = mesh_report_with_neighbors(pts, &shape.triangles, &nb, &shape.segments);
                assert_eq!(got, want, "r = {r}");
                seen_pieces = seen_pieces.max(want.n_pieces);
                seen_dangling = seen_dangling.max(want.dangling.len());
            }
        }
        // the sets exercise what they are meant to
        assert!(
            seen_pieces > 5 && seen_dangling > 5,
            "{seen_pieces} pieces, {seen_dangling} dangling"
        );
        // the hand-made mesh of two pieces at a hinge (not a Delaunay part: explicit neighbours)
        let pts = [[0.0, 0.0], [1.0, 0.0], [0.5, 1.0], [0.0, 2.0], [1.0, 2.0], [5.0, 5.0]];
        let tris = [[0, 1, 2], [2, 4, 3]];
        let segs = [[0, 1], [1, 2], [2, 0], [2, 4], [4, 3], [3, 2], [1, 5]];
        let got = mesh_report_with_neighbors(&pts, &tris, &edge_neighbors(6, &tris), &segs);
        assert_eq!(got, mesh_report(&pts, &tris, &segs));
        assert_eq!(
            mesh_report_with_neighbors(&pts, &[], &[], &segs),
            mesh_report(&pts, &[], &segs)
        );
    }

    #[test]
    fn neighbors_of_square() {
        let tris = [[0, 1, 2], [0, 2, 3]];
        assert_eq!(edge_neighbors(4, &tris), vec![[NONE, NONE, 1], [0, NONE, NONE]]);
    }
}
