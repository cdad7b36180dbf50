//! Frictionless normal contact between a rigid polygonal tool and the body's
//! particles (docs/method.md §7, paper Sec. 6.1): node-to-polygon penalty.
//!
//! # Tool path
//! The tool is the scene's counter-clockwise polygon `P_k` (its position at
//! the start of the run) moved rigidly with the load factor `t` of the whole
//! run (`t = n/N` at the end of load step `n` of `N`, linear in between):
//!
//! `x_k(t) = about + t * translate + R(t * theta) (P_k - about)`,
//! `theta = rotate_deg * pi / 180` (counter-clockwise),
//!
//! i.e. a rotation about `about` followed by the translation; equivalently a
//! rotation about the *moving* centre `c(t) = about + t * translate`. Load
//! step `n` takes the tool from `t0 = (n-1)/N` to `t1 = n/N`; inside the step
//! (sub-increments of [`crate::mechanics::newton`]) the step's load factor `s in [0, 1]`
//! gives `t = t0 + s (t1 - t0)`, so the pose of a sub-increment is exact.
//!
//! # Gap, penalty energy, force, tangent
//! For a particle at `x` strictly inside the tool polygon let `c` be the
//! closest point of the polygon's boundary. The penetration is
//! `g = |c - x| > 0`; outside, `g = 0` and the particle is inactive. The
//! active set is re-evaluated at every residual evaluation (every Newton
//! iteration and line-search trial). With the nodal penalty `eps`:
//!
//! * energy `E = 1/2 eps g^2` (C^1 across the tool surface),
//! * **edge region** (`c` inside edge `a -> b`, outward unit normal
//!   `n = (b_y - a_y, -(b_x - a_x)) / |b - a|`): `g = (a - x) . n`,
//!   `dg/dx = -n`, residual `dE/dx = -eps g n` (the tool pushes the particle
//!   with `+eps g n`), tangent `d2E/dx2 = eps n (x) n`;
//! * **vertex region** (`c` is a vertex `v`, possible only at reflex
//!   vertices of a non-convex tool): `n = (v - x)/g`, `g = |v - x|`,
//!   `d2g/dx2 = (I - n (x) n)/g`, so the tangent is
//!   `eps (n (x) n + g (I - n (x) n)/g) = eps I` — the curvature term makes it
//!   the full identity (the energy is `1/2 eps |x - v|^2` there).
//!
//! Both tangents are symmetric positive semi-definite, so the system tangent
//! stays symmetric (and positive definite when the elastic one is): Cholesky
//! still applies. The force on the tool is `-sum_i eps g_i n_i`.
//!
//! # Penalty scale
//! The scene's `tool.penalty` is `kappa` in MPa/mm (contact pressure per unit
//! penetration); the nodal penalty is `eps = kappa * h` (N/mm of thickness per
//! mm of penetration = MPa) with `h` the particle spacing, the boundary length
//! a particle carries. Default: `kappa = c (lambda + 2 mu) / h` with
//! `c = `[`DEFAULT_PENALTY_FACTOR`]` = 100`, i.e. `eps = 100 (lambda + 2 mu)`:
//! a boundary particle loaded by a pressure `p` over its length `h` penetrates
//! `g = p h / eps = (p / (lambda + 2 mu)) h / 100`, one hundredth of the
//! spacing times the contact strain, and the contact diagonal is ~100 times
//! the elastic one (harmless for the factorisation).
//!
//! # Robustness
//! * The tool may move at most `min(h/2, w/4)` per sub-increment (`h` the
//!   particle spacing, `w` the tool's thickness, its minimum width
//!   [`min_width`]); [`StepContact::sub_increments`] gives the number of
//!   equal sub-increments the Newton loop starts with, so no particle can be
//!   passed through in one increment. Failures still halve as usual.
//! * A piece of the body that the held-piece rule of [`crate::mechanics::pieces`] would
//!   hold still (no or too few Dirichlet constraints) but which lies in the
//!   tool's swept box is *not* held (the tool must be able to push it):
//!   instead its particles get weak springs to their step-start positions,
//!   `E_s = 1/2 k_s |x - x_i|^2`, `k_s = `[`STABILISATION`]` (lambda + 2 mu)`,
//!   which make its rigid modes non-singular whether or not contact is active
//!   (frictionless contact alone can never fix the tangential mode). The
//!   spring forces are reported ([`ContactReport::stabilisation_force`]);
//!   they perturb the piece's motion by `O(k_s / (lambda + 2 mu))`.

use crate::mechanics::assembly::{Pattern, NONE};
use crate::Point;

/// Default `c` in `eps = c (lambda + 2 mu)`.
pub const DEFAULT_PENALTY_FACTOR: f64 = 100.0;

/// `k_s / (lambda + 2 mu)` of the stabilisation springs of tool-held pieces.
pub const STABILISATION: f64 = 1e-8;

/// One keyframe of a tool path: at run load factor `t` the tool is
/// translated by `translate` and rotated by `rotate` radians
/// (counter-clockwise) about the moving centre `about + translate`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Keyframe {
    /// Run load factor in `(0, 1]`.
    pub t: f64,
    /// Translation at `t`.
    pub translate: Point,
    /// Rotation at `t`, radians, counter-clockwise.
    pub rotate: f64,
}

/// The tool's motion over the run (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct ToolPath {
    /// Counter-clockwise polygon at `t = 0`.
    pub polygon: Vec<Point>,
    /// Total translation over the run (single segment; unused with `keys`).
    pub translate: Point,
    /// Total rotation over the run, radians, counter-clockwise (single segment; unused with `keys`).
    pub rotate: f64,
    /// Rotation centre at `t = 0` (moves with the translation).
    pub about: Point,
    /// Keyframes (times strictly increasing in `(0, 1]`), after the implicit
    /// start `(t = 0, translate = 0, rotate = 0)`; empty: the single segment
    /// `translate`, `rotate` over `[0, 1]`.
    pub keys: Vec<Keyframe>,
}

impl ToolPath {
    /// The path of `polygon` (counter-clockwise, at `t = 0`) translated by
    /// `translate` and rotated by `rotate` radians (counter-clockwise) about
    /// `about` over the run.
    pub fn new(polygon: Vec<Point>, translate: Point, rotate: f64, about: Point) -> ToolPath {
        ToolPath {
            polygon,
            translate,
            rotate,
            about,
            keys: Vec::new(),
        }
    }

    /// The piecewise linear path of `polygon` through `keys` (after the
    /// implicit start at `t = 0` with no motion; held after the last key).
    pub fn keyframed(polygon: Vec<Point>, about: Point, keys: Vec<Keyframe>) -> ToolPath {
        ToolPath {
            polygon,
            translate: [0.0; 2],
            rotate: 0.0,
            about,
            keys,
        }
    }

    /// The pose `(T(t), theta(t))` at run load factor `t`: without keys
    /// `(t translate, t rotate)`; with keys linear between the two keys around
    /// `t` (`w = (t - t_a)/(t_b - t_a)`, `T = T_a + w (T_b - T_a)`), the start
    /// pose for `t <= 0` and the last key's for `t >= t_last`.
    pub fn pose(&self, t: f64) -> (Point, f64) {
        if self.keys.is_empty() {
            return ([t * self.translate[0], t * self.translate[1]], self.rotate * t);
        }
        let mut a = Keyframe {
            t: 0.0,
            translate: [0.0; 2],
            rotate: 0.0,
        };
        if t <= 0.0 {
            return (a.translate, a.rotate);
        }
        for &b in &self.keys {
            if t <= b.t {
                let w = (t - a.t) / (b.t - a.t);
                return (
                    [
                        a.translate[0] + w * (b.translate[0] - a.translate[0]),
                        a.translate[1] + w * (b.translate[1] - a.translate[1]),
                    ],
                    a.rotate + w * (b.rotate - a.rotate),
                );
            }
            a = b;
        }
        (a.translate, a.rotate)
    }

    /// Moves one point of the tool's start configuration to load factor `t`:
    /// `about + T(t) + R(theta(t)) (p - about)`.
    pub fn place(&self, p: Point, t: f64) -> Point {
        let (tr, th) = self.pose(t);
        let (s, c) = th.sin_cos();
        let (dx, dy) = (p[0] - self.about[0], p[1] - self.about[1]);
        [
            self.about[0] + tr[0] + c * dx - s * dy,
            self.about[1] + tr[1] + s * dx + c * dy,
        ]
    }

