//! Delaunay triangulation of a particle set, by spade's bulk construction with
//! exact predicates, made unique at ties by a symbolic perturbation, converted
//! to a compact, canonical structure.
//!
//! # Output
//!
//! [`Triangulation`]:
//! * `triangles[t] = [a, b, c]`: indices into the input slice, counter-clockwise,
//!   rotated so that `a` is the smallest index; the list is sorted
//!   lexicographically. This canonical form depends only on the set of triangles,
//!   so the same input always gives the same triangles in the same order.
//! * `neighbors[t][k]`: the triangle across the edge
//!   `(triangles[t][k], triangles[t][(k+1) % 3])`, or [`NONE`] on the convex
//!   hull. This makes every pass over the edges O(N).
//!
//! # Ties
//!
//! With co-circular points (regular grids, rings) the Delaunay triangulation is
//! not unique. pfem picks one by Simulation of Simplicity ([`perturbed_flip`]): the
//! lifted point `i` is raised by an infinitesimal `eps_i`, larger for smaller
//! indices, and after spade's construction a Lawson pass flips every tie edge
//! to the perturbed-Delaunay diagonal (of four co-circular points, the diagonal
//! not incident to the smallest index). The result is therefore a function of
//! the positions and of the index order only, not of any construction order,
//! which lets [`retriangulate`] (the warm start from the previous
//! step) return exactly the same `Triangulation`.
//!
//! # Permutations
//!
//! Without four co-circular points the Delaunay triangulation is
//! unique and a permutation of the input gives the same triangles up to
//! renaming. With co-circular points the tie-break depends on the indices: a
//! permutation gives the same triangles up to renaming if and only if, for
//! every interior edge of the result whose quadrilateral is co-circular, the
//! point of smallest index among the four is still off that edge after the
//! renaming (then the renamed result is still locally perturbed-Delaunay, hence
//! the unique answer; otherwise that edge fails the test). On a square grid,
//! row-major, column-major and reversed numberings give the same triangles;
//! numbering each row right to left gives every cell the other diagonal.
//!
//! # Files
//!
//! The imports point one way, `mod.rs <- lawson.rs <- fresh.rs <- warm.rs`:
//! * `mod.rs`: the types ([`Triangulation`], [`GeometryError`]) and the input
//!   checks ([`validate_points`], [`find_duplicate`]);
//! * `lawson.rs`: the mutable triangulation both paths work on, the tie-broken
//!   flip ([`perturbed_flip`]), Lawson's algorithm and the canonical form, with
//!   the proof that the answer is unique;
//! * `fresh.rs`: [`triangulate`] (spade's bulk load, then the Lawson pass),
//!   and [`triangulate_unordered`], the same triangles before the canonical form;
//! * `warm.rs`: [`retriangulate`], the repair of the previous step's
//!   triangulation, its steps and why they give the fresh result.

use thiserror::Error;

use crate::geometry::predicates::{orient2d, point_in_exact_range, EXACT_MAX, EXACT_MIN};
use crate::geometry::NONE;
use crate::Point;

mod fresh;
mod lawson;
mod warm;

pub use fresh::{triangulate, triangulate_counting, triangulate_unordered, Unordered};
pub use lawson::perturbed_flip;
pub use warm::{retriangulate, Fallback, WarmReport};

/// Marks a hull edge in [`Triangulation::neighbors`]: the geometry's one
/// sentinel [`NONE`], under the name the callers of this module know.
pub use crate::geometry::NONE as NO_NEIGHBOR;

/// Invalid input to the geometric core. Indices are positions in the input slice;
/// the caller maps them to particle ids.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GeometryError {
    /// Fewer than 3 points.
    #[error("need at least 3 particles for a triangulation, got {n}")]
    TooFewPoints { n: usize },
    /// More points than `u32` indices can address.
    #[error("too many particles: {n} (at most {max})")]
    TooManyPoints { n: usize, max: usize },
    /// A NaN or infinite coordinate.
    #[error("particle {index} has a non-finite coordinate ({x}, {y})")]
    NonFinite { index: usize, x: f64, y: f64 },
    /// A coordinate outside the range where the predicates are exact.
    #[error(
        "particle {index} at ({x:e}, {y:e}) is outside the exact-arithmetic range: \
         each coordinate must be 0 or of magnitude in [{min:e}, {max:e}]",
        min = EXACT_MIN, max = EXACT_MAX
    )]
    OutOfRange { index: usize, x: f64, y: f64 },
    /// Two particles at the same position (`first < second`).
    #[error("particles {first} and {second} are at the same position ({x}, {y})")]
    Duplicate {
        first: usize,
        second: usize,
        x: f64,
        y: f64,
    },
    /// All points on one line: no triangle exists.
    #[error("all {n} particles are collinear: no triangle can be formed")]
    AllCollinear { n: usize },
    /// The alpha-shape radius `r` is not finite and positive (`alpha <= 0`).
    #[error("alpha-shape radius r = {r} must be finite and > 0 (alpha > 0)")]
    InvalidRadius { r: f64 },
}

