//! The mutable triangulation that both paths, fresh
//! ([`crate::geometry::delaunay::triangulate`]) and warm
//! ([`crate::geometry::delaunay::retriangulate`]), work on: the tie-broken
//! Lawson flip, Lawson's algorithm and the canonical form.
//!
//! # The tie rule: a symbolic perturbation
//!
//! With four or more co-circular points (square lattices, the ring of particles
//! on a hole) the Delaunay triangulation is not unique, and a bulk construction
//! picks one depending on its insertion order. pfem makes it unique by
//! Simulation of Simplicity: point `i` is lifted to
//! `z_i = |p_i|^2 + eps_i` with `eps_0 >> eps_1 >> ... > 0` infinitesimal
//! (smallest index = largest perturbation). The in-circle determinant
//! `D = det[x_i, y_i, z_i, 1]` (rows `a, b, c, d`) is linear in the `z` column,
//! so `D(eps) = D_0 + sum_i eps_i C_i` with `C_i` the (signed) orientation of the
//! other three points. When `D_0 = 0` (four distinct co-circular points, which
//! are in strictly convex position), the sign is that of the term of the smallest
//! index `p` among `a, b, c, d`, whose cofactor is nonzero (three distinct points
//! of a circle are never collinear). Geometrically: `p` is lifted above the
//! plane through the other three lifted points, i.e. it lies *outside* their
//! (perturbed) circumcircle. Hence, for an interior edge `(a, b)` with opposite
//! vertices `c` (left) and `d` (right), with `p = min(a, b, c, d)`:
//!
//! * `incircle(a, b, c, d) > 0` (`d` strictly inside): flip;
//! * `< 0`: keep;
//! * `== 0`: the perturbed-Delaunay diagonal of the quadrilateral is the one
//!   **not** incident to `p` (the triangle of the other three has `p` outside its
//!   circle), so flip iff `p` is `a` or `b` ([`perturbed_flip`]).
//!
//! # Proof: one answer, reached from any start
//!
//! The perturbed lifted points have no four coplanar on a non-vertical plane,
//! so their lower convex hull projects to a unique triangulation of the convex
//! hull of the points that uses every point as a vertex (the perturbation is
//! infinitesimal, so no point is hidden; collinear points on a hull side stay
//! hull vertices, as in spade). Lawson's theorem holds for this lifting: a
//! triangulation of the convex hull whose interior edges are all locally
//! (perturbed-)Delaunay is that unique one, and every flip lowers the lifted
//! surface, so the flip algorithm terminates there from any start. Both paths
//! reach it:
//!
//! * fresh ([`crate::geometry::delaunay::triangulate`]): spade's bulk load (Delaunay with
//!   exact predicates, arbitrary at ties) followed by a Lawson pass over all
//!   edges; only tie edges flip, so the pass tests every edge in parallel and
//!   flips from the tie edges only (`MutTriangulation::lawson_ties`, the same
//!   flips as the sweep);
//! * warm ([`crate::geometry::delaunay::retriangulate`]): the previous step's triangulation, made valid at
//!   the new positions, followed by the same Lawson pass.
//!
//! Both then write the canonical form ([`crate::geometry::delaunay::Triangulation`]), so
//! the two results are equal as `Vec`s.
//!
//! # Permutations
//!
//! The tie-break depends on the indices, not on positions alone: the result is
//! a function of the positions and of the index order. A permutation of the
//! input gives the same triangles up to renaming iff, for every interior edge
//! of the result with a co-circular quadrilateral, the smallest index of the
//! four is still at an endpoint of the opposite diagonal after renaming (see
//! [`crate::geometry::delaunay`] for examples). Without co-circular quadruples this
//! always holds.

use rayon::prelude::*;

use super::Triangulation;
use crate::geometry::predicates::incircle_fast;
use crate::geometry::NONE;
use crate::Point;