    /// The inverse of [`ToolPath::place`]: the start-configuration point that
    /// the pose at `t` moves to `x`, `about + R(-theta(t)) (x - about - T(t))`.
    pub fn unplace(&self, x: Point, t: f64) -> Point {
        let (tr, th) = self.pose(t);
        let (s, c) = th.sin_cos();
        let (dx, dy) = (x[0] - self.about[0] - tr[0], x[1] - self.about[1] - tr[1]);
        [self.about[0] + c * dx + s * dy, self.about[1] - s * dx + c * dy]
    }

    /// The polygon at load factor `t` of the run.
    pub fn polygon_at(&self, t: f64) -> Vec<Point> {
        self.polygon.iter().map(|&p| self.place(p, t)).collect()
    }

    /// Upper bound of the distance any tool point travels for `t` in
    /// `[t0, t1]`: `|dt| (|translate| + |theta| r_max)` (arc length),
    /// `r_max` the largest vertex distance from `about`; with keys the sum of
    /// that bound over the parts of `[t0, t1]` in each key interval (speeds
    /// `|T_b - T_a| / (t_b - t_a)`, `|theta_b - theta_a| / (t_b - t_a)`).
    pub fn max_travel(&self, t0: f64, t1: f64) -> f64 {
        let r = self
            .polygon
            .iter()
            .map(|p| (p[0] - self.about[0]).hypot(p[1] - self.about[1]))
            .fold(0.0, f64::max);
        if self.keys.is_empty() {
            return (t1 - t0).abs() * (self.translate[0].hypot(self.translate[1]) + self.rotate.abs() * r);
        }
        let (lo, hi) = (t0.min(t1), t0.max(t1));
        let mut a = Keyframe {
            t: 0.0,
            translate: [0.0; 2],
            rotate: 0.0,
        };
        let mut sum = 0.0;
        for &b in &self.keys {
            let overlap = hi.min(b.t) - lo.max(a.t);
            if overlap > 0.0 {
                let dt = b.t - a.t;
                let dtr = (b.translate[0] - a.translate[0]).hypot(b.translate[1] - a.translate[1]);
                sum += overlap * (dtr + (b.rotate - a.rotate).abs() * r) / dt;
            }
            a = b;
        }
        sum
    }
}

/// Minimum width of a polygon: `min over edges of max over vertices` of the
/// distance to the edge's line (exact for convex polygons, an estimate of
/// the thinnest part otherwise).
pub fn min_width(poly: &[Point]) -> f64 {
    let m = poly.len();
    let mut w = f64::INFINITY;
    for i in 0..m {
        let (a, b) = (poly[i], poly[(i + 1) % m]);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let l = ex.hypot(ey);
        if l == 0.0 {
            continue;
        }
        let d = poly
            .iter()
            .map(|p| ((p[0] - a[0]) * ey - (p[1] - a[1]) * ex).abs() / l)
            .fold(0.0, f64::max);
        w = w.min(d);
    }
    w
}

/// Point strictly/non-strictly inside a polygon (crossing number, half-open
/// edges). Points on the boundary may go either way; their gap is 0 anyway.
pub fn inside(poly: &[Point], x: Point) -> bool {
    let m = poly.len();
    let mut c = false;
    for i in 0..m {
        let (a, b) = (poly[i], poly[(i + 1) % m]);
        if (a[1] > x[1]) != (b[1] > x[1]) {
            let xc = a[0] + (x[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if x[0] < xc {
                c = !c;
            }
        }
    }
    c
}

/// Which part of the tool boundary is closest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Region {
    /// Interior of edge `i` (from vertex `i` to `i + 1`).
    Edge(usize),
    /// Vertex `i`.
    Vertex(usize),
}

/// An active contact: penetration, outward normal of the tool, region.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gap {
    /// Penetration `g > 0`.
    pub g: f64,
    /// Outward unit normal of the tool at the closest point.
    pub n: Point,
    /// Closest feature.
    pub region: Region,
}

/// Penetration of `x` into the polygon (`None` if outside or on it).
pub fn gap(poly: &[Point], x: Point) -> Option<Gap> {
    if !inside(poly, x) {
        return None;
    }
    let m = poly.len();
    let mut best: Option<(f64, Region)> = None;
    for i in 0..m {
        let (a, b) = (poly[i], poly[(i + 1) % m]);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let l2 = ex * ex + ey * ey;
        if l2 == 0.0 {
            continue;
        }
        let s = ((x[0] - a[0]) * ex + (x[1] - a[1]) * ey) / l2;
        let (d2, reg) = if s <= 0.0 {
            ((x[0] - a[0]).powi(2) + (x[1] - a[1]).powi(2), Region::Vertex(i))
        } else if s >= 1.0 {
            (
                (x[0] - b[0]).powi(2) + (x[1] - b[1]).powi(2),
                Region::Vertex((i + 1) % m),
            )
        } else {
            let c = ((x[0] - a[0]) * ey - (x[1] - a[1]) * ex).powi(2) / l2;
            (c, Region::Edge(i))
        };
        // Ties: an edge wins over a vertex (same distance means the vertex is
        // the edge's end point seen from its normal line).
        let better = match best {
            None => true,
            Some((bd, Region::Vertex(_))) => d2 < bd || (d2 == bd && matches!(reg, Region::Edge(_))),
            Some((bd, Region::Edge(_))) => d2 < bd,
        };
        if better {
            best = Some((d2, reg));
        }
    }
    let (_, region) = best?;
    match region {
        Region::Edge(i) => {
            let (a, b) = (poly[i], poly[(i + 1) % m]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let l = ex.hypot(ey);
            let n = [ey / l, -ex / l];
            let g = (a[0] - x[0]) * n[0] + (a[1] - x[1]) * n[1];
            (g > 0.0).then_some(Gap { g, n, region })
        }
        Region::Vertex(i) => {
            let v = poly[i];
            let g = (v[0] - x[0]).hypot(v[1] - x[1]);
            (g > 0.0).then_some(Gap {
                g,
                n: [(v[0] - x[0]) / g, (v[1] - x[1]) / g],
                region,
            })
        }
    }
}

/// Penalty energy, residual contribution `dE/dx` and tangent `d2E/dx2` of one
/// particle (see the module doc). Inactive: all zero.
pub fn particle_term(poly: &[Point], x: Point, eps: f64) -> (f64, Point, [[f64; 2]; 2], Option<Gap>) {
    match gap(poly, x) {
        None => (0.0, [0.0; 2], [[0.0; 2]; 2], None),
        Some(gp) => {
            let (g, n) = (gp.g, gp.n);
            let r = [-eps * g * n[0], -eps * g * n[1]];
            let k = match gp.region {
                Region::Edge(_) => [
                    [eps * n[0] * n[0], eps * n[0] * n[1]],
                    [eps * n[1] * n[0], eps * n[1] * n[1]],
                ],
                Region::Vertex(_) => [[eps, 0.0], [0.0, eps]],
            };
            (0.5 * eps * g * g, r, k, Some(gp))
        }
    }
}

/// Median edge length of a mesh (a particle-spacing estimate for scenes
/// without `particles.spacing`); 0 for no triangles.
pub fn median_edge_length(x: &[Point], triangles: &[[u32; 3]]) -> f64 {
    let mut l: Vec<f64> = triangles
        .iter()
        .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
        .map(|(a, b)| (x[a as usize][0] - x[b as usize][0]).hypot(x[a as usize][1] - x[b as usize][1]))
        .collect();
    if l.is_empty() {
        return 0.0;
    }
    l.sort_by(|a, b| a.total_cmp(b));
    l[l.len() / 2]
}

/// The tool's part of one load step.
#[derive(Clone, Debug, PartialEq)]
pub struct StepContact {
    /// The tool's path over the run.
    pub path: ToolPath,
    /// Run load factor at the step start (`(n-1)/N`).
    pub t0: f64,
    /// Run load factor at the step end (`n/N`).
    pub t1: f64,
    /// Nodal penalty `eps` (force per thickness per unit penetration, MPa).
    pub eps: f64,
    /// Particle spacing `h` (limits the tool's travel per sub-increment).
    pub spacing: f64,
    /// Stabilisation spring stiffness `k_s` for tool-held pieces.
    pub k_stab: f64,
    /// Coulomb coefficient `mu_f` (0: frictionless, and no friction code runs).
    pub friction: f64,
    /// The body's boundary at the step start ([`StepContact::with_mesh`]),
    /// for the tool's corners and the report of the friction forces.
    pub body: Option<BodyBoundary>,
    /// The tool's convex vertices act on the body's boundary segments
    /// (needs `body`); false: particles against the tool only.
    pub corners: bool,
}

/// The body's boundary segments as the tool's corners see them: the edges of
/// exactly one triangle, oriented with the body on the left, each with the
/// third particle of its triangle.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyBoundary {
    /// `[a, b, c]`: segment `a -> b` (body on the left) of triangle `(a, b, c)`.
    pub segments: Vec<[u32; 3]>,
    /// Particle is in at least one triangle.
    pub in_mesh: Vec<bool>,
}

