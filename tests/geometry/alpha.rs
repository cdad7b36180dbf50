//! Differential and property tests of the geometric core: the production
//! Delaunay method against the paper's brute-force pair method
//! (docs/method.md §2), the documented tie rule on exact ties, mesh
//! invariants, determinism, permutation invariance and input validation.

use pfem::geometry::alpha_shape::{
    alpha_shape, alpha_shape_of, alpha_shape_unordered, boundary_flags, complex_flags, h_min, AlphaShape, EdgeKind,
    Method,
};
use pfem::geometry::delaunay::{triangulate, triangulate_unordered, GeometryError};
use pfem::geometry::predicates::circumradius_le;
use pfem::geometry::topology::{
    check_mesh_invariants, complex_neighbors, edge_neighbors, mesh_report, piece_of_particles, NONE,
};
use pfem::testing::{self, grid, Rng};
use pfem::Point;

use crate::support::canon_tris;

// ---------- deterministic generators ----------

/// `n` points uniform in the unit square.
fn uniform(n: usize, seed: u64) -> Vec<Point> {
    testing::uniform(n, 1.0, &mut Rng(seed))
}

/// The unit grid with every point moved by up to `amp` in x and y.
fn jittered_grid(nx: usize, ny: usize, amp: f64, seed: u64) -> Vec<Point> {
    testing::jitter(&grid(nx, ny, 1.0), amp, &mut Rng(seed))
}

fn hex_grid(nx: usize, ny: usize) -> Vec<Point> {
    let mut v = Vec::new();
    let dy = 3f64.sqrt() / 2.0;
    for j in 0..ny {
        for i in 0..nx {
            v.push([i as f64 + 0.5 * (j % 2) as f64, j as f64 * dy]);
        }
    }
    v
}

/// Square grid 0..nx x 0..ny (spacing 1) with a rectangular hole and a notch cut
/// from the top edge.
fn body_with_hole_and_notch(nx: usize, ny: usize) -> Vec<Point> {
    grid(nx, ny, 1.0)
        .into_iter()
        .filter(|p| {
            let hole = p[0] >= 4.0 && p[0] <= 7.0 && p[1] >= 4.0 && p[1] <= 6.0;
            let notch = p[0] >= 10.0 && p[0] <= 12.0 && p[1] >= (ny as f64 - 5.0);
            !hole && !notch
        })
        .collect()
}

// ---------- helpers ----------

/// The Delaunay and the pair method; checks on the way that the Delaunay
/// method on the triangulation before its canonical form
/// ([`alpha_shape_unordered`], what `pfem detect` uses) gives the same
/// segments, kinds and complex.
fn both(points: &[Point], r: f64) -> (AlphaShape, AlphaShape) {
    let d = alpha_shape(points, r, Method::Delaunay).unwrap();
    let tu = triangulate_unordered(points).unwrap();
    let u = alpha_shape_unordered(&tu, r).unwrap();
    assert_eq!(
        (&u.segments, &u.edge_kind),
        (&d.segments, &d.edge_kind),
        "unordered, r = {r}"
    );
    let id: Vec<u32> = (0..points.len() as u32).collect();
    assert_eq!(canon_tris(&u.triangles, &id), d.triangles, "unordered complex, r = {r}");
    // the canonical complex and its neighbours straight from the unordered
    // triangulation (`pfem mesh`), as from the canonical one
    let inside = complex_flags(&tu, r).unwrap();
    let part = tu.into_canonical_part(&inside);
    assert_eq!(part.triangles, d.triangles, "canonical part, r = {r}");
    let tri = triangulate(points).unwrap();
    assert_eq!(
        part.neighbors,
        complex_neighbors(&tri, &d.triangles),
        "part neighbours, r = {r}"
    );
    let p = alpha_shape(points, r, Method::Pairs).unwrap();
    (d, p)
}