/// The tie-broken Lawson test for the interior edge `(a, b)` of the
/// counter-clockwise triangle `(a, b, c)`, with `d` the opposite vertex of the
/// triangle on the other side: `true` if the edge must be flipped to `(c, d)`.
/// Exact `incircle`; at a tie (four co-circular points) the diagonal incident
/// to the smallest index is flipped away (module docs).
#[inline]
pub fn perturbed_flip(points: &[Point], a: u32, b: u32, c: u32, d: u32) -> bool {
    ranked_flip(points, None, a, b, c, d)
}

/// [`perturbed_flip`] on points in another numbering: `a, b, c, d` index
/// `points`, and at a tie the rule compares `rank[a], ..`, the points' indices
/// in the caller's input (`None`: the indices themselves). The fresh build
/// runs its Lawson pass in spade's vertex order (whose neighbours are close
/// in memory) with `rank` = the input index, so that it makes exactly the
/// flips of the pass in input numbering.
#[inline]
pub(super) fn ranked_flip(points: &[Point], rank: Option<&[u32]>, a: u32, b: u32, c: u32, d: u32) -> bool {
    let s = incircle_fast(
        points[a as usize],
        points[b as usize],
        points[c as usize],
        points[d as usize],
    );
    if s > 0.0 {
        true
    } else if s < 0.0 {
        false
    } else {
        let r = |v: u32| rank.map_or(v, |r| r[v as usize]);
        r(a).min(r(b)) < r(c).min(r(d))
    }
}

/// A triangulation under construction or repair: `tri[t]` counter-clockwise
/// (any rotation), `nbr[t][k]` the triangle across `(tri[t][k], tri[t][(k+1)%3])`
/// or [`NONE`]; a removed triangle has `tri[t] == [NONE; 3]` (it keeps its
/// slot, so that no index moves).
#[derive(Debug, Clone, Default)]
pub(super) struct MutTriangulation {
    pub(super) tri: Vec<[u32; 3]>,
    pub(super) nbr: Vec<[u32; 3]>,
}

impl MutTriangulation {
    /// True if triangle `t` was removed.
    #[inline]
    pub(super) fn is_removed(&self, t: usize) -> bool {
        self.tri[t][0] == NONE
    }

    /// The slot `s` of triangle `t` whose edge is `(u, v)`.
    #[inline]
    pub(super) fn slot_of(&self, t: u32, u: u32, v: u32) -> Option<usize> {
        let x = self.tri[t as usize];
        (0..3).find(|&s| x[s] == u && x[(s + 1) % 3] == v)
    }

    /// Flips edge `k` of `t` if [`perturbed_flip`] says so; pushes the four
    /// outer edges of the new quadrilateral. Returns whether it flipped.
    #[inline]
    fn try_flip(
        &mut self,
        points: &[Point],
        rank: Option<&[u32]>,
        t: u32,
        k: usize,
        stack: &mut Vec<(u32, u8)>,
    ) -> bool {
        let g = self.nbr[t as usize][k];
        if g == NONE {
            return false;
        }
        let x = self.tri[t as usize];
        let (a, b, c) = (x[k], x[(k + 1) % 3], x[(k + 2) % 3]);
        let y = self.tri[g as usize];
        let m = if y[0] == b {
            0
        } else if y[1] == b {
            1
        } else {
            2
        };
        debug_assert_eq!(y[(m + 1) % 3], a);
        let d = y[(m + 2) % 3];
        if !ranked_flip(points, rank, a, b, c, d) {
            return false;
        }
        let n_bc = self.nbr[t as usize][(k + 1) % 3];
        let n_ca = self.nbr[t as usize][(k + 2) % 3];
        let n_ad = self.nbr[g as usize][(m + 1) % 3];
        let n_db = self.nbr[g as usize][(m + 2) % 3];
        // quadrilateral a, d, b, c (ccw); new diagonal c-d
        self.tri[t as usize] = [a, d, c];
        self.nbr[t as usize] = [n_ad, g, n_ca];
        self.tri[g as usize] = [b, c, d];
        self.nbr[g as usize] = [n_bc, t, n_db];
        if n_ad != NONE {
            let s = self.slot_of(n_ad, d, a).expect("consistent neighbours");
            self.nbr[n_ad as usize][s] = t;
            stack.push((t, 0));
        }
        if n_bc != NONE {
            let s = self.slot_of(n_bc, c, b).expect("consistent neighbours");
            self.nbr[n_bc as usize][s] = g;
            stack.push((g, 0));
        }
        if n_ca != NONE {
            stack.push((t, 2));
        }
        if n_db != NONE {
            stack.push((g, 2));
        }
        true
    }