impl BodyBoundary {
    /// The boundary of the mesh `triangles` at positions `x` (a clockwise
    /// triangle's edges are reversed, so the body is on the left either way).
    pub fn of_mesh(x: &[Point], triangles: &[[u32; 3]]) -> BodyBoundary {
        let mut in_mesh = vec![false; x.len()];
        let mut edges: Vec<([u32; 2], [u32; 3])> = Vec::with_capacity(3 * triangles.len());
        for t in triangles {
            let [p, q, r] = t.map(|i| x[i as usize]);
            let ccw = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]) >= 0.0;
            let t = if ccw { *t } else { [t[0], t[2], t[1]] };
            for k in 0..3 {
                in_mesh[t[k] as usize] = true;
                let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
                edges.push(([a.min(b), a.max(b)], [a, b, c]));
            }
        }
        edges.sort_unstable();
        let mut segments = Vec::new();
        let mut i = 0;
        while i < edges.len() {
            let mut j = i + 1;
            while j < edges.len() && edges[j].0 == edges[i].0 {
                j += 1;
            }
            if j - i == 1 {
                segments.push(edges[i].1);
            }
            i = j;
        }
        BodyBoundary { segments, in_mesh }
    }
}

/// The convex vertices of a counter-clockwise polygon (interior angle below
/// 180 degrees: `(v - u) x (w - v) > 0` for the neighbours `u`, `w`).
pub fn convex_vertices(poly: &[Point]) -> Vec<usize> {
    let m = poly.len();
    (0..m)
        .filter(|&i| {
            let (u, v, w) = (poly[(i + m - 1) % m], poly[i], poly[(i + 1) % m]);
            (v[0] - u[0]) * (w[1] - v[1]) - (v[1] - u[1]) * (w[0] - v[0]) > 0.0
        })
        .collect()
}

/// `(b - a) x (p - a)`: positive when `p` is left of `a -> b`.
fn orient(a: Point, b: Point, p: Point) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// A tool corner `v` against the boundary segment `a -> b` of triangle
/// `(a, b, c)` (body on the left): the penetration
/// `g = (b - a) x (v - a) / |b - a|`, the distance of `v` from the
/// segment's line into the body, active when `g > 0`, the projection
/// `s = (v - a).(b - a) / |b - a|^2` is in `(0, 1)` and `v` is inside the
/// triangle (left of `b -> c` and `c -> a`): a corner that has entered the
/// body through this segment. Returns `(g, s)`.
pub fn corner_gap(v: Point, a: Point, b: Point, c: Point) -> Option<(f64, f64)> {
    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
    let l2 = ex * ex + ey * ey;
    if l2.is_nan() || l2 <= 0.0 {
        return None;
    }
    let g = orient(a, b, v) / l2.sqrt();
    let s = ((v[0] - a[0]) * ex + (v[1] - a[1]) * ey) / l2;
    (g > 0.0 && s > 0.0 && s < 1.0 && orient(b, c, v) >= 0.0 && orient(c, a, v) >= 0.0).then_some((g, s))
}

/// Energy `E = 1/2 eps g^2`, residual `dE/du` and tangent `d2E/du2` of a
/// tool corner `v` (fixed) against the segment with end positions
/// `u = (x_a, x_b)` (dofs `[a_x, a_y, b_x, b_y]`), with `g = c / l`,
/// `c = e x w`, `e = x_b - x_a`, `w = v - x_a`, `l = |e|`:
///
/// * `dc/dx_b = (w_y, -w_x)`, `dc/dx_a = (e_y - w_y, w_x - e_x)`;
///   `d2c`: only the mixed blocks, `d2c/dx_a dx_b = [[0, 1], [-1, 0]]`;
/// * `dl/dx_b = e/l = -dl/dx_a`; `d2l = (I - e e / l^2) / l` times
///   `[[1, -1], [-1, 1]]` over the blocks;
/// * `dg = dc / l - c dl / l^2`,
///   `d2g = d2c / l - (dc dl + dl dc) / l^2 - c d2l / l^2 + 2 c dl dl / l^3`;
/// * residual `eps g dg`, tangent `eps (dg dg + g d2g)` (symmetric).
///
/// The force on the segment's particles is `-eps g dg`; the corner (the tool)
/// takes `+eps g dg` summed over both.
pub fn corner_term(v: Point, xa: Point, xb: Point, eps: f64) -> (f64, [f64; 4], [[f64; 4]; 4]) {
    let e = [xb[0] - xa[0], xb[1] - xa[1]];
    let w = [v[0] - xa[0], v[1] - xa[1]];
    let l = e[0].hypot(e[1]);
    let c = e[0] * w[1] - e[1] * w[0];
    let dc = [e[1] - w[1], w[0] - e[0], w[1], -w[0]];
    let dl = [-e[0] / l, -e[1] / l, e[0] / l, e[1] / l];
    let mut d2c = [[0.0; 4]; 4];
    d2c[0][3] = 1.0;
    d2c[1][2] = -1.0;
    d2c[3][0] = 1.0;
    d2c[2][1] = -1.0;
    gap_penalty(eps, e, l, c, dc, dl, d2c)
}

/// The penalty energy `1/2 eps g^2` of the gap `g = c / l` to a segment
/// whose end positions are the first 4 of the `N` dofs (`e = x_b - x_a`,
/// `l = |e|`), with its residual `eps g dg` and tangent `eps (dg dg + g d2g)`,
/// from the derivatives `dc`, `d2c` of `c` and `dl` of `l` over the `N` dofs
/// (the equations: [`corner_term`]; `d2l` lives on the segment's 4 dofs).
/// Shared by the tool corners ([`corner_term`], `N = 4`) and the contact
/// between pieces (`piece_contact::node_segment_term`, `N = 6`).
pub(crate) fn gap_penalty<const N: usize>(
    eps: f64,
    e: [f64; 2],
    l: f64,
    c: f64,
    dc: [f64; N],
    dl: [f64; N],
    d2c: [[f64; N]; N],
) -> (f64, [f64; N], [[f64; N]; N]) {
    let g = c / l;
    let mut d2l = [[0.0; N]; N];
    for i in 0..4 {
        for j in 0..4 {
            let p = f64::from(u8::from(i % 2 == j % 2)) - e[i % 2] * e[j % 2] / (l * l);
            let sign = if (i < 2) == (j < 2) { 1.0 } else { -1.0 };
            d2l[i][j] = sign * p / l;
        }
    }
    let dg: [f64; N] = std::array::from_fn(|i| dc[i] / l - c * dl[i] / (l * l));
    let mut r = [0.0; N];
    let mut k = [[0.0; N]; N];
    for i in 0..N {
        r[i] = eps * g * dg[i];
        for j in 0..N {
            let d2g = d2c[i][j] / l - (dc[i] * dl[j] + dl[i] * dc[j]) / (l * l) - c * d2l[i][j] / (l * l)
                + 2.0 * c * dl[i] * dl[j] / (l * l * l);
            k[i][j] = eps * (dg[i] * dg[j] + g * d2g);
        }
    }
    (0.5 * eps * g * g, r, k)
}