fn assert_same(points: &[Point], r: f64, d: &AlphaShape, p: &AlphaShape, what: &str) {
    if d.segments != p.segments || d.edge_kind != p.edge_kind {
        let only_d: Vec<_> = d.segments.iter().filter(|s| !p.segments.contains(s)).collect();
        let only_p: Vec<_> = p.segments.iter().filter(|s| !d.segments.contains(s)).collect();
        panic!(
            "{what}: r = {r}, n = {}: Delaunay {} segments, pairs {}; only Delaunay {:?}, only pairs {:?}",
            points.len(),
            d.segments.len(),
            p.segments.len(),
            &only_d[..only_d.len().min(8)],
            &only_p[..only_p.len().min(8)]
        );
    }
}

/// Full check of one Delaunay result: mesh invariants, dangling == singular,
/// triangles are exactly the Delaunay triangles with R <= r.
fn check_consistent(points: &[Point], r: f64, d: &AlphaShape, what: &str) {
    let v = check_mesh_invariants(points, &d.triangles, &d.segments, r);
    assert!(v.is_empty(), "{what}: {:?}", &v[..v.len().min(5)]);
    let rep = mesh_report(points, &d.triangles, &d.segments);
    let singular: Vec<[u32; 2]> = d
        .segments
        .iter()
        .zip(&d.edge_kind)
        .filter(|(_, &k)| k == EdgeKind::Singular)
        .map(|(s, _)| *s)
        .collect();
    assert_eq!(
        rep.dangling, singular,
        "{what}: dangling segments are the singular ones"
    );
    // Green's theorem: the oriented regular segments enclose exactly the mesh
    let enclosed: f64 = d
        .segments
        .iter()
        .zip(&d.edge_kind)
        .filter(|(_, &k)| k == EdgeKind::Regular)
        .map(|(s, _)| {
            let (a, b) = (points[s[0] as usize], points[s[1] as usize]);
            0.5 * (a[0] * b[1] - a[1] * b[0])
        })
        .sum();
    let scale: f64 = points.iter().map(|p| p[0].abs() + p[1].abs()).fold(0.0, f64::max);
    assert!(
        (enclosed - rep.total_area).abs() <= 1e-12 * scale * scale * (1.0 + d.segments.len() as f64),
        "{what}: segments enclose {enclosed}, triangles cover {}",
        rep.total_area
    );
    // every regular segment is the ccw edge of exactly one complex triangle
    let regular = d.segments.len() - singular.len();
    let nb = edge_neighbors(points.len(), &d.triangles);
    let boundary_edges = nb.iter().flatten().filter(|&&g| g == NONE).count();
    assert_eq!(
        boundary_edges, regular,
        "{what}: regular segments == mesh boundary edges"
    );
    // the complex is exactly the Delaunay triangles with R <= r
    let tri = triangulate(points).unwrap();
    let expect: Vec<[u32; 3]> = tri
        .triangles
        .iter()
        .copied()
        .filter(|t| circumradius_le(points[t[0] as usize], points[t[1] as usize], points[t[2] as usize], r))
        .collect();
    assert_eq!(d.triangles, expect, "{what}");
}

fn brute_hmin(points: &[Point]) -> f64 {
    let mut best = f64::INFINITY;
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            let d = ((points[i][0] - points[j][0]).powi(2) + (points[i][1] - points[j][1]).powi(2)).sqrt();
            best = best.min(d);
        }
    }
    best
}

fn permute(points: &[Point], seed: u64) -> (Vec<Point>, Vec<u32>) {
    // perm[new] = old
    let mut r = Rng(seed);
    let mut perm: Vec<u32> = (0..points.len() as u32).collect();
    for i in (1..perm.len()).rev() {
        let j = r.below(i + 1);
        perm.swap(i, j);
    }
    (perm.iter().map(|&o| points[o as usize]).collect(), perm)
}

// ---------- differential tests vs the brute force (no ties) ----------

#[test]
fn random_uniform_matches_pairs() {
    for (seed, n) in [(1u64, 300usize), (2, 800), (3, 1500)] {
        let pts = uniform(n, seed);
        let spacing = 1.0 / (n as f64).sqrt();
        for c in [0.45, 0.7, 1.0, 1.6, 3.0] {
            let r = c * spacing;
            let (d, p) = both(&pts, r);
            assert_same(&pts, r, &d, &p, &format!("uniform seed {seed}"));
            check_consistent(&pts, r, &d, "uniform");
        }
    }
}