    /// Lawson's flip algorithm with [`perturbed_flip`] until every interior
    /// edge is locally (perturbed-)Delaunay. Requires an embedded triangulation
    /// (`warm.rs`, steps 4 and 5). Each interior edge is tested once by a sweep (at the
    /// lower-numbered of its two triangles); every flip pushes the four outer
    /// edges of its quadrilateral, the only edges whose test can change.
    /// Returns the number of flips.
    pub(super) fn lawson(&mut self, points: &[Point]) -> usize {
        let mut flips = 0usize;
        let mut stack: Vec<(u32, u8)> = Vec::new();
        for t in 0..self.tri.len() as u32 {
            if self.is_removed(t as usize) {
                continue;
            }
            for k in 0..3 {
                flips += self.sweep_at(points, None, t, k, &mut stack);
            }
        }
        flips
    }

    /// One position `(t, k)` of the sweep of [`MutTriangulation::lawson`]:
    /// the edge there, if `t` is its lower-numbered triangle, and the flips it
    /// starts. Returns the number of flips.
    #[inline]
    fn sweep_at(
        &mut self,
        points: &[Point],
        rank: Option<&[u32]>,
        t: u32,
        k: usize,
        stack: &mut Vec<(u32, u8)>,
    ) -> usize {
        let g = self.nbr[t as usize][k];
        if g == NONE || g < t || !self.try_flip(points, rank, t, k, stack) {
            return 0;
        }
        let mut flips = 1;
        while let Some((u, s)) = stack.pop() {
            if self.try_flip(points, rank, u, s as usize, stack) {
                flips += 1;
            }
        }
        flips
    }

    /// [`MutTriangulation::lawson`] on a Delaunay triangulation that is
    /// arbitrary only at ties (spade's), with the tie rule of [`ranked_flip`],
    /// making the same flips as the sweep. A first pass, in parallel and
    /// read-only, tests every interior edge and keeps the positions `(t, k)`
    /// of those the rule flips (in exact Delaunay input: only co-circular
    /// quadrilaterals whose diagonal the rule does not pick; none at all in
    /// general position). The sweep then visits only these positions, in the
    /// same order: at any other position it would find a locally
    /// perturbed-Delaunay edge, since the edge there is either untouched (its
    /// test unchanged, false) or was changed by a flip, and every edge a flip
    /// changes is on the stack, which is empty again before the sweep moves on.
    /// So the flips, their order and the result are those of the sweep.
    /// Requires no removed triangle. Returns the number of flips.
    pub(super) fn lawson_ties(&mut self, points: &[Point], rank: Option<&[u32]>) -> usize {
        let m = self.tri.len();
        let (tri, nbr) = (&self.tri, &self.nbr);
        let seeds: Vec<(u32, u8)> = (0..m as u32)
            .into_par_iter()
            .with_min_len(1 << 14)
            .flat_map_iter(|t| {
                (0..3u8)
                    .filter(move |&k| {
                        let g = nbr[t as usize][k as usize];
                        if g == NONE || g < t {
                            return false;
                        }
                        let x = tri[t as usize];
                        let k = k as usize;
                        let (a, b, c) = (x[k], x[(k + 1) % 3], x[(k + 2) % 3]);
                        let y = tri[g as usize];
                        let d = if y[0] != a && y[0] != b {
                            y[0]
                        } else if y[1] != a && y[1] != b {
                            y[1]
                        } else {
                            y[2]
                        };
                        ranked_flip(points, rank, a, b, c, d)
                    })
                    .map(move |k| (t, k))
            })
            .collect();
        let mut flips = 0usize;
        let mut stack: Vec<(u32, u8)> = Vec::new();
        for (t, k) in seeds {
            flips += self.sweep_at(points, rank, t, k as usize, &mut stack);
        }
        flips
    }