/// Regularised Coulomb friction of a particle in contact with a tool edge
/// (outward normal `n`, penetration `g`, normal force `eps g`), slip `w`
/// (the particle's position relative to the tool point it started the step
/// on). With the tangent `tau = (-n_y, n_x)`, `w_t = tau . w` and the trial
/// force `eps_t w_t`:
///
/// * **stick** `eps_t |w_t| <= mu_f eps g`: residual `eps_t w_t tau`,
///   tangent `eps_t tau (x) tau` (symmetric);
/// * **slip**: residual `mu_f eps g sign(w_t) tau`, tangent
///   `d/dx = mu_f eps sign(w_t) tau (x) dg/dx = -mu_f eps sign(w_t) tau (x) n`
///   (not symmetric: the friction force follows the normal force).
///
/// (`n` is constant on an edge, so `dw_t/dx = tau`.) The force on the
/// particle is minus the residual: it opposes the slip. Returns
/// `(residual, consistent tangent, slipping)`.
pub fn friction_term(n: Point, g: f64, w: Point, eps: f64, eps_t: f64, mu_f: f64) -> (Point, [[f64; 2]; 2], bool) {
    let tau = [-n[1], n[0]];
    let wt = tau[0] * w[0] + tau[1] * w[1];
    let limit = mu_f * eps * g;
    if eps_t * wt.abs() <= limit {
        let f = eps_t * wt;
        (
            [f * tau[0], f * tau[1]],
            [
                [eps_t * tau[0] * tau[0], eps_t * tau[0] * tau[1]],
                [eps_t * tau[1] * tau[0], eps_t * tau[1] * tau[1]],
            ],
            false,
        )
    } else {
        let sg = wt.signum();
        let f = limit * sg;
        let k = -mu_f * eps * sg;
        (
            [f * tau[0], f * tau[1]],
            [
                [k * tau[0] * n[0], k * tau[0] * n[1]],
                [k * tau[1] * n[0], k * tau[1] * n[1]],
            ],
            true,
        )
    }
}

/// A tool corner inside a triangle: the first `(vertex, triangle)` with a
/// convex vertex of `poly` inside triangle `(a, b, c)` of `triangles` at
/// positions `x` (either orientation) by more than `tol` from each of its
/// three edge lines, else `None`. The invariant "no tool corner ends inside
/// a triangle" for pipeline tests; `tol` allows for the penalty's small
/// penetration of a corner resting on a segment (e.g. 1 % of the spacing).
pub fn corner_inside_triangle(poly: &[Point], x: &[Point], triangles: &[[u32; 3]], tol: f64) -> Option<(usize, usize)> {
    let corners = convex_vertices(poly);
    for (t, tri) in triangles.iter().enumerate() {
        let [a, b, c] = tri.map(|i| x[i as usize]);
        let sign = orient(a, b, c).signum();
        let depth = |p: Point, q: Point, v: Point| sign * orient(p, q, v) / (q[0] - p[0]).hypot(q[1] - p[1]);
        for &k in &corners {
            let v = poly[k];
            if depth(a, b, v) > tol && depth(b, c, v) > tol && depth(c, a, v) > tol {
                return Some((k, t));
            }
        }
    }
    None
}