#[test]
fn jittered_grids_match_pairs() {
    for seed in 0..4u64 {
        let pts = jittered_grid(30, 25, 0.25, 100 + seed);
        let hm = h_min(&pts).unwrap();
        assert_eq!(hm, brute_hmin(&pts));
        for alpha in [0.8, 1.0, 1.3, 1.6, 2.5] {
            let r = alpha * hm;
            let (d, p) = both(&pts, r);
            assert_same(&pts, r, &d, &p, &format!("jittered seed {seed} alpha {alpha}"));
            check_consistent(&pts, r, &d, "jittered");
        }
    }
}

#[test]
fn exact_square_grid_matches_pairs_off_ties() {
    // spacing 0.25 (exact in binary); h_min = 0.25
    let pts = grid(40, 30, 0.25);
    let hm = h_min(&pts).unwrap();
    assert_eq!(hm, 0.25);
    for alpha in [1.1, 1.3, 1.6] {
        let r = alpha * hm;
        let (d, p) = both(&pts, r);
        assert_same(&pts, r, &d, &p, &format!("square grid alpha {alpha}"));
        check_consistent(&pts, r, &d, "square grid");
        // convex body: boundary is the outer ring of 2*(39+29) unit edges, ccw
        assert_eq!(d.segments.len(), 2 * (39 + 29));
        assert!(d.edge_kind.iter().all(|&k| k == EdgeKind::Regular));
        let rep = mesh_report(&pts, &d.triangles, &d.segments);
        assert_eq!(rep.n_pieces, 1);
        assert!((rep.total_area - 39.0 * 29.0 * 0.0625).abs() < 1e-9);
        assert!((rep.min_angle_deg - 45.0).abs() < 1e-9);
        assert!(rep.free.is_empty() && rep.dangling.is_empty());
        // bottom edge goes left to right (body above = on the left)
        assert!(d.segments.contains(&[0, 1]));
    }
    // below alpha = sqrt(2)/2 nothing is meshed, all unit edges are singular
    let r = 0.6 * hm;
    let (d, p) = both(&pts, r);
    assert_same(&pts, r, &d, &p, "square grid alpha 0.6");
    assert!(d.triangles.is_empty());
    assert_eq!(d.segments.len(), 39 * 30 + 29 * 40);
    assert!(d.edge_kind.iter().all(|&k| k == EdgeKind::Singular));
}

#[test]
fn hex_grid_matches_pairs() {
    let pts = hex_grid(35, 30);
    let hm = h_min(&pts).unwrap();
    assert_eq!(hm, brute_hmin(&pts));
    for alpha in [0.5, 0.9, 1.1, 1.3, 1.6] {
        let r = alpha * hm;
        let (d, p) = both(&pts, r);
        assert_same(&pts, r, &d, &p, &format!("hex grid alpha {alpha}"));
        check_consistent(&pts, r, &d, "hex");
    }
}

#[test]
fn bodies_with_hole_and_notch_match_pairs() {
    let grid = body_with_hole_and_notch(20, 15);
    let mut r = Rng(77);
    let jit: Vec<Point> = grid
        .iter()
        .map(|p| [p[0] + 0.2 * (2.0 * r.f() - 1.0), p[1] + 0.2 * (2.0 * r.f() - 1.0)])
        .collect();
    for (pts, name) in [(&grid, "grid"), (&jit, "jittered")] {
        let hm = h_min(pts).unwrap();
        for alpha in [1.1, 1.3, 1.6] {
            let r = alpha * hm;
            let (d, p) = both(pts, r);
            assert_same(pts, r, &d, &p, &format!("{name} body alpha {alpha}"));
            check_consistent(pts, r, &d, name);
        }
    }
    // the square-grid body at alpha 1.3: one piece, no free particles, and the
    // hole and the notch stay open (their corners may be cut by right triangles
    // of circumradius 0.71 < r, but nothing bridges them).
    let r = 1.3;
    let d = alpha_shape(&grid, r, Method::Delaunay).unwrap();
    let rep = mesh_report(&grid, &d.triangles, &d.segments);
    assert_eq!(rep.n_pieces, 1);
    assert!(rep.free.is_empty());
    let box_area = 19.0 * 14.0;
    // hole: open region 5 x 4, notch: 4 x 5, each loses at most its 4 (resp. 2)
    // corner half-cells
    assert!(
        rep.total_area <= box_area - (20.0 - 2.0) - (20.0 - 1.0) + 1e-9,
        "{}",
        rep.total_area
    );
    assert!(rep.total_area >= box_area - 40.0 - 1e-9, "{}", rep.total_area);
}

