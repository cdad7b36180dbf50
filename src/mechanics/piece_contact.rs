//! Frictionless contact between the pieces of a step's mesh (docs/method.md
//! §7 (contact between pieces)): the boundary particles of one piece against the boundary segments
//! of another, node-to-segment penalty in the form of the tool's corners
//! ([`crate::mechanics::contact::corner_term`]), but with all three nodes
//! moving.
//!
//! # Gap
//! A boundary segment `a -> b` of triangle `(a, b, c)` (the body on its left,
//! [`BodyBoundary`]) and a particle `p` of another piece: with `e = x_b - x_a`,
//! `w = x_p - x_a`, `l = |e|`,
//!
//! `c = e x w = (x_a x x_b) + (x_b x x_p) + (x_p x x_a)`, `g = c / l`,
//!
//! the depth of `p` behind the segment's line (into the body of the segment).
//! The pair is **active** when `p` lies in the closed triangle `(a, b, c)`
//! with `c > 0` strictly, all three signs by the exact predicate
//! [`orient2d`], and the projection `s = w.e / l^2` is in `[0, 1]`: a particle
//! that has entered the other piece through this segment. Of the active
//! pairs of a particle only the one of smallest `g` acts (a particle in a
//! triangle with two boundary edges, or on the bisector at a vertex).
//!
//! # Energy, residual, tangent
//! `E = 1/2 eps g^2` over the six dofs `u = [a_x, a_y, b_x, b_y, p_x, p_y]`:
//!
//! * `dc/dx_a = (b_y - p_y, p_x - b_x)`, `dc/dx_b = (p_y - a_y, a_x - p_x)`,
//!   `dc/dx_p = (-e_y, e_x)`; `c` is a sum of three cross products, so its
//!   Hessian is constant: the blocks `(a, b)`, `(b, p)`, `(p, a)` are
//!   `J = [[0, 1], [-1, 0]]` and their transposes `J^T` the blocks
//!   `(b, a)`, `(p, b)`, `(a, p)`;
//! * `dl/dx_b = e / l = -dl/dx_a`, `dl/dx_p = 0`;
//!   `d2l = (I - e e / l^2) / l` on the blocks `(a, a)`, `(b, b)` and minus
//!   that on `(a, b)`, `(b, a)`, zero in the rows and columns of `p`;
//! * `dg = dc / l - c dl / l^2`,
//!   `d2g = d2c / l - (dc dl + dl dc) / l^2 - c d2l / l^2 + 2 c dl dl / l^3`;
//! * residual `dE/du = eps g dg`, tangent `d2E/du2 = eps (dg dg + g d2g)`:
//!   symmetric (the Hessian of an energy), so Cholesky still applies.
//!
//! `g` is invariant under a translation of all three nodes, so the three
//! forces `-eps g dg` sum to zero: the particle and the segment carry equal
//! and opposite forces, and the particle is pushed along `-dg/dx_p =
//! (e_y, -e_x) / l`, the segment's outward normal. With the penalty of the
//! tool (`eps = 100 (lambda + 2 mu)`), a pressure `q` over the tributary
//! length `h` of a particle leaves the gap `g = q h / eps`.
//!
//! # Candidates and the pattern
//! The pairs that may become active in a step are found once, at the step's
//! start ([`PieceContact::new`]): every boundary particle against every
//! boundary segment of another piece within the particle's reach (half a
//! spacing plus twice the larger relative travel of the particle and the
//! segment's ends predicted for the step). A pair couples a particle to a
//! segment of another piece, entries the element pattern does not hold: the
//! solver builds its pattern over the triangles and the groups `[a, b, p]` of
//! [`PieceContact::pattern_groups`]. A pair the prediction missed is not
//! seen in that step (the next step finds it). The step starts with
//! [`PieceContact::sub_increments`] equal sub-increments so that no particle
//! moves more than a quarter spacing relative to a segment in one
//! sub-increment: the particle cannot pass the segment's triangle unseen.
//! Pieces are the node-connected components of the step's mesh
//! ([`particle_labels`]); with `tool.keep_apart` they are the pieces that
//! came apart and stay apart, so their boundaries face each other.
//!
//! # Self-contact (`tool.self_contact`)
//! [`PieceContact::with_self_contact`] also pairs a boundary particle `p`
//! with the boundary segments `a -> b` of its **own** piece, except its
//! neighbours: the segments of the triangle holding `p` (`p` one of `a`,
//! `b`, `c`) and every segment with an end within [`SELF_NEIGHBOUR_STEPS`]
//! (1) step of `p` along the boundary
//! ([`crate::geometry::apart::boundary_steps`], the breadth-first distance
//! over the boundary's edges): the two segments at `p` and the next one on
//! each side. Why this is enough: a pair is active only with `p` strictly
//! behind the segment's line and inside the segment's triangle, and in a
//! mesh with no inverted or overlapping triangle no particle of the piece
//! but `c` lies there (with `p = c` the closed-triangle test holds and the
//! gap would be the triangle's height), so a pair of one piece acts only
//! where the piece overlaps itself, and a boundary in tension, straight or
//! curved, never makes contact. The step beyond keeps a particle off the
//! segments next to it through a triangle inverted in a Newton iterate (the
//! element check rejects such an iterate anyway). A larger exclusion (the
//! mesh stage's 8 steps, [`crate::geometry::apart::FAR_STEPS`]) would let
//! the faces of a closed kerf overlap unresisted within 4 spacings of its
//! root (measured on the U of `tests/mechanics/contact_self.rs`: 1.3e-3
//! deep against the contact's 3.5e-6). The energy, residual and tangent are
//! those of the pairs between pieces.
//!
//! The reach of a pair of one piece is **swept**: the segment `a -> b`
//! comes within `h/2 + |d_p - d_q|` of the path `x_p -> x_p + d_p - d_q`
//! of the particle relative to one of the segment's ends `q` (a margin of
//! the travel itself: the step's motion is not the prediction; with `h/2`
//! alone the off-cut's corner at 0.125 met the clamped part 0.4 mm from
//! its predicted path, at a segment not paired, and passed into it). Not the distance within
//! `h/2 + 2 t` of pairs between pieces: the Newmark velocity of a particle
//! the blade has just moved is noise (`dt v` up to 2.9 mm against the
//! blade's 0.2 mm a step in the dynamic vertical cut at 0.125), and with
//! that reach such a particle paired with every segment of its piece within
//! twice that distance and asked for ~100 sub-increments a step
//! (docs/cutting-failures.md). The travel of these pairs is its own
//! argument, `own_travel`: the pipeline gives the previous step's increment
//! (`/particles/u_prev`, else the travel between pieces). Measured at the
//! blade's tip at 0.125: `dt v` of (0.28, -0.56) and (-0.39, 0.09) mm where
//! the same particles had moved by (-0.04, 0.07) and (0.20, -0.08) in the
//! step before: the Newmark velocity there oscillates about the motion. For the sub-increments the travel of such a
//! pair is its **approach**, `max(0, -(d_p - d_q) . n)` (`n` the segment's
//! outward unit normal, `q` its ends): faces that slide along each other,
//! or a particle that moves away from the segment's body, cannot carry it
//! into the segment's triangle; nor can a particle that starts behind the
//! segment's line (inside the piece: its path crosses the piece, not the
//! face), which counts for none. A pair within
//! [`crate::geometry::apart::FAR_STEPS`] (8) boundary steps asks for no
//! sub-increment at all: there the two faces are the sides of a notch (the
//! blade's tip between the kerf's faces, where the tool's cut removed the
//! triangles), whose particles' noisy velocities (0.2 to 0.6 mm a step
//! towards each other under the tip, measured) asked for 7 to 20
//! sub-increments a step, and every extra sub-increment moved the cut at the
//! tip (the solution with the sharp tool depends on the load path) until the
//! run's kinetic energy grew thirty-fold; the pairs still act when the faces
//! overlap, and the alpha shape may weld a notch within those steps anyway.