/// The largest depth of a convex tool vertex inside the body: over the
/// triangles of `triangles` holding a corner of `poly` (closed), its
/// distance to the nearest boundary segment of `boundary` (the corner's
/// penetration); 0 if no corner is inside.
pub fn corner_penetration(poly: &[Point], x: &[Point], triangles: &[[u32; 3]], boundary: &BodyBoundary) -> f64 {
    let mut worst: f64 = 0.0;
    for &k in &convex_vertices(poly) {
        let v = poly[k];
        let inside_any = triangles.iter().any(|tri| {
            let [a, b, c] = tri.map(|i| x[i as usize]);
            let sign = orient(a, b, c).signum();
            sign * orient(a, b, v) > 0.0 && sign * orient(b, c, v) > 0.0 && sign * orient(c, a, v) > 0.0
        });
        if !inside_any {
            continue;
        }
        let mut d = f64::INFINITY;
        for sg in &boundary.segments {
            let (a, b) = (x[sg[0] as usize], x[sg[1] as usize]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let s = (((v[0] - a[0]) * ex + (v[1] - a[1]) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
            d = d.min((a[0] + s * ex - v[0]).hypot(a[1] + s * ey - v[1]));
        }
        worst = worst.max(d);
    }
    worst
}

impl StepContact {
    /// The tool on `path` over the run load factors `[t0, t1]` of one load
    /// step, on a material `(mu, lambda)` with particle spacing `h`:
    /// `eps = kappa h` for a given penalty `kappa` (MPa/mm), else
    /// `eps = `[`DEFAULT_PENALTY_FACTOR`]` (lambda + 2 mu)`; `k_s = `[`STABILISATION`]` (lambda + 2 mu)`.
    pub fn new(path: ToolPath, t0: f64, t1: f64, kappa: Option<f64>, mu: f64, lambda: f64, h: f64) -> StepContact {
        let stiff = lambda + 2.0 * mu;
        let eps = match kappa {
            Some(kappa) => kappa * h,
            None => DEFAULT_PENALTY_FACTOR * stiff,
        };
        StepContact {
            path,
            t0,
            t1,
            eps,
            spacing: h,
            k_stab: STABILISATION * stiff,
            friction: 0.0,
            body: None,
            corners: false,
        }
    }

    /// The same tool with its corners acting on the body's boundary segments
    /// (`on`; needs [`StepContact::with_mesh`]) or not.
    pub fn with_corners(self, on: bool) -> StepContact {
        StepContact { corners: on, ..self }
    }

    /// The same tool with Coulomb coefficient `mu_f` (0: frictionless).
    pub fn with_friction(self, mu_f: f64) -> StepContact {
        StepContact { friction: mu_f, ..self }
    }

    /// The same tool knowing the boundary of the mesh `triangles` at the
    /// step-start positions `xi` ([`BodyBoundary::of_mesh`]; used by the
    /// corners when [`StepContact::corners`] is on, and by the friction report).
    pub fn with_mesh(self, xi: &[Point], triangles: &[[u32; 3]]) -> StepContact {
        StepContact {
            body: Some(BodyBoundary::of_mesh(xi, triangles)),
            ..self
        }
    }

    /// The tool point the particle at `xi` (step start) touched, carried to
    /// step load factor `s`: `place(unplace(xi, t0), t(s))`.
    pub fn carried(&self, xi: Point, s: f64) -> Point {
        self.path.place(self.path.unplace(xi, self.t0), self.t_at(s))
    }

    /// What the contact adds beyond the particles' normal penalty at the end
    /// of the step (`s = 1`, positions `x`, step start `xi`): friction on the
    /// particles and the corners' forces on the segments' particles. Returns
    /// `(force on the tool, force per particle, largest corner penetration)`;
    /// all zero when there is no friction and no corner is active.
    pub fn extra_forces(&self, xi: &[Point], x: &[Point]) -> (Point, Vec<Point>, f64) {
        let mut f_tool = [0.0; 2];
        let mut force = vec![[0.0; 2]; x.len()];
        let mut worst: f64 = 0.0;
        let poly = self.polygon(1.0);
        let Some(body) = &self.body else {
            return (f_tool, force, worst);
        };
        if self.friction > 0.0 {
            for i in 0..x.len() {
                if !body.in_mesh[i] {
                    continue;
                }
                if let Some(gp) = gap(&poly, x[i]) {
                    if let Region::Edge(_) = gp.region {
                        let q = self.carried(xi[i], 1.0);
                        let w = [x[i][0] - q[0], x[i][1] - q[1]];
                        let (r, _, _) = friction_term(gp.n, gp.g, w, self.eps, self.eps, self.friction);
                        force[i] = [force[i][0] - r[0], force[i][1] - r[1]];
                        f_tool = [f_tool[0] + r[0], f_tool[1] + r[1]];
                    }
                }
            }
        }
        let corners = if self.corners {
            convex_vertices(&poly)
        } else {
            Vec::new()
        };
        for &k in &corners {
            let v = poly[k];
            for sg in &body.segments {
                let [a, b, c] = sg.map(|i| x[i as usize]);
                if let Some((g, _)) = corner_gap(v, a, b, c) {
                    let (_, r, _) = corner_term(v, a, b, self.eps);
                    worst = worst.max(g);
                    for (j, &p) in [sg[0], sg[1]].iter().enumerate() {
                        let p = p as usize;
                        force[p] = [force[p][0] - r[2 * j], force[p][1] - r[2 * j + 1]];
                        f_tool = [f_tool[0] + r[2 * j], f_tool[1] + r[2 * j + 1]];
                    }
                }
            }
        }
        (f_tool, force, worst)
    }

    /// Adds [`StepContact::extra_forces`] of the end positions `xi + u` to a
    /// step's report: the force on the tool, the per-particle forces, and the
    /// corners' penetration into `max_penetration` when larger. Values are
    /// only touched where the extra force is non-zero, so a frictionless step
    /// without active corners keeps its report bit for bit.
    pub fn complete_report(&self, rep: &mut ContactReport, xi: &[Point], u: &[Point]) {
        let x: Vec<Point> = xi.iter().zip(u).map(|(p, d)| [p[0] + d[0], p[1] + d[1]]).collect();
        let (f_tool, force, corner) = self.extra_forces(xi, &x);
        for (r, f) in rep.force_on_tool.iter_mut().zip(f_tool) {
            if f != 0.0 {
                *r += f;
            }
        }
        for (r, f) in rep.force.iter_mut().zip(&force) {
            for (rd, &fd) in r.iter_mut().zip(f) {
                if fd != 0.0 {
                    *rd += fd;
                }
            }
        }
        if corner > rep.max_penetration {
            rep.max_penetration = corner;
        }
    }

    /// Run load factor at step load factor `s`.
    pub fn t_at(&self, s: f64) -> f64 {
        self.t0 + s * (self.t1 - self.t0)
    }

    /// The tool polygon at step load factor `s` (0 = step start, 1 = end).
    pub fn polygon(&self, s: f64) -> Vec<Point> {
        self.path.polygon_at(self.t_at(s))
    }

    /// The `kappa` (MPa/mm) this penalty corresponds to: `eps / h`.
    pub fn kappa(&self) -> f64 {
        self.eps / self.spacing
    }

    /// Number of equal sub-increments so that the tool moves at most
    /// `min(h/2, w/4)` in each (`w` the tool's [`min_width`]; at least 1, at
    /// most 1024). A particle the tool overruns in one sub-increment is then
    /// at most a quarter width deep, clearly closer to the face it entered
    /// by than to the opposite one, so it is pushed back out the right way
    /// (half the width would be a tie between the two faces).
    pub fn sub_increments(&self) -> u32 {
        let limit = (0.5 * self.spacing).min(0.25 * min_width(&self.path.polygon));
        let travel = self.path.max_travel(self.t0, self.t1);
        if limit.is_nan() || limit <= 0.0 || travel <= limit {
            return 1;
        }
        ((travel / limit).ceil() as u32).clamp(1, 1024)
    }

    /// Axis-aligned box `[xmin, ymin, xmax, ymax]` containing the tool over
    /// the whole step (polygon sampled at every sub-increment boundary, grown
    /// by the travel per sub-increment and one spacing).
    pub fn swept_box(&self) -> [f64; 4] {
        let k = self.sub_increments();
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for j in 0..=k {
            for p in self.polygon(j as f64 / k as f64) {
                b = [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])];
            }
        }
        let grow = self.path.max_travel(self.t0, self.t1) / k as f64 + self.spacing;
        [b[0] - grow, b[1] - grow, b[2] + grow, b[3] + grow]
    }
}

/// What the tool did in a step (at its end).
#[derive(Clone, Debug, PartialEq)]
pub struct ContactReport {
    /// Total force the body exerts on the tool, `-sum_i eps g_i n_i`.
    pub force_on_tool: Point,
    /// Particles in contact (`g > 0`) at the end.
    pub n_active: usize,
    /// Largest remaining penetration.
    pub max_penetration: f64,
    /// Largest penetration of the step-start positions into the step-start
    /// tool (what the previous step left, or an overlap the scene starts
    /// with; above `min(h/2, w/4)` a particle may be pushed out of the wrong face).
    pub start_penetration: f64,
    /// Nodal penalty `eps` used.
    pub eps: f64,
    /// `kappa = eps / h` (MPa/mm).
    pub kappa: f64,
    /// Penetration per particle (0 if inactive or free).
    pub gap: Vec<f64>,
    /// Contact force on each particle (`eps g n`), zero if inactive.
    pub force: Vec<Point>,
    /// The tool polygon at the end of the step.
    pub polygon: Vec<Point>,
    /// Sub-increments the tool's travel required (before any cuts).
    pub tool_sub_increments: u32,
    /// Pieces supported by the stabilisation springs instead of being held.
    pub stabilised_pieces: usize,
    /// Sum of the stabilisation spring forces on the body (`-k_s (x - x_i)`).
    pub stabilisation_force: Point,
}

/// Report of the contact state of `x` against `poly` (particles with
/// `active[i] == false` — free particles — are skipped).
pub fn report(poly: &[Point], x: &[Point], active: &[bool], eps: f64) -> (Point, usize, f64, Vec<f64>, Vec<Point>) {
    let mut f_tool = [0.0; 2];
    let mut n_active = 0;
    let mut max_pen: f64 = 0.0;
    let mut gaps = vec![0.0; x.len()];
    let mut forces = vec![[0.0; 2]; x.len()];
    for i in 0..x.len() {
        if !active[i] {
            continue;
        }
        if let Some(gp) = gap(poly, x[i]) {
            let f = [eps * gp.g * gp.n[0], eps * gp.g * gp.n[1]];
            f_tool[0] -= f[0];
            f_tool[1] -= f[1];
            n_active += 1;
            max_pen = max_pen.max(gp.g);
            gaps[i] = gp.g;
            forces[i] = f;
        }
    }
    (f_tool, n_active, max_pen, gaps, forces)
}

/// The contact term of a step inside the Newton iteration
/// ([`crate::mechanics::newton`]): the tool polygon of the current attempt,
/// the particles that take part, and the value slots of their 2x2 diagonal
/// blocks (contact couples a particle only to itself, so the element
/// pattern already holds every entry).
pub(crate) struct ContactTerm<'a> {
    c: &'a StepContact,
    /// Tool polygon at the load factor of the current attempt.
    poly: std::cell::RefCell<Vec<Point>>,
    /// Particles in the mesh (free particles do not take part).
    nodes: Vec<u32>,
    /// Value slots `[xx, xy, yx, yy]` per entry of `nodes` (NONE if a dof is eliminated).
    slots: Vec<[u32; 4]>,
    /// Particles with stabilisation springs (tool-held pieces).
    stab: Vec<u32>,
    stab_slots: Vec<[u32; 4]>,
    /// Bounding box of the swept tool; particles outside skip the polygon test.
    bbox: [f64; 4],
    /// Step load factor of the current attempt (friction's tool point).
    s: std::cell::Cell<f64>,
    /// Convex vertices of the tool (the corners).
    corners: Vec<usize>,
    /// Value slots of the 4x4 block `[a_x, a_y, b_x, b_y]^2` per boundary segment.
    seg_slots: Vec<[u32; 16]>,
    /// The last assembled tangent holds a sliding particle's friction
    /// tangent, which is not symmetric.
    nonsymmetric: std::cell::Cell<bool>,
}