// ---------- tie cases vs the documented rule ----------

fn next_up(x: f64) -> f64 {
    f64::from_bits(x.to_bits() + 1)
}
fn next_down(x: f64) -> f64 {
    f64::from_bits(x.to_bits() - 1)
}

#[test]
fn missing_particle_in_unit_grid_is_exact_tie_at_alpha_1() {
    let mut pts = grid(9, 9, 1.0);
    let hole = 4 * 9 + 4; // (4, 4)
    pts.remove(hole);
    let hm = h_min(&pts).unwrap();
    assert_eq!(hm, 1.0);
    let r = 1.0 * hm; // the hole's 4 neighbours are co-circular with R = 1 = r
    let d = alpha_shape(&pts, r, Method::Delaunay).unwrap();
    check_consistent(&pts, r, &d, "hole tie");
    // CGAL rule: R <= r keeps the hole's triangles, the hole has no boundary
    assert_eq!(d.segments.len(), 4 * 8);
    let rep = mesh_report(&pts, &d.triangles, &d.segments);
    assert!((rep.total_area - 64.0).abs() < 1e-12);
    // the rule equals the limit from above: pairs at r (1 + 1e-9)
    let p = alpha_shape(&pts, r * (1.0 + 1e-9), Method::Pairs).unwrap();
    assert_same(&pts, r, &d, &p, "hole tie vs pairs from above");
    // and the exact tie is sharp: one ulp below, the hole opens (its 4 diamond edges)
    let below = next_down(r);
    let d2 = alpha_shape(&pts, below, Method::Delaunay).unwrap();
    check_consistent(&pts, below, &d2, "hole below");
    assert_eq!(d2.segments.len(), 4 * 8 + 4);
    let p2 = alpha_shape(&pts, r * (1.0 - 1e-9), Method::Pairs).unwrap();
    assert_same(&pts, below, &d2, &p2, "hole below vs pairs");
    // hole edges are oriented with the body on their left: around the hole
    // clockwise. Neighbour (5,4) -> (4,5) is ccw about the hole centre, so the
    // segment must be (4,5) -> (5,4).
    let idx = |x: usize, y: usize| {
        let k = y * 9 + x;
        (if k > hole { k - 1 } else { k }) as u32
    };
    assert!(d2.segments.contains(&[idx(4, 5), idx(5, 4)]));
    assert!(!d2.segments.contains(&[idx(5, 4), idx(4, 5)]));
    // at the tie the exact brute force would also accept the chord through the
    // hole's centre (length 2 = 2r, circle centred on the hole empty): the rule
    // does not
    let chord = [idx(3, 4).min(idx(5, 4)), idx(3, 4).max(idx(5, 4))];
    assert!(!d.segments.contains(&chord));
}

#[test]
fn cocircular_rectangle_tie() {
    // 4 x 3 rectangle: co-circular, R = 2.5 exactly
    let pts = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]];
    let d = alpha_shape(&pts, 2.5, Method::Delaunay).unwrap();
    check_consistent(&pts, 2.5, &d, "rectangle tie");
    assert_eq!(d.triangles.len(), 2);
    assert_eq!(d.segments, vec![[0, 1], [1, 2], [2, 3], [3, 0]]);
    let p = alpha_shape(&pts, 2.5 * (1.0 + 1e-9), Method::Pairs).unwrap();
    assert_same(&pts, 2.5, &d, &p, "rectangle vs pairs above");
    // below: no triangle, the 4 sides are singular (3, 4 <= 2r), diagonals 5 > 2r
    let d = alpha_shape(&pts, next_down(2.5), Method::Delaunay).unwrap();
    assert!(d.triangles.is_empty());
    assert_eq!(d.segments, vec![[0, 1], [0, 3], [1, 2], [2, 3]]);
    assert!(d.edge_kind.iter().all(|&k| k == EdgeKind::Singular));
    let p = alpha_shape(&pts, 2.5 * (1.0 - 1e-9), Method::Pairs).unwrap();
    assert_same(&pts, 2.5, &d, &p, "rectangle vs pairs below");
}

