//! Geometry of the particle set: exact predicates, the Delaunay triangulation
//! (fresh and warm-started), the alpha shape and the topology of its mesh.
//! Depends on nothing of the crate but [`crate::Point`].
//!
//! * [`predicates`]: every exact predicate, and the only user of the `robust` crate;
//! * [`delaunay`]: the canonical Delaunay triangulation, fresh and warm-started;
//! * [`alpha_shape`]: boundary detection on it;
//! * [`topology`]: the mesh's neighbours, pieces and quality figures;
//! * [`cut`]: the triangles a tool polygon overlaps (the tool's cut of the mesh);
//! * [`apart`]: the triangles that would weld pieces the previous mesh held apart.

pub mod alpha_shape;
pub mod apart;
pub mod cut;
pub mod delaunay;
pub mod predicates;
pub mod topology;

use crate::Point;

/// "None" in every `u32` index array of the geometry: no neighbour across an
/// edge (the convex hull, the mesh boundary), no boundary successor, a removed
/// triangle, a piece not yet labelled. No index reaches it: at most
/// `NONE - 1` points are accepted ([`delaunay::validate_points`]).
pub const NONE: u32 = u32::MAX;

/// Euclidean distance `sqrt(dx^2 + dy^2)`, evaluated in this order.
///
/// Not `dx.hypot(dy)`: the two round differently in the last bit, and results
/// defined with this formula (the empty-circle test of the pair method) must
/// stay the same bit for bit.
pub fn dist(a: Point, b: Point) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}