    /// Canonical form for `n` points, O(N): each live triangle rotated to start
    /// at its smallest index `a`; a counting sort by `a` that moves only the
    /// key `(b, t)` (second vertex, raw index) into `a`'s bucket; each bucket
    /// (a few triangles) sorted by `b`, which decides, since two
    /// counter-clockwise triangles of one triangulation never share the
    /// directed edge `a -> b`; then every triangle written once at its new
    /// position, with its neighbours renumbered. The passes read the raw
    /// triangles in their order and scatter what they write, so that a raw
    /// order that is local in space (spade's) keeps the reads in cache.
    pub(super) fn into_canonical(mut self, n: usize) -> Triangulation {
        let m = self.tri.len();
        // end[a] counts, then (prefix) starts, then (after the scatter) ends of a's bucket
        let mut end = vec![0u32; n];
        let mut live = 0usize;
        for t in 0..m {
            if self.is_removed(t) {
                continue;
            }
            let v = self.tri[t];
            live += 1;
            let k = if v[0] < v[1] && v[0] < v[2] {
                0
            } else if v[1] < v[2] {
                1
            } else {
                2
            };
            if k != 0 {
                let nb = self.nbr[t];
                self.tri[t] = [v[k], v[(k + 1) % 3], v[(k + 2) % 3]];
                self.nbr[t] = [nb[k], nb[(k + 1) % 3], nb[(k + 2) % 3]];
            }
            end[self.tri[t][0] as usize] += 1;
        }
        let mut sum = 0u32;
        for e in end.iter_mut() {
            let c = *e;
            *e = sum;
            sum += c;
        }
        let mut keys = vec![0u64; live];
        for t in 0..m {
            if self.is_removed(t) {
                continue;
            }
            let [a, b, _] = self.tri[t];
            let s = &mut end[a as usize];
            keys[*s as usize] = (u64::from(b) << 32) | t as u64;
            *s += 1;
        }
        let mut lo = 0usize;
        for &hi in &end {
            let hi = hi as usize;
            if hi - lo > 1 {
                keys[lo..hi].sort_unstable();
            }
            lo = hi;
        }
        drop(end);
        let mut newpos = vec![NONE; m];
        for (p, &k) in keys.iter().enumerate() {
            newpos[k as u32 as usize] = p as u32;
        }
        drop(keys);
        let mut triangles = vec![[0u32; 3]; live];
        let mut neighbors = vec![[0u32; 3]; live];
        for t in 0..m {
            let p = newpos[t];
            if p == NONE {
                continue;
            }
            triangles[p as usize] = self.tri[t];
            neighbors[p as usize] = self.nbr[t].map(|g| if g == NONE { NONE } else { newpos[g as usize] });
        }
        Triangulation { triangles, neighbors }
    }
}

/// Brute-force oracles of the tests of this folder: every triangulation of a
/// convex polygon, and the perturbed-Delaunay triangles found by testing every
/// triple against every point.
#[cfg(test)]
pub(super) mod oracle {
    use super::MutTriangulation;
    use crate::geometry::predicates::{incircle, orient2d};
    use crate::geometry::NONE;
    use crate::Point;

    /// A [`MutTriangulation`] from a list of ccw triangles (neighbours by brute force).
    pub fn work_of(tris: &[[u32; 3]]) -> MutTriangulation {
        let mut nbr = vec![[NONE; 3]; tris.len()];
        for (t, x) in tris.iter().enumerate() {
            for k in 0..3 {
                let (u, v) = (x[k], x[(k + 1) % 3]);
                for (g, y) in tris.iter().enumerate() {
                    if (0..3).any(|m| y[m] == v && y[(m + 1) % 3] == u) {
                        nbr[t][k] = g as u32;
                    }
                }
            }
        }
        MutTriangulation {
            tri: tris.to_vec(),
            nbr,
        }
    }