/// A Delaunay triangulation in compact canonical form (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Triangulation {
    /// Counter-clockwise triangles, smallest index first, sorted.
    pub triangles: Vec<[u32; 3]>,
    /// `neighbors[t][k]`: triangle across edge `k` of `t`, or [`NONE`].
    pub neighbors: Vec<[u32; 3]>,
}

/// Checks a point set: at least 3 points, all coordinates finite and in the
/// exact range ([`crate::geometry::predicates::coordinate_in_exact_range`]).
/// Duplicates are checked by [`find_duplicate`] (O(N log N)), which
/// [`triangulate`] calls only when spade reports fewer vertices than points;
/// an all-collinear set is found by the triangulation itself.
pub fn validate_points(points: &[Point]) -> Result<(), GeometryError> {
    let n = points.len();
    if n < 3 {
        return Err(GeometryError::TooFewPoints { n });
    }
    // every index fits a u32 and none is the sentinel NONE
    if n > NONE as usize - 1 {
        return Err(GeometryError::TooManyPoints {
            n,
            max: NONE as usize - 1,
        });
    }
    for (index, p) in points.iter().enumerate() {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return Err(GeometryError::NonFinite {
                index,
                x: p[0],
                y: p[1],
            });
        }
        if !point_in_exact_range(*p) {
            return Err(GeometryError::OutOfRange {
                index,
                x: p[0],
                y: p[1],
            });
        }
    }
    Ok(())
}

/// The lexicographically smallest index pair `(first, second)` of coincident
/// points, if any. O(N log N).
pub fn find_duplicate(points: &[Point]) -> Option<GeometryError> {
    // -0.0 + 0.0 == +0.0: equal positions have equal bit patterns after this
    let mut keys: Vec<(u64, u64, u32)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| ((p[0] + 0.0).to_bits(), (p[1] + 0.0).to_bits(), i as u32))
        .collect();
    keys.sort_unstable();
    let mut best: Option<(usize, usize)> = None;
    for w in keys.windows(2) {
        // within a group of equal positions indices ascend, so the group's
        // smallest pair is its first two entries
        if w[0].0 == w[1].0 && w[0].1 == w[1].1 {
            let pair = (w[0].2 as usize, w[1].2 as usize);
            if best.map_or(true, |q| pair < q) {
                best = Some(pair);
            }
        }
    }
    best.map(|(first, second)| GeometryError::Duplicate {
        first,
        second,
        x: points[first][0],
        y: points[first][1],
    })
}

/// The length of the shortest edge of the triangles `tri` of `points`.
fn shortest_edge_of(tri: &[[u32; 3]], points: &[Point]) -> f64 {
    let mut best2 = f64::INFINITY;
    for t in tri {
        for k in 0..3 {
            let (a, b) = (points[t[k] as usize], points[t[(k + 1) % 3] as usize]);
            let d2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
            if d2 < best2 {
                best2 = d2;
            }
        }
    }
    best2.sqrt()
}

impl Triangulation {
    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// True if there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Shortest edge length: equals the smallest distance between two distinct
    /// points (the nearest-neighbour graph is a subgraph of the Delaunay graph).
    pub fn shortest_edge(&self, points: &[Point]) -> f64 {
        shortest_edge_of(&self.triangles, points)
    }

    /// Structural self-check: ccw triangles (exact), neighbour symmetry, every
    /// neighbour shares the edge reversed. Returns a description of the first
    /// violation.
    pub fn check(&self, points: &[Point]) -> Result<(), String> {
        for (t, tri) in self.triangles.iter().enumerate() {
            let [a, b, c] = tri.map(|i| points[i as usize]);
            if orient2d(a, b, c) <= 0.0 {
                return Err(format!("triangle {t} {tri:?} is not counter-clockwise"));
            }
            for k in 0..3 {
                let g = self.neighbors[t][k];
                if g == NONE {
                    continue;
                }
                let (u, v) = (tri[k], tri[(k + 1) % 3]);
                let other = self.triangles[g as usize];
                let m = (0..3).find(|&m| other[m] == v && other[(m + 1) % 3] == u);
                match m {
                    Some(m) if self.neighbors[g as usize][m] == t as u32 => {}
                    _ => return Err(format!("neighbour {g} of triangle {t} across edge {k} is inconsistent")),
                }
            }
        }
        Ok(())
    }
}