#[test]
fn singular_edge_at_exact_length_tie() {
    // |e| = 2 = 2r exactly: singular (|e| <= 2r); both pair circles coincide
    let pts = [[0.0, 0.0], [2.0, 0.0], [1.0, 10.0]];
    let (d, p) = both(&pts, 1.0);
    assert_eq!(d.segments, vec![[0, 1]]);
    assert_eq!(d.edge_kind, vec![EdgeKind::Singular]);
    assert_same(&pts, 1.0, &d, &p, "length tie");
    let d = alpha_shape(&pts, next_down(1.0), Method::Delaunay).unwrap();
    assert!(d.segments.is_empty());
    let d = alpha_shape(&pts, next_up(1.0), Method::Delaunay).unwrap();
    assert_eq!(d.segments, vec![[0, 1]]);
}

#[test]
fn ties_on_scaled_and_shifted_grid() {
    // hole tie survives exact scaling by 0.25 and a shift by 1000 (all exact)
    let mut pts: Vec<Point> = grid(7, 7, 0.25)
        .into_iter()
        .map(|p| [p[0] + 1000.0, p[1] - 1000.0])
        .collect();
    pts.remove(3 * 7 + 3);
    let d = alpha_shape(&pts, 0.25, Method::Delaunay).unwrap();
    assert_eq!(d.segments.len(), 4 * 6);
    let d = alpha_shape(&pts, next_down(0.25), Method::Delaunay).unwrap();
    assert_eq!(d.segments.len(), 4 * 6 + 4);
}

// ---------- properties ----------

#[test]
fn permutation_invariance() {
    // random (no co-circular groups): segments and mesh invariant
    let pts = uniform(700, 9);
    let r = 1.2 / (700f64).sqrt();
    let d = alpha_shape(&pts, r, Method::Delaunay).unwrap();
    for seed in 0..3 {
        let (q, perm) = permute(&pts, 1000 + seed);
        let e = alpha_shape(&q, r, Method::Delaunay).unwrap();
        let mut segs: Vec<([u32; 2], EdgeKind)> = e
            .segments
            .iter()
            .zip(&e.edge_kind)
            .map(|(s, &k)| {
                let m = s.map(|i| perm[i as usize]);
                (
                    if k == EdgeKind::Singular {
                        [m[0].min(m[1]), m[0].max(m[1])]
                    } else {
                        m
                    },
                    k,
                )
            })
            .collect();
        segs.sort();
        let orig: Vec<([u32; 2], EdgeKind)> = d.segments.iter().copied().zip(d.edge_kind.iter().copied()).collect();
        assert_eq!(segs, orig);
        assert_eq!(canon_tris(&e.triangles, &perm), d.triangles);
    }
    // exact grid with a hole (co-circular everywhere): the segment set is still
    // invariant, at a tie and off it
    let mut g = grid(12, 10, 1.0);
    g.remove(5 * 12 + 6);
    for r in [1.0, next_down(1.0), 1.3] {
        let d = alpha_shape(&g, r, Method::Delaunay).unwrap();
        let (q, perm) = permute(&g, 5);
        let e = alpha_shape(&q, r, Method::Delaunay).unwrap();
        let mut segs: Vec<[u32; 2]> = e.segments.iter().map(|s| s.map(|i| perm[i as usize])).collect();
        segs.sort();
        assert_eq!(segs, d.segments, "r = {r}");
        assert_eq!(e.triangles.len(), d.triangles.len());
    }
}