    /// All triangulations of the convex polygon `poly` (vertex indices, ccw).
    pub fn triangulations(poly: &[u32]) -> Vec<Vec<[u32; 3]>> {
        if poly.len() < 3 {
            return vec![vec![]];
        }
        let (first, last) = (poly[0], poly[poly.len() - 1]);
        let mut out = Vec::new();
        for k in 1..poly.len() - 1 {
            for l in triangulations(&poly[..=k]) {
                for r in triangulations(&poly[k..]) {
                    let mut t = vec![[first, poly[k], last]];
                    t.extend(l.iter().copied());
                    t.extend(r.iter().copied());
                    out.push(t);
                }
            }
        }
        out
    }

    /// Perturbed "d strictly inside the circle of ccw (a, b, c)", derived
    /// independently of [`super::perturbed_flip`]: at a tie the point of smallest
    /// index is lifted up by the largest amount; if it is `d`, `d` is above the
    /// plane (outside); if it is `a`, the plane tilts up at `a` by the
    /// barycentric coordinate `lambda_a(d)`, so `d` is inside iff `d` is on
    /// `a`'s side of `bc` (and likewise for `b`, `c`).
    pub fn brute_inside(p: &[Point], a: u32, b: u32, c: u32, d: u32) -> bool {
        let pp = |i: u32| p[i as usize];
        let s = incircle(pp(a), pp(b), pp(c), pp(d));
        if s != 0.0 {
            return s > 0.0;
        }
        let m = a.min(b).min(c).min(d);
        if m == d {
            false
        } else if m == a {
            orient2d(pp(b), pp(c), pp(d)) > 0.0
        } else if m == b {
            orient2d(pp(c), pp(a), pp(d)) > 0.0
        } else {
            orient2d(pp(a), pp(b), pp(d)) > 0.0
        }
    }

    /// Triangles whose circle is empty in the perturbed sense, canonical.
    pub fn brute_delaunay(p: &[Point]) -> Vec<[u32; 3]> {
        let n = p.len() as u32;
        let mut out = Vec::new();
        for a in 0..n {
            for b in a + 1..n {
                for c in a + 1..n {
                    if b == c || orient2d(p[a as usize], p[b as usize], p[c as usize]) <= 0.0 {
                        continue;
                    }
                    if (0..n).all(|d| d == a || d == b || d == c || !brute_inside(p, a, b, c, d)) {
                        out.push([a, b, c]);
                    }
                }
            }
        }
        out.sort();
        out
    }

    /// The 12 integer points of the circle x^2 + y^2 = 25, ccw from (5, 0).
    pub fn circle25() -> Vec<Point> {
        let q: [[f64; 2]; 3] = [[5.0, 0.0], [4.0, 3.0], [3.0, 4.0]];
        let mut v = Vec::new();
        for rot in 0..4 {
            for p in q {
                let r = match rot {
                    0 => p,
                    1 => [-p[1], p[0]],
                    2 => [-p[0], -p[1]],
                    _ => [p[1], -p[0]],
                };
                v.push(r);
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::oracle::{circle25, work_of};

    #[test]
    fn canonical_form_and_neighbours() {
        let p = circle25();
        // fan (0, k, k+1) is ccw; stored rotated as (k+1, 0, k)
        let fan: Vec<[u32; 3]> = (1..11u32).map(|k| [k + 1, 0, k]).collect();
        let w = work_of(&fan);
        let t = w.into_canonical(12);
        assert!(t.triangles.windows(2).all(|x| x[0] < x[1]));
        assert!(t.triangles.iter().all(|x| x[0] < x[1] && x[0] < x[2]));
        t.check(&p).unwrap();
        assert_eq!(t.triangles.len(), 10);
    }
}