impl<'a> ContactTerm<'a> {
    /// The term of tool `c` on the particles with `in_mesh[i]`, equation
    /// numbering `eq` on `pattern`, stabilisation springs on `stab` (sorted),
    /// `bbox` the tool's swept box; the tool starts at step load factor 0.
    pub(crate) fn new(
        c: &'a StepContact,
        pattern: &Pattern,
        eq: &[u32],
        in_mesh: &[bool],
        stab: Vec<u32>,
        bbox: [f64; 4],
    ) -> ContactTerm<'a> {
        let nodes: Vec<u32> = (0..in_mesh.len() as u32).filter(|&i| in_mesh[i as usize]).collect();
        let slots = nodes.iter().map(|&i| node_slots(pattern, eq, i)).collect();
        let stab_slots = stab.iter().map(|&i| node_slots(pattern, eq, i)).collect();
        let seg_slots = match (&c.body, c.corners) {
            (Some(b), true) => b
                .segments
                .iter()
                .map(|sg| segment_slots(pattern, eq, sg[0], sg[1]))
                .collect(),
            _ => Vec::new(),
        };
        ContactTerm {
            c,
            poly: std::cell::RefCell::new(c.polygon(0.0)),
            nodes,
            slots,
            stab,
            stab_slots,
            bbox,
            s: std::cell::Cell::new(0.0),
            corners: if c.corners {
                convex_vertices(&c.path.polygon)
            } else {
                Vec::new()
            },
            seg_slots,
            nonsymmetric: std::cell::Cell::new(false),
        }
    }

    /// Whether the tangent of the last assembly is not symmetric (a
    /// particle sliding with friction).
    pub(crate) fn nonsymmetric(&self) -> bool {
        self.nonsymmetric.get()
    }

    /// The tool of the step.
    pub(crate) fn step(&self) -> &'a StepContact {
        self.c
    }

    /// Puts the tool at step load factor `s` for the evaluations that follow.
    pub(crate) fn place_at(&self, s: f64) {
        *self.poly.borrow_mut() = self.c.polygon(s);
        self.s.set(s);
    }

    /// Adds the contact (and stabilisation) residual and tangent; returns the energy.
    pub(crate) fn add(&self, xi: &[Point], x: &[Point], r_full: &mut [f64], mut vals: Option<&mut [f64]>) -> f64 {
        if vals.is_some() {
            self.nonsymmetric.set(false);
        }
        let poly = self.poly.borrow();
        let eps = self.c.eps;
        let b = self.bbox;
        let mut energy = 0.0;
        for (k, &i) in self.nodes.iter().enumerate() {
            let xp = x[i as usize];
            if xp[0] < b[0] || xp[0] > b[2] || xp[1] < b[1] || xp[1] > b[3] {
                continue;
            }
            let (e, r, kk, gp) = particle_term(&poly, xp, eps);
            let Some(gp) = gp else {
                continue;
            };
            energy += e;
            r_full[2 * i as usize] += r[0];
            r_full[2 * i as usize + 1] += r[1];
            if let Some(v) = vals.as_mut() {
                add_block(v, &self.slots[k], &kk);
            }
            if self.c.friction > 0.0 {
                if let Region::Edge(_) = gp.region {
                    // Friction (edge regions only): the slip relative to the
                    // tool point the particle started the step on.
                    let q = self.c.carried(xi[i as usize], self.s.get());
                    let w = [xp[0] - q[0], xp[1] - q[1]];
                    let (rf, kf, slip) = friction_term(gp.n, gp.g, w, eps, eps, self.c.friction);
                    r_full[2 * i as usize] += rf[0];
                    r_full[2 * i as usize + 1] += rf[1];
                    // Assembled: the consistent tangent, symmetric in stick;
                    // in slip it is not (the friction force follows the
                    // normal force), and the step solves with LU.
                    if let Some(v) = vals.as_mut() {
                        add_block(v, &self.slots[k], &kf);
                        if slip {
                            self.nonsymmetric.set(true);
                        }
                    }
                }
            }
        }
        if let Some(body) = &self.c.body {
            // The tool's corners against the body's boundary segments.
            for &kv in &self.corners {
                let v = poly[kv];
                if v[0] < b[0] || v[0] > b[2] || v[1] < b[1] || v[1] > b[3] {
                    continue;
                }
                for (j, sg) in body.segments.iter().enumerate() {
                    let [pa, pb, pc] = sg.map(|i| x[i as usize]);
                    if corner_gap(v, pa, pb, pc).is_none() {
                        continue;
                    }
                    let (e, r, kk) = corner_term(v, pa, pb, eps);
                    energy += e;
                    for (m, &p) in [sg[0], sg[1]].iter().enumerate() {
                        r_full[2 * p as usize] += r[2 * m];
                        r_full[2 * p as usize + 1] += r[2 * m + 1];
                    }
                    if let Some(vv) = vals.as_mut() {
                        for (q, &idx) in self.seg_slots[j].iter().enumerate() {
                            if idx != NONE {
                                vv[idx as usize] += kk[q / 4][q % 4];
                            }
                        }
                    }
                }
            }
        }
        let ks = self.c.k_stab;
        for (k, &i) in self.stab.iter().enumerate() {
            let (xp, x0) = (x[i as usize], xi[i as usize]);
            let d = [xp[0] - x0[0], xp[1] - x0[1]];
            energy += 0.5 * ks * (d[0] * d[0] + d[1] * d[1]);
            r_full[2 * i as usize] += ks * d[0];
            r_full[2 * i as usize + 1] += ks * d[1];
            if let Some(v) = vals.as_mut() {
                add_block(v, &self.stab_slots[k], &[[ks, 0.0], [0.0, ks]]);
            }
        }
        energy
    }

    /// Sum of the stabilisation spring forces on the body, `-k_s (x - x_i)`.
    pub(crate) fn stabilisation_force(&self, xi: &[Point], x: &[Point]) -> Point {
        let mut f = [0.0; 2];
        for &i in &self.stab {
            f[0] -= self.c.k_stab * (x[i as usize][0] - xi[i as usize][0]);
            f[1] -= self.c.k_stab * (x[i as usize][1] - xi[i as usize][1]);
        }
        f
    }
}

fn add_block(vals: &mut [f64], s: &[u32; 4], k: &[[f64; 2]; 2]) {
    for (j, &idx) in s.iter().enumerate() {
        if idx != NONE {
            vals[idx as usize] += k[j / 2][j % 2];
        }
    }
}

/// Value slots of the 4x4 block of the dofs `[a_x, a_y, b_x, b_y]` (row-major;
/// NONE where a dof is eliminated). `a` and `b` share a triangle, so the
/// element pattern holds every entry.
fn segment_slots(pattern: &Pattern, eq: &[u32], a: u32, b: u32) -> [u32; 16] {
    let sym = pattern.symbolic();
    let (cp, ri) = (sym.col_ptr(), sym.row_idx());
    let dofs = [2 * a as usize, 2 * a as usize + 1, 2 * b as usize, 2 * b as usize + 1];
    let mut s = [NONE; 16];
    for i in 0..4 {
        for j in 0..4 {
            let (r, c) = (eq[dofs[i]], eq[dofs[j]]);
            if r != NONE && c != NONE {
                let (lo, hi) = (cp[c as usize], cp[c as usize + 1]);
                if let Ok(pos) = ri[lo..hi].binary_search(&(r as usize)) {
                    s[4 * i + j] = (lo + pos) as u32;
                }
            }
        }
    }
    s
}