#[test]
fn repeated_runs_identical() {
    let pts = jittered_grid(25, 25, 0.3, 4);
    let grid = grid(20, 20, 1.0);
    for (p, r) in [(&pts, 1.3 * h_min(&pts).unwrap()), (&grid, 1.0)] {
        let a = alpha_shape(p, r, Method::Delaunay).unwrap();
        let b = alpha_shape(p, r, Method::Delaunay).unwrap();
        assert_eq!(a, b);
        assert_eq!(triangulate(p).unwrap(), triangulate(p).unwrap());
        let ra = mesh_report(p, &a.triangles, &a.segments);
        let rb = mesh_report(p, &b.triangles, &b.segments);
        assert_eq!(ra, rb);
        let pa = alpha_shape(p, r, Method::Pairs).unwrap();
        assert_eq!(pa, alpha_shape(p, r, Method::Pairs).unwrap());
    }
}

/// The triangulation (its tie-break pass tests the edges in parallel) and the
/// classification (parallel over the triangles) are the same with one thread
/// and with four, on a shuffled jittered grid and on an exact grid (every
/// cell a tie), canonical and unordered.
#[test]
fn results_do_not_depend_on_the_thread_count() {
    let (pts, _) = permute(&jittered_grid(140, 130, 0.2, 8), 3);
    let (g, _) = permute(&grid(120, 110, 1.0), 4);
    for (p, r) in [(&pts, 1.3 * h_min(&pts).unwrap()), (&g, 1.0), (&g, 1.3)] {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let u = triangulate_unordered(p).unwrap();
                let su = alpha_shape_unordered(&u, r).unwrap();
                let flips = u.tie_flips();
                let t = u.into_canonical();
                let s = alpha_shape_of(&t, p, r).unwrap();
                (t, s, su, flips)
            })
        };
        let (one, four) = (run(1), run(4));
        assert_eq!(one, four, "r = {r}");
        assert_eq!(one.0, triangulate(p).unwrap());
        assert_eq!((&one.2.segments, &one.2.edge_kind), (&one.1.segments, &one.1.edge_kind));
        assert!(one.1.segments.len() > 100, "r = {r}: a boundary");
    }
}

#[test]
fn triangulation_structure_and_reuse() {
    for seed in 0..5 {
        let pts = uniform(500, 50 + seed);
        let t = triangulate(&pts).unwrap();
        t.check(&pts).unwrap();
        // Euler: T = 2N - 2 - hull
        let hull = t.neighbors.iter().flatten().filter(|&&g| g == u32::MAX).count();
        assert_eq!(t.len(), 2 * pts.len() - 2 - hull);
        assert_eq!(t.shortest_edge(&pts), brute_hmin(&pts));
        assert_eq!(triangulate_unordered(&pts).unwrap().shortest_edge(), brute_hmin(&pts));
        // neighbours from the mesh module agree with spade's
        assert_eq!(edge_neighbors(pts.len(), &t.triangles), t.neighbors);
        let r = 0.03;
        assert_eq!(
            alpha_shape_of(&t, &pts, r).unwrap(),
            alpha_shape(&pts, r, Method::Delaunay).unwrap()
        );
    }
}

#[test]
fn pieces_and_free_particles() {
    // two grid blocks far apart plus an isolated particle
    let mut pts = grid(5, 5, 1.0);
    pts.extend(grid(4, 3, 1.0).into_iter().map(|p| [p[0] + 20.0, p[1]]));
    pts.push([10.0, 10.0]);
    let d = alpha_shape(&pts, 1.1, Method::Delaunay).unwrap();
    check_consistent(&pts, 1.1, &d, "pieces");
    let rep = mesh_report(&pts, &d.triangles, &d.segments);
    assert_eq!(rep.n_pieces, 2);
    assert_eq!(rep.free, vec![pts.len() as u32 - 1]);
    assert_eq!(rep.piece[0], 0);
    let pp = piece_of_particles(pts.len(), &d.triangles, &rep.piece);
    assert!(pp[..25].iter().all(|&x| x == Some(0)));
    assert!(pp[25..37].iter().all(|&x| x == Some(1)));
    assert_eq!(pp[37], None);
    let flags = boundary_flags(pts.len(), &d.segments);
    assert_eq!(flags.iter().filter(|&&f| f).count(), 16 + 10);
}