use crate::geometry::apart::{boundary_steps, particle_labels};
use crate::geometry::predicates::orient2d;
use crate::mechanics::assembly::{Pattern, NONE};
use crate::mechanics::contact::BodyBoundary;
use crate::Point;

/// Boundary steps within which a boundary particle's own segments are its
/// neighbours and never a self-contact pair (module doc, self-contact): the
/// segments with an end at most this many steps from the particle: the
/// two segments at a boundary particle and the next one on each side.
pub const SELF_NEIGHBOUR_STEPS: u32 = 1;

/// The distance between the segments `p -> q` and `a -> b` (0 when they
/// cross): the smallest of the four end-to-segment distances otherwise.
fn segment_distance(p: Point, q: Point, a: Point, b: Point) -> f64 {
    let cross = |o: Point, u: Point, v: Point| (u[0] - o[0]) * (v[1] - o[1]) - (u[1] - o[1]) * (v[0] - o[0]);
    let (d1, d2, d3, d4) = (cross(a, b, p), cross(a, b, q), cross(p, q, a), cross(p, q, b));
    if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
        return 0.0;
    }
    let to_segment = |v: Point, s0: Point, s1: Point| {
        let (ex, ey) = (s1[0] - s0[0], s1[1] - s0[1]);
        let l2 = ex * ex + ey * ey;
        let t = if l2 > 0.0 {
            (((v[0] - s0[0]) * ex + (v[1] - s0[1]) * ey) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (s0[0] + t * ex - v[0]).hypot(s0[1] + t * ey - v[1])
    };
    to_segment(p, a, b)
        .min(to_segment(q, a, b))
        .min(to_segment(a, p, q))
        .min(to_segment(b, p, q))
}

/// The gap of particle `p` against the segment `a -> b` of triangle
/// `(a, b, c)` (body on the left) and the projection `s`: `Some((g, s))` when
/// active (module doc), else `None`.
pub fn node_segment_gap(p: Point, a: Point, b: Point, c: Point) -> Option<(f64, f64)> {
    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
    let l2 = ex * ex + ey * ey;
    if l2.is_nan() || l2 <= 0.0 {
        return None;
    }
    if !(orient2d(a, b, p) > 0.0 && orient2d(b, c, p) >= 0.0 && orient2d(c, a, p) >= 0.0) {
        return None;
    }
    let s = ((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / l2;
    let g = (ex * (p[1] - a[1]) - ey * (p[0] - a[0])) / l2.sqrt();
    ((0.0..=1.0).contains(&s) && g > 0.0).then_some((g, s))
}

/// Energy `1/2 eps g^2`, residual `dE/du` and tangent `d2E/du2` of particle
/// `x_p` against the segment `x_a -> x_b`, dofs `[a_x, a_y, b_x, b_y, p_x,
/// p_y]` (module doc for the equations).
pub fn node_segment_term(xp: Point, xa: Point, xb: Point, eps: f64) -> (f64, [f64; 6], [[f64; 6]; 6]) {
    let e = [xb[0] - xa[0], xb[1] - xa[1]];
    let w = [xp[0] - xa[0], xp[1] - xa[1]];
    let l = e[0].hypot(e[1]);
    let c = e[0] * w[1] - e[1] * w[0];
    let dc = [xb[1] - xp[1], xp[0] - xb[0], xp[1] - xa[1], xa[0] - xp[0], -e[1], e[0]];
    let dl = [-e[0] / l, -e[1] / l, e[0] / l, e[1] / l, 0.0, 0.0];
    // d2c: J on the blocks (a, b), (b, p), (p, a); J^T on their transposes.
    let mut d2c = [[0.0; 6]; 6];
    for (u, v) in [(0, 2), (2, 4), (4, 0)] {
        d2c[u][v + 1] = 1.0;
        d2c[u + 1][v] = -1.0;
        d2c[v + 1][u] = 1.0;
        d2c[v][u + 1] = -1.0;
    }
    crate::mechanics::contact::gap_penalty(eps, e, l, c, dc, dl, d2c)
}

/// Contact between the pieces of one step's mesh: the candidate pairs and
/// the penalty (module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct PieceContact {
    /// Nodal penalty `eps` (the tool's, force per thickness per unit penetration).
    pub eps: f64,
    /// Candidate pairs `[p, a, b, c]`: particle `p` against the segment
    /// `a -> b` of triangle `(a, b, c)`, sorted by `p`.
    pub pairs: Vec<[u32; 4]>,
    /// Equal sub-increments the relative travel needs (>= 1).
    pub sub_increments: u32,
}

/// The contact state of the pieces at some positions ([`PieceContact::state`]).
#[derive(Clone, Debug, PartialEq)]
pub struct PieceContactState {
    /// Particles in contact with another piece.
    pub n_active: usize,
    /// Largest gap (penetration of a particle into another piece).
    pub max_penetration: f64,
    /// Contact force on each particle (`-eps g dg` of its pair on all three nodes).
    pub force: Vec<Point>,
}

impl PieceContact {
    /// The pairs of the mesh `triangles` at the step-start positions `xi`:
    /// each boundary particle against the boundary segments of the other
    /// pieces within `h/2 + 2 t` of it, `t` the larger of `|d_p - d_a|`,
    /// `|d_p - d_b|` with `d` the displacement `travel` predicted for the
    /// step (e.g. `dt v + dt^2/2 a`, or the previous step's increment);
    /// `sub_increments = ceil(t_max / (h/4))` over the pairs, in `[1, 1024]`.
    pub fn new(xi: &[Point], triangles: &[[u32; 3]], eps: f64, h: f64, travel: &[Point]) -> PieceContact {
        Self::build(xi, triangles, eps, h, travel, None)
    }

    /// [`PieceContact::new`] with the pairs of each piece with itself as
    /// well (module doc, self-contact): a boundary particle against the
    /// boundary segments of its own piece that are not its neighbours, with
    /// the travel `own_travel` predicted for those pairs (module doc: the
    /// previous step's increment in a dynamic step, not `dt v`).
    pub fn with_self_contact(
        xi: &[Point],
        triangles: &[[u32; 3]],
        eps: f64,
        h: f64,
        travel: &[Point],
        own_travel: &[Point],
    ) -> PieceContact {
        Self::build(xi, triangles, eps, h, travel, Some(own_travel))
    }

    fn build(
        xi: &[Point],
        triangles: &[[u32; 3]],
        eps: f64,
        h: f64,
        travel: &[Point],
        own_travel: Option<&[Point]>,
    ) -> PieceContact {
        let self_contact = own_travel.is_some();
        let own_travel = own_travel.unwrap_or(travel);
        let n = xi.len();
        let label = particle_labels(n, triangles);
        let body = BodyBoundary::of_mesh(xi, triangles);
        let mut on_boundary = vec![false; n];
        for s in &body.segments {
            on_boundary[s[0] as usize] = true;
            on_boundary[s[1] as usize] = true;
        }
        let particles: Vec<u32> = (0..n as u32).filter(|&i| on_boundary[i as usize]).collect();
        let near = self_contact.then(|| {
            let edges: Vec<[u32; 2]> = body.segments.iter().map(|s| [s[0], s[1]]).collect();
            (
                boundary_steps(n, &edges, SELF_NEIGHBOUR_STEPS),
                boundary_steps(n, &edges, crate::geometry::apart::FAR_STEPS),
            )
        });
        let dist = |p: Point, q: Point| (p[0] - q[0]).hypot(p[1] - q[1]);
        let t_max = travel
            .iter()
            .chain(if self_contact { own_travel } else { &[] })
            .map(|d| d[0].hypot(d[1]))
            .fold(0.0, f64::max);
        let mut pairs = Vec::new();
        let mut worst: f64 = 0.0;
        for s in &body.segments {
            let (a, b) = (xi[s[0] as usize], xi[s[1] as usize]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let l2 = ex * ex + ey * ey;
            let grow = 0.5 * h + 4.0 * t_max;
            let bb = [
                a[0].min(b[0]) - grow,
                a[1].min(b[1]) - grow,
                a[0].max(b[0]) + grow,
                a[1].max(b[1]) + grow,
            ];
            for &p in &particles {
                let own = label[p as usize] == label[s[0] as usize];
                let mut far = true;
                if own {
                    let Some((near, within)) = &near else { continue };
                    let has = |v: &Vec<Vec<u32>>| {
                        let v = &v[p as usize];
                        v.binary_search(&s[0]).is_ok() || v.binary_search(&s[1]).is_ok()
                    };
                    if s.contains(&p) || has(near) {
                        continue;
                    }
                    far = !has(within);
                }
                let x = xi[p as usize];
                if x[0] < bb[0] || x[0] > bb[2] || x[1] < bb[1] || x[1] > bb[3] {
                    continue;
                }
                let t = [s[0], s[1]]
                    .iter()
                    .map(|&q| dist(travel[p as usize], travel[q as usize]))
                    .fold(0.0, f64::max);
                let sp = (((x[0] - a[0]) * ex + (x[1] - a[1]) * ey) / l2).clamp(0.0, 1.0);
                let d = dist(x, [a[0] + sp * ex, a[1] + sp * ey]);
                let reach = if own {
                    // The swept reach of a pair of one piece (module doc, self-contact).
                    let dp = own_travel[p as usize];
                    [s[0], s[1]].iter().any(|&q| {
                        let dq = own_travel[q as usize];
                        let end = [x[0] + dp[0] - dq[0], x[1] + dp[1] - dq[1]];
                        segment_distance(x, end, a, b) <= 0.5 * h + dist(dp, dq)
                    })
                } else {
                    d <= 0.5 * h + 2.0 * t
                };
                if reach {
                    pairs.push([p, s[0], s[1], s[2]]);
                    worst = worst.max(if !far {
                        // Near a notch's root: no sub-increments (module doc, self-contact).
                        0.0
                    } else if own && ex * (x[1] - a[1]) - ey * (x[0] - a[0]) > 0.0 {
                        // Behind the segment's line already: moving in from inside.
                        0.0
                    } else if own {
                        // The normal part of the relative travel (module doc, self-contact).
                        let l = l2.sqrt();
                        [s[0], s[1]]
                            .iter()
                            .map(|&q| {
                                let (dp, dq) = (own_travel[p as usize], own_travel[q as usize]);
                                // Against the outward normal (ey, -ex) / l: towards the body.
                                (-((dp[0] - dq[0]) * ey - (dp[1] - dq[1]) * ex) / l).max(0.0)
                            })
                            .fold(0.0, f64::max)
                    } else {
                        t
                    });
                }
            }
        }
        pairs.sort_unstable();
        let sub_increments = if pairs.is_empty() || worst <= 0.25 * h {
            1
        } else {
            ((worst / (0.25 * h)).ceil() as u32).clamp(1, 1024)
        };
        PieceContact {
            eps,
            pairs,
            sub_increments,
        }
    }

    /// The groups `[a, b, p]` of the pairs, for the assembly pattern (each
    /// couples the three particles' dofs).
    pub fn pattern_groups(&self) -> Vec<[u32; 3]> {
        self.pairs.iter().map(|q| [q[1], q[2], q[0]]).collect()
    }

    /// The ranges of [`PieceContact::pairs`] with one particle each.
    fn runs(&self) -> Vec<(usize, usize)> {
        let mut runs = Vec::new();
        let mut i = 0;
        while i < self.pairs.len() {
            let mut j = i + 1;
            while j < self.pairs.len() && self.pairs[j][0] == self.pairs[i][0] {
                j += 1;
            }
            runs.push((i, j));
            i = j;
        }
        runs
    }

    /// The acting pair of a run at positions `x`: the active one of
    /// smallest gap.
    fn acting(&self, run: (usize, usize), x: &[Point]) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        for k in run.0..run.1 {
            let [p, a, b, c] = self.pairs[k].map(|i| x[i as usize]);
            if let Some((g, _)) = node_segment_gap(p, a, b, c) {
                if best.map_or(true, |(_, bg)| g < bg) {
                    best = Some((k, g));
                }
            }
        }
        best
    }

    /// The contact state at positions `x`: active particles, the largest
    /// gap and the force on every particle.
    pub fn state(&self, x: &[Point]) -> PieceContactState {
        let mut force = vec![[0.0; 2]; x.len()];
        let (mut n_active, mut max_penetration) = (0, 0.0f64);
        for run in self.runs() {
            let Some((k, g)) = self.acting(run, x) else { continue };
            let [p, a, b, _] = self.pairs[k];
            let (_, r, _) = node_segment_term(x[p as usize], x[a as usize], x[b as usize], self.eps);
            for (m, &q) in [a, b, p].iter().enumerate() {
                force[q as usize][0] -= r[2 * m];
                force[q as usize][1] -= r[2 * m + 1];
            }
            n_active += 1;
            max_penetration = max_penetration.max(g);
        }
        PieceContactState {
            n_active,
            max_penetration,
            force,
        }
    }
}

/// The term of [`PieceContact`] inside the Newton iteration
/// ([`crate::mechanics::newton`]): the runs of pairs per particle and the
/// value slots of each pair's 6x6 block.
pub(crate) struct PieceTerm<'a> {
    c: &'a PieceContact,
    runs: Vec<(usize, usize)>,
    /// Value slots of `[a_x, a_y, b_x, b_y, p_x, p_y]^2` per pair (row-major; NONE if eliminated).
    slots: Vec<[u32; 36]>,
}

impl<'a> PieceTerm<'a> {
    /// The term of `c` on `pattern` (built over the triangles and
    /// [`PieceContact::pattern_groups`]) with the equation numbering `eq`.
    pub(crate) fn new(c: &'a PieceContact, pattern: &Pattern, eq: &[u32]) -> PieceTerm<'a> {
        let sym = pattern.symbolic();
        let (cp, ri) = (sym.col_ptr(), sym.row_idx());
        let slots = c
            .pairs
            .iter()
            .map(|q| {
                let nodes = [q[1], q[2], q[0]];
                let mut s = [NONE; 36];
                for i in 0..6 {
                    for j in 0..6 {
                        let (r, col) = (
                            eq[2 * nodes[i / 2] as usize + i % 2],
                            eq[2 * nodes[j / 2] as usize + j % 2],
                        );
                        if r != NONE && col != NONE {
                            let (lo, hi) = (cp[col as usize], cp[col as usize + 1]);
                            if let Ok(pos) = ri[lo..hi].binary_search(&(r as usize)) {
                                s[6 * i + j] = (lo + pos) as u32;
                            }
                        }
                    }
                }
                s
            })
            .collect();
        PieceTerm {
            c,
            runs: c.runs(),
            slots,
        }
    }

    /// Adds the residual and the tangent of the acting pairs at `x`; returns the energy.
    pub(crate) fn add(&self, x: &[Point], r_full: &mut [f64], mut vals: Option<&mut [f64]>) -> f64 {
        let mut energy = 0.0;
        for &run in &self.runs {
            let Some((k, _)) = self.c.acting(run, x) else { continue };
            let [p, a, b, _] = self.c.pairs[k];
            let (e, r, kk) = node_segment_term(x[p as usize], x[a as usize], x[b as usize], self.c.eps);
            energy += e;
            for (m, &q) in [a, b, p].iter().enumerate() {
                r_full[2 * q as usize] += r[2 * m];
                r_full[2 * q as usize + 1] += r[2 * m + 1];
            }
            if let Some(v) = vals.as_mut() {
                for (i, &idx) in self.slots[k].iter().enumerate() {
                    if idx != NONE {
                        v[idx as usize] += kk[i / 6][i % 6];
                    }
                }
            }
        }
        energy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::apart::boundary_steps;
    use crate::mechanics::contact::segment_fd;
    use crate::testing::Rng;

    /// Residual = dE/du and tangent = d(residual)/du by central differences
    /// at random active configurations; the tangent is symmetric and the
    /// forces sum to zero (equal and opposite on particle and segment).
    #[test]
    fn node_segment_term_matches_finite_differences() {
        let eps = 3.1e3;
        let mut rng = Rng(41);
        let mut n = 0;
        for _ in 0..2000 {
            let (a, b, c, p, s, depth) = segment_fd::random_configuration(&mut rng);
            let Some((g, gs)) = node_segment_gap(p, a, b, c) else {
                continue;
            };
            assert!(
                (g - depth).abs() < 1e-12 && (gs - s).abs() < 1e-12,
                "g {g} vs {depth}, s {gs} vs {s}"
            );
            n += 1;
            let (e, r, k) = node_segment_term(p, a, b, eps);
            assert!((e - 0.5 * eps * g * g).abs() <= 1e-12 * eps);
            let u = [a[0], a[1], b[0], b[1], p[0], p[1]];
            segment_fd::check_term(u, r, k, eps, |u| {
                node_segment_term([u[4], u[5]], [u[0], u[1]], [u[2], u[3]], eps)
            });
            for comp in 0..2 {
                let sum = r[comp] + r[2 + comp] + r[4 + comp];
                assert!(sum.abs() < 1e-12 * eps, "forces sum to {sum}");
            }
            // The particle is pushed out along the segment's outward normal by eps g.
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let l = ex.hypot(ey);
            let nout = [ey / l, -ex / l];
            assert!((-r[4] - eps * g * nout[0]).abs() < 1e-9 * eps && (-r[5] - eps * g * nout[1]).abs() < 1e-9 * eps);
        }
        assert!(n > 1500, "{n} active");
    }

    /// Inactive outside the body of the segment, beyond its triangle and
    /// outside `[0, 1]`; active on the closed triangle's other edges.
    #[test]
    fn node_segment_gap_activity() {
        // Segment (0,0) -> (1,0) with the body above: triangle (a, b, c) counter-clockwise.
        let (a, b, c) = ([0.0, 0.0], [1.0, 0.0], [0.0, 1.0]);
        assert!(node_segment_gap([0.5, 0.1], a, b, c).is_some());
        assert!(node_segment_gap([0.5, -0.1], a, b, c).is_none(), "outside the body");
        assert!(node_segment_gap([0.5, 0.0], a, b, c).is_none(), "on the segment: g = 0");
        assert!(
            node_segment_gap([0.9, 0.2], a, b, c).is_none(),
            "beyond the triangle's edge b -> c"
        );
        assert!(
            node_segment_gap([0.0, 0.1], a, b, c).is_some(),
            "on edge c -> a (closed), s = 0"
        );
        assert!(node_segment_gap([-0.01, 0.1], a, b, c).is_none(), "s < 0");
        assert!(node_segment_gap([0.5, 0.5], a, b, c).is_some(), "on edge b -> c");
        assert!(node_segment_gap([0.5, 0.1], a, a, c).is_none(), "degenerate segment");
    }

    /// Self-contact's pairs on one block (a 12 x 4 lattice of spacing h,
    /// two triangles a cell; 32 boundary steps around). Still: no pair (no
    /// segment within h/2 of a particle more than one step away). With the top
    /// row's particles predicted to travel down through the block: pairs of
    /// the piece with itself (none without the switch), each a top particle
    /// against a bottom segment or the reverse (the travel is relative), none within 8 boundary steps or on the
    /// segment's triangle, and no sub-increment (the paths cross the block
    /// from inside); none active at the lattice's positions, nor after
    /// a rigid turn. A particle predicted to travel far along the top face
    /// (the noise of a Newmark velocity) asks for no sub-increment (its
    /// travel is along the segments its path meets).
    #[test]
    fn self_pairs_skip_the_neighbours() {
        let h = 0.25;
        let (nx, ny) = (12usize, 4usize);
        let x: Vec<Point> = (0..=ny)
            .flat_map(|j| (0..=nx).map(move |i| [i as f64 * h, j as f64 * h]))
            .collect();
        let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
        let mut tris = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        let still = vec![[0.0; 2]; x.len()];
        assert!(PieceContact::with_self_contact(&x, &tris, 1.0, h, &still, &still)
            .pairs
            .is_empty());
        let top = |i: u32| x[i as usize][1] == ny as f64 * h;
        let bottom = |i: u32| x[i as usize][1] == 0.0;
        let travel: Vec<Point> = (0..x.len() as u32)
            .map(|i| if top(i) { [0.0, -1.2] } else { [0.0, 0.0] })
            .collect();
        assert!(PieceContact::new(&x, &tris, 1.0, h, &travel).pairs.is_empty());
        let pc = PieceContact::with_self_contact(&x, &tris, 1.0, h, &still, &travel);
        assert!(pc.pairs.len() >= 5, "{} pairs", pc.pairs.len());
        let body = BodyBoundary::of_mesh(&x, &tris);
        let edges: Vec<[u32; 2]> = body.segments.iter().map(|s| [s[0], s[1]]).collect();
        let near = boundary_steps(x.len(), &edges, SELF_NEIGHBOUR_STEPS);
        for q in &pc.pairs {
            let [p, a, b, c] = *q;
            assert!(p != a && p != b && p != c, "{q:?}");
            assert!(
                !near[p as usize].contains(&a) && !near[p as usize].contains(&b),
                "{q:?}"
            );
        }
        let across =
            |q: &&[u32; 4]| (top(q[0]) && bottom(q[1]) && bottom(q[2])) || (bottom(q[0]) && top(q[1]) && top(q[2]));
        assert!(pc.pairs.iter().filter(across).count() >= 5);
        // Every path runs through the block from inside: no approach from
        // outside, no sub-increment.
        assert_eq!(pc.sub_increments, 1);
        assert_eq!(pc.state(&x).n_active, 0);
        let (co, si) = (40f64.to_radians().cos(), 40f64.to_radians().sin());
        let turned: Vec<Point> = x
            .iter()
            .map(|p| [co * p[0] - si * p[1] + 3.0, si * p[0] + co * p[1]])
            .collect();
        assert_eq!(pc.state(&turned).n_active, 0);
        let mut noise = still.clone();
        noise[id(6, ny) as usize] = [2.9, 0.0];
        let along = PieceContact::with_self_contact(&x, &tris, 1.0, h, &still, &noise);
        assert_eq!(along.sub_increments, 1);
    }

    /// The term of a pair of one piece is the same function as between
    /// pieces: at the pairs of the folded lattice (the top row pushed down
    /// through the row below it) the active pairs' residual and tangent match
    /// central differences.
    #[test]
    fn self_pair_term_matches_finite_differences() {
        let h = 1.0;
        // A strip 14 long, 2 high, its top-right particle predicted to travel
        // back over the strip's top and put there, at (1.6, 1.85), inside a
        // triangle of the top face 12 boundary steps away.
        let mut x: Vec<Point> = (0..=2)
            .flat_map(|j| (0..=14).map(move |i| [i as f64 * h, j as f64 * h]))
            .collect();
        let id = |i: usize, j: usize| (j * 15 + i) as u32;
        let mut tris = Vec::new();
        for j in 0..2 {
            for i in 0..14 {
                tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        let mut travel = vec![[0.0; 2]; x.len()];
        travel[id(14, 2) as usize] = [-12.4, -0.15];
        let pc_wide = PieceContact::with_self_contact(&x, &tris, 1.0, 0.5 * h, &travel, &travel);
        x[id(14, 2) as usize] = [1.6, 1.85];
        let eps = 7.0e2;
        let mut n = 0;
        for q in &pc_wide.pairs {
            let [p, a, b, c] = q.map(|i| x[i as usize]);
            if node_segment_gap(p, a, b, c).is_none() {
                continue;
            }
            n += 1;
            let (_, r, k) = node_segment_term(p, a, b, eps);
            let u = [a[0], a[1], b[0], b[1], p[0], p[1]];
            segment_fd::check_term(u, r, k, eps, |u| {
                node_segment_term([u[4], u[5]], [u[0], u[1]], [u[2], u[3]], eps)
            });
        }
        assert!(n >= 1, "the folded particle is in a triangle of its own piece");
        // It approaches the top face from outside by 0.15: 2 sub-increments of
        // a quarter of the spacing 0.5 given to the search.
        assert_eq!(pc_wide.sub_increments, 2);
        assert!(PieceContact { eps, ..pc_wide }.state(&x).n_active >= 1);
    }

    /// A unit square beside a taller one with a gap: the pairs join
    /// particles of one to segments of the other only, within the reach; the
    /// travel widens the reach and sets the sub-increments; pressed into
    /// each other, the forces are equal and opposite.
    #[test]
    fn candidate_pairs_between_pieces() {
        // Square A [0,1]^2 (particles 0..4), B [1.1, 2.1] x [-0.5, 1.5] (4..8).
        let xi = [
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [1.1, -0.5],
            [2.1, -0.5],
            [2.1, 1.5],
            [1.1, 1.5],
        ];
        let tris = [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
        let still = [[0.0; 2]; 8];
        let pc = PieceContact::new(&xi, &tris, 1.0, 0.25, &still);
        // Reach h/2 = 0.125: A's particles 1, 2 against B's left side 7 -> 4 only.
        assert_eq!(pc.pairs, vec![[1, 7, 4, 6], [2, 7, 4, 6]]);
        assert_eq!(pc.sub_increments, 1);
        assert_eq!(pc.pattern_groups(), vec![[7, 4, 1], [7, 4, 2]]);
        assert!(pc.state(&xi).n_active == 0);
        // A moving right by 0.3 and B still: the reach 0.125 + 0.6 takes in
        // more pairs (all between the pieces); 0.3 / 0.0625 -> 5 sub-increments.
        let mut travel = still;
        for t in travel.iter_mut().take(4) {
            *t = [0.3, 0.0];
        }
        let wide = PieceContact::new(&xi, &tris, 1.0, 0.25, &travel);
        assert_eq!(wide.sub_increments, 5);
        assert!(wide.pairs.len() > 4);
        assert!(wide.pairs.iter().all(|q| (q[0] < 4) != (q[1] < 4)), "{:?}", wide.pairs);
        // A moved into B by 0.05: its particles 1, 2 are in B, B's corners are outside A.
        let mut x = xi;
        for p in x.iter_mut().take(4) {
            p[0] += 0.15;
        }
        let st = PieceContact::new(&xi, &tris, 2.0, 0.25, &still).state(&x);
        assert_eq!(st.n_active, 2);
        assert!((st.max_penetration - 0.05).abs() < 1e-12);
        let total: Point = st.force.iter().fold([0.0; 2], |s, f| [s[0] + f[0], s[1] + f[1]]);
        assert!(total[0].abs() < 1e-12 && total[1].abs() < 1e-12);
        let on_a: f64 = st.force[..4].iter().map(|f| f[0]).sum();
        assert!(
            (on_a + 2.0 * 2.0 * 0.05).abs() < 1e-12,
            "A pushed back by 2 eps g: {on_a}"
        );
    }
}