/// Value slots of the 2x2 diagonal block of particle `i`.
fn node_slots(pattern: &Pattern, eq: &[u32], i: u32) -> [u32; 4] {
    let sym = pattern.symbolic();
    let (cp, ri) = (sym.col_ptr(), sym.row_idx());
    let mut s = [NONE; 4];
    for a in 0..2 {
        for b in 0..2 {
            let (r, c) = (eq[2 * i as usize + a], eq[2 * i as usize + b]);
            if r != NONE && c != NONE {
                let (lo, hi) = (cp[c as usize], cp[c as usize + 1]);
                if let Ok(pos) = ri[lo..hi].binary_search(&(r as usize)) {
                    s[2 * a + b] = (lo + pos) as u32;
                }
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;

    /// L-shaped (non-convex) tool: reflex vertex at (1, 1).
    const L: [Point; 6] = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]];

    #[test]
    fn gap_edge_and_vertex_regions() {
        let g = gap(&L, [0.5, 0.1]).unwrap();
        assert_eq!(g.region, Region::Edge(0));
        assert!((g.g - 0.1).abs() < 1e-15 && g.n == [0.0, -1.0]);
        // Near the reflex vertex (1,1) from inside the wedge x > 1, y > 1? No:
        // the wedge of the reflex vertex inside the L is x < 1, y < 1 near it.
        let g = gap(&L, [0.9, 0.8]).unwrap();
        assert_eq!(g.region, Region::Vertex(3));
        assert!((g.g - (0.01f64 + 0.04).sqrt()).abs() < 1e-15);
        assert!(gap(&L, [1.5, 1.5]).is_none());
        assert!(gap(&L, [-0.1, 0.5]).is_none());
        // Brute-force distance to the boundary by dense sampling.
        let mut rng = Rng(7);
        for _ in 0..200 {
            let x = [2.0 * rng.f(), 2.0 * rng.f()];
            let Some(gp) = gap(&L, x) else { continue };
            let mut d = f64::INFINITY;
            for i in 0..6 {
                let (a, b) = (L[i], L[(i + 1) % 6]);
                for k in 0..=2000 {
                    let s = k as f64 / 2000.0;
                    let p = [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])];
                    d = d.min((p[0] - x[0]).hypot(p[1] - x[1]));
                }
            }
            assert!(gp.g <= d + 1e-12 && d - gp.g < 1e-3, "x {x:?}: {} vs sampled {d}", gp.g);
            // The closest point x + g n lies on the boundary (outside shift leaves the tool).
            let out = [x[0] + (gp.g + 1e-9) * gp.n[0], x[1] + (gp.g + 1e-9) * gp.n[1]];
            assert!(!inside(&L, out));
        }
    }

    /// Residual = dE/dx and tangent = d(residual)/dx by central differences,
    /// random positions in edge and vertex regions of a non-convex tool.
    #[test]
    fn tangent_matches_finite_differences() {
        let eps = 3.7e3;
        let mut rng = Rng(11);
        let (mut n_edge, mut n_vertex) = (0, 0);
        let h = 1e-6;
        for _ in 0..4000 {
            let x = [2.0 * rng.f(), 2.0 * rng.f()];
            let (_, r, k, gp) = particle_term(&L, x, eps);
            let Some(gp) = gp else { continue };
            // Skip stencils that change region (measure-zero boundaries).
            let same = (0..2).all(|d| {
                [-h, h].iter().all(|&s| {
                    let mut y = x;
                    y[d] += s;
                    gap(&L, y).map(|q| q.region) == Some(gp.region)
                })
            });
            if !same {
                continue;
            }
            match gp.region {
                Region::Edge(_) => n_edge += 1,
                Region::Vertex(_) => n_vertex += 1,
            }
            for d in 0..2 {
                let (mut xp, mut xm) = (x, x);
                xp[d] += h;
                xm[d] -= h;
                let (ep, rp, _, _) = particle_term(&L, xp, eps);
                let (em, rm, _, _) = particle_term(&L, xm, eps);
                let fd = (ep - em) / (2.0 * h);
                assert!(
                    (fd - r[d]).abs() <= 1e-6 * eps,
                    "residual {d} at {x:?}: {} vs fd {fd}",
                    r[d]
                );
                for c in 0..2 {
                    let fdk = (rp[c] - rm[c]) / (2.0 * h);
                    assert!(
                        (fdk - k[c][d]).abs() <= 1e-6 * eps,
                        "tangent ({c},{d}) at {x:?} {:?}: {} vs fd {fdk}",
                        gp.region,
                        k[c][d]
                    );
                }
            }
            assert_eq!(k[0][1], k[1][0]);
        }
        assert!(n_edge > 500 && n_vertex > 20, "edge {n_edge} vertex {n_vertex}");
    }

    #[test]
    fn tool_pose_rotates_about_moving_centre() {
        let path = ToolPath {
            polygon: vec![[1.0, 0.0], [2.0, 0.0], [2.0, 1.0]],
            translate: [10.0, 0.0],
            rotate: std::f64::consts::FRAC_PI_2,
            about: [1.0, 0.0],
            keys: Vec::new(),
        };
        assert_eq!(path.polygon_at(0.0), path.polygon);
        let p = path.polygon_at(1.0);
        // about moves to (11, 0); (2,0) -> 90 deg about it -> (11, 1).
        assert!((p[0][0] - 11.0).abs() < 1e-14 && p[0][1].abs() < 1e-14);
        assert!((p[1][0] - 11.0).abs() < 1e-14 && (p[1][1] - 1.0).abs() < 1e-14);
        assert!((p[2][0] - 10.0).abs() < 1e-14 && (p[2][1] - 1.0).abs() < 1e-14);
        // Half-way: half the translation and half the angle.
        let q = path.place([2.0, 0.0], 0.5);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q[0] - (6.0 + s)).abs() < 1e-14 && (q[1] - s).abs() < 1e-14);
        // Travel bound holds for sampled points.
        let bound = path.max_travel(0.2, 0.3);
        for k in 0..=10 {
            let t = 0.2 + 0.01 * k as f64;
            for v in &path.polygon {
                let (a, b) = (path.place(*v, 0.2), path.place(*v, t));
                assert!((a[0] - b[0]).hypot(a[1] - b[1]) <= bound + 1e-12);
            }
        }
    }

    #[test]
    fn width_and_sub_increments() {
        let sq = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 0.25], [0.0, 0.25]];
        assert!((min_width(&sq) - 0.25).abs() < 1e-15);
        let mut c = StepContact {
            path: ToolPath {
                polygon: sq,
                translate: [0.0, -10.0],
                rotate: 0.0,
                about: [0.0, 0.0],
                keys: Vec::new(),
            },
            t0: 0.0,
            t1: 0.1,
            eps: 1.0,
            spacing: 0.5,
            k_stab: 0.0,
            friction: 0.0,
            body: None,
            corners: false,
        };
        // travel 1.0 per step, limit min(0.5 / 2, 0.25 / 4) = 0.0625 -> 16.
        assert_eq!(c.sub_increments(), 16);
        c.t1 = 0.001;
        assert_eq!(c.sub_increments(), 1);
        let b = c.swept_box();
        assert!(b[0] < 0.0 && b[2] > 1.0 && b[1] < -0.01 && b[3] > 0.25);
    }

    /// Corner against a segment: residual = dE/du and tangent = d(residual)/du
    /// by central differences at random segments and corners in the active
    /// region; the tangent is symmetric.
    #[test]
    fn corner_term_matches_finite_differences() {
        let eps = 2.9e3;
        let mut rng = Rng(23);
        let mut n = 0;
        for _ in 0..2000 {
            let (a, b, c, v, _, depth) = segment_fd::random_configuration(&mut rng);
            let Some((g, _)) = corner_gap(v, a, b, c) else { continue };
            assert!((g - depth).abs() < 1e-12, "g {g} vs depth {depth}");
            n += 1;
            let (_, r, k) = corner_term(v, a, b, eps);
            let u = [a[0], a[1], b[0], b[1]];
            segment_fd::check_term(u, r, k, eps, |u| corner_term(v, [u[0], u[1]], [u[2], u[3]], eps));
            // The forces on the segment push it out of the corner's way, into
            // the body: their sum is eps g along the inward normal.
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let l = ex.hypot(ey);
            let nin = [-ey / l, ex / l];
            let fsum = [-(r[0] + r[2]), -(r[1] + r[3])];
            assert!((fsum[0] - eps * g * nin[0]).abs() < 1e-9 * eps && (fsum[1] - eps * g * nin[1]).abs() < 1e-9 * eps);
        }
        assert!(n > 1500, "{n} active");
    }

    /// The activity of a corner: outside the body, beyond the segment's ends
    /// and outside the triangle it is inactive.
    #[test]
    fn corner_gap_activity() {
        let (a, b, c) = ([0.0, 0.0], [1.0, 0.0], [0.5, -1.0]);
        // Body on the left of a -> b is y > 0; the triangle (a, b, c) is
        // clockwise here, so use (b, a) with c below: body below.
        assert!(corner_gap([0.5, -0.1], b, a, c).is_some());
        assert!(corner_gap([0.5, 0.1], b, a, c).is_none());
        assert!(corner_gap([1.2, -0.1], b, a, c).is_none());
        assert!(corner_gap([0.05, -0.5], b, a, c).is_none()); // outside the triangle
        assert!(corner_gap([0.5, -0.1], a, b, c).is_none());
    }

    /// Regularised Coulomb: the tangent is the derivative of the residual
    /// (central differences) in stick and in slip, the force is capped at
    /// `mu_f eps g` and opposes the slip.
    #[test]
    fn friction_term_matches_finite_differences() {
        let (eps, mu_f) = (1.3e3, 0.3);
        let h = 1e-7;
        let mut rng = Rng(5);
        let (mut n_stick, mut n_slip) = (0, 0);
        for _ in 0..2000 {
            let th = 6.3 * rng.f();
            let n = [th.cos(), th.sin()];
            // The particle at x below a tool edge through the origin with normal n:
            // g = -(x . n), the slip w = x - q with a fixed tool point q.
            let x = [rng.f() - 0.5, rng.f() - 0.5];
            let q = [0.02 * (rng.f() - 0.5), 0.02 * (rng.f() - 0.5)];
            let g = -(x[0] * n[0] + x[1] * n[1]);
            if g <= 0.0 {
                continue;
            }
            let term = |x: Point| {
                let g = -(x[0] * n[0] + x[1] * n[1]);
                friction_term(n, g, [x[0] - q[0], x[1] - q[1]], eps, eps, mu_f)
            };
            let (r, k, slip) = term(x);
            let same = (0..2).all(|d| {
                [-h, h].iter().all(|&s| {
                    let mut y = x;
                    y[d] += s;
                    term(y).2 == slip
                })
            });
            if !same {
                continue;
            }
            if slip {
                n_slip += 1;
                let fr = r[0].hypot(r[1]);
                assert!((fr - mu_f * eps * g).abs() <= 1e-12 * eps);
            } else {
                n_stick += 1;
                assert!(r[0].hypot(r[1]) <= mu_f * eps * g * (1.0 + 1e-12));
            }
            // Opposes the tangential slip: force . w_t < 0, i.e. residual . w >= 0.
            let w = [x[0] - q[0], x[1] - q[1]];
            assert!(r[0] * w[0] + r[1] * w[1] >= 0.0);
            assert!((r[0] * n[0] + r[1] * n[1]).abs() < 1e-12 * eps, "tangential only");
            for d in 0..2 {
                let (mut xp, mut xm) = (x, x);
                xp[d] += h;
                xm[d] -= h;
                let (rp, rm) = (term(xp).0, term(xm).0);
                for c in 0..2 {
                    let fd = (rp[c] - rm[c]) / (2.0 * h);
                    assert!(
                        (fd - k[c][d]).abs() <= 1e-5 * eps,
                        "slip {slip} ({c},{d}): {} vs fd {fd}",
                        k[c][d]
                    );
                }
            }
        }
        assert!(n_stick > 50 && n_slip > 200, "stick {n_stick} slip {n_slip}");
    }

    /// Keyframes: the pose at each key, linear in between, held after the
    /// last; one key at t = 1 is the single-segment path bit for bit;
    /// `unplace` inverts `place`; the travel bound holds across keys.
    #[test]
    fn keyframed_path() {
        let poly = vec![[1.0, 0.0], [2.0, 0.0], [2.0, 1.0]];
        let single = ToolPath::new(poly.clone(), [0.3, -2.0], 0.7, [0.5, 0.25]);
        let one = ToolPath::keyframed(
            poly.clone(),
            [0.5, 0.25],
            vec![Keyframe {
                t: 1.0,
                translate: [0.3, -2.0],
                rotate: 0.7,
            }],
        );
        let mut rng = Rng(3);
        for _ in 0..100 {
            let t = rng.f();
            let p = [rng.f(), rng.f()];
            assert_eq!(single.place(p, t), one.place(p, t));
        }
        let keys = vec![
            Keyframe {
                t: 0.25,
                translate: [0.0, -1.0],
                rotate: 0.0,
            },
            Keyframe {
                t: 0.75,
                translate: [4.0, -1.0],
                rotate: -0.5,
            },
        ];
        let path = ToolPath::keyframed(poly.clone(), [0.0, 0.0], keys.clone());
        assert_eq!(path.pose(0.0), ([0.0, 0.0], 0.0));
        assert_eq!(path.pose(0.125), ([0.0, -0.5], 0.0));
        assert_eq!(path.pose(0.25), ([0.0, -1.0], 0.0));
        assert_eq!(path.pose(0.5), ([2.0, -1.0], -0.25));
        assert_eq!(path.pose(0.75), ([4.0, -1.0], -0.5));
        assert_eq!(path.pose(1.0), ([4.0, -1.0], -0.5));
        for _ in 0..200 {
            let t = rng.f();
            let p = [3.0 * rng.f(), 3.0 * rng.f()];
            let q = path.unplace(path.place(p, t), t);
            assert!((q[0] - p[0]).abs() < 1e-14 && (q[1] - p[1]).abs() < 1e-14);
            let (t0, t1) = (t, (t + 0.3 * rng.f()).min(1.0));
            let bound = path.max_travel(t0, t1);
            for k in 0..=20 {
                let tk = t0 + (t1 - t0) * k as f64 / 20.0;
                for v in &poly {
                    let (a, b) = (path.place(*v, t0), path.place(*v, tk));
                    assert!((a[0] - b[0]).hypot(a[1] - b[1]) <= bound + 1e-12, "t {t0}..{tk}");
                }
            }
        }
        // Travel over the plunge alone: 1.0 over [0, 0.25].
        assert!((path.max_travel(0.0, 0.25) - 1.0).abs() < 1e-15);
        assert_eq!(path.max_travel(0.8, 1.0), 0.0);
    }

    /// The boundary of a two-triangle square: four segments, body on the left;
    /// a corner inside a triangle is found, one outside is not.
    #[test]
    fn mesh_boundary_and_corner_inside() {
        let x = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let tris = [[0, 1, 2], [0, 2, 3]];
        let b = BodyBoundary::of_mesh(&x, &tris);
        assert_eq!(b.segments.len(), 4);
        for sg in &b.segments {
            let (p, q, r) = (x[sg[0] as usize], x[sg[1] as usize], x[sg[2] as usize]);
            assert!(orient(p, q, r) > 0.0);
        }
        // Clockwise input triangles give the same oriented boundary.
        let cw = BodyBoundary::of_mesh(&x, &[[0, 2, 1], [0, 3, 2]]);
        let key = |b: &BodyBoundary| {
            let mut v: Vec<[u32; 2]> = b.segments.iter().map(|s| [s[0], s[1]]).collect();
            v.sort_unstable();
            v
        };
        assert_eq!(key(&b), key(&cw));
        let wedge = vec![[0.5, 0.9], [0.7, 1.5], [0.3, 1.5]];
        assert_eq!(convex_vertices(&wedge), vec![0, 1, 2]);
        assert_eq!(corner_inside_triangle(&wedge, &x, &tris, 0.0), Some((0, 1)));
        assert_eq!(corner_inside_triangle(&wedge, &x, &tris, 0.1001), None);
        assert!(
            corner_penetration(&wedge, &x, &tris, &b) > 0.0999 && corner_penetration(&wedge, &x, &tris, &b) < 0.1001
        );
        let above = vec![[0.5, 1.1], [0.7, 1.5], [0.3, 1.5]];
        assert_eq!(corner_inside_triangle(&above, &x, &tris, 0.0), None);
        assert_eq!(corner_penetration(&above, &x, &tris, &b), 0.0);
        assert_eq!(convex_vertices(&L), vec![0, 1, 2, 4, 5]);
    }
}