#[test]
fn invalid_inputs() {
    for m in [Method::Delaunay, Method::Pairs] {
        assert_eq!(
            alpha_shape(&[[0.0, 0.0], [1.0, 0.0]], 1.0, m),
            Err(GeometryError::TooFewPoints { n: 2 })
        );
        assert!(matches!(
            alpha_shape(&[[0.0, 0.0], [1.0, 0.0], [f64::NAN, 0.0]], 1.0, m),
            Err(GeometryError::NonFinite { index: 2, .. })
        ));
        assert!(matches!(
            alpha_shape(&[[0.0, 0.0], [1.0, f64::INFINITY], [0.0, 1.0]], 1.0, m),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            alpha_shape(&[[1e70, 0.0], [1.0, 0.0], [0.0, 1.0]], 1.0, m),
            Err(GeometryError::OutOfRange { index: 0, .. })
        ));
        assert!(matches!(
            alpha_shape(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 3.0], [0.0, 1.0]], 1.0, m),
            Err(GeometryError::Duplicate {
                first: 2,
                second: 4,
                ..
            })
        ));
        assert_eq!(
            alpha_shape(&[[0.0, 0.0], [1.0, 2.0], [2.0, 4.0]], 1.0, m),
            Err(GeometryError::AllCollinear { n: 3 })
        );
        assert!(matches!(
            alpha_shape(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], 0.0, m),
            Err(GeometryError::InvalidRadius { .. })
        ));
    }
    assert!(matches!(
        h_min(&[[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]),
        Err(GeometryError::Duplicate {
            first: 0,
            second: 1,
            ..
        })
    ));
    let e = alpha_shape(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]], 1.0, Method::Delaunay).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("particles 2 and 3"), "{msg}");
}

#[test]
fn seeded_property_loop() {
    // random sizes, shapes and radii: Delaunay == pairs, invariants hold
    let mut rng = Rng(2024);
    for case in 0..25 {
        let n = 20 + rng.below(400);
        let kind = rng.below(3);
        let pts = match kind {
            0 => uniform(n, 7000 + case),
            1 => jittered_grid(5 + rng.below(20), 5 + rng.below(20), 0.05 + 0.4 * rng.f(), case),
            _ => {
                // anisotropic cloud: thin strip
                let mut p = uniform(n, 9000 + case);
                for q in &mut p {
                    q[1] *= 0.1;
                }
                p
            }
        };
        let hm = h_min(&pts).unwrap();
        let alpha = 0.6 + 4.0 * rng.f();
        let r = alpha * hm;
        let (d, p) = both(&pts, r);
        assert_same(&pts, r, &d, &p, &format!("case {case} kind {kind}"));
        check_consistent(&pts, r, &d, "loop");
    }
}

#[test]
fn ties_at_the_ends_of_the_exact_range() {
    // 4 x 3 rectangle plus the point (2, 1), scaled by powers of two near both
    // ends of the exact range (where the f64 filter's products under/overflow,
    // so the exact fallback decides). The side triangles, e.g. (0,0),(4,0),(2,1)
    // (circumcentre (2, -1.5)), have R = 2.5 exactly: at r = 2.5 s all are in.
    for e in [-130i32, -60, 0, 60, 190] {
        let s = 2f64.powi(e);
        let pts: Vec<Point> = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0], [2.0, 1.0]]
            .iter()
            .map(|p| [p[0] * s, p[1] * s])
            .collect();
        let r = 2.5 * s;
        let d = alpha_shape(&pts, r, Method::Delaunay).unwrap();
        check_consistent(&pts, r, &d, &format!("scale 2^{e}"));
        assert_eq!(d.segments, vec![[0, 1], [1, 2], [2, 3], [3, 0]], "scale 2^{e}");
        let below = alpha_shape(&pts, next_down(r), Method::Delaunay).unwrap();
        let p = alpha_shape(&pts, r * (1.0 - 1e-9), Method::Pairs).unwrap();
        assert_same(&pts, r, &below, &p, &format!("scale 2^{e} below"));
        assert_ne!(below.segments, d.segments, "scale 2^{e}: the tie must be sharp");
    }
}