/// Test helpers shared by the segment-contact terms' tests (here and in
/// `piece_contact`).
#[cfg(test)]
pub(crate) mod segment_fd {
    use crate::testing::Rng;
    use crate::Point;

    /// A random segment `a -> b` (length 0.5-1.5, within 0.3 of horizontal),
    /// the third corner `c` of its body triangle above it, and a point at
    /// the parameter `s` in `[0.05, 0.95]` along it and `depth` in `[0, 0.2)`
    /// on the body's side; returns `(a, b, c, point, s, depth)`.
    pub fn random_configuration(rng: &mut Rng) -> (Point, Point, Point, Point, f64, f64) {
        let a = [rng.f() - 0.5, rng.f() - 0.5];
        let b = [a[0] + 0.5 + rng.f(), a[1] + 0.6 * (rng.f() - 0.5)];
        let c = [0.5 * (a[0] + b[0]), a[1].max(b[1]) + 1.0];
        let s = 0.05 + 0.9 * rng.f();
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let l = ex.hypot(ey);
        let depth = 0.2 * rng.f();
        let p = [a[0] + s * ex - depth * ey / l, a[1] + s * ey + depth * ex / l];
        (a, b, c, p, s, depth)
    }

    /// The residual `r` is `dE/du` and the tangent `k` is `dr/du` of the
    /// term `at` at the dofs `u`, by central differences of step 1e-6
    /// (to `1e-6 eps` and `1e-5 eps`), and `k` is symmetric (to `1e-12 eps`).
    pub fn check_term<const N: usize>(
        u: [f64; N],
        r: [f64; N],
        k: [[f64; N]; N],
        eps: f64,
        at: impl Fn([f64; N]) -> (f64, [f64; N], [[f64; N]; N]),
    ) {
        let h = 1e-6;
        for d in 0..N {
            let (mut up, mut um) = (u, u);
            up[d] += h;
            um[d] -= h;
            let ((ep, rp, _), (em, rm, _)) = (at(up), at(um));
            let fd = (ep - em) / (2.0 * h);
            assert!((fd - r[d]).abs() <= 1e-6 * eps, "residual {d}: {} vs fd {fd}", r[d]);
            for q in 0..N {
                let fdk = (rp[q] - rm[q]) / (2.0 * h);
                assert!(
                    (fdk - k[q][d]).abs() <= 1e-5 * eps,
                    "tangent ({q},{d}): {} vs fd {fdk}",
                    k[q][d]
                );
                assert!((k[q][d] - k[d][q]).abs() <= 1e-12 * eps);
            }
        }
    }
}
