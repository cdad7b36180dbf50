//! `mesh`: the alpha-complex of the detected boundary (docs/method.md §3).

use super::detect::GeomCache;
use super::loaded::{connects_loads, geometry_error, sets_of, Loaded};
use super::report::{MeshSummary, Report, Summary};
use crate::error::{Error, Result};
use crate::geometry::alpha_shape;
use crate::geometry::delaunay::{self, GeometryError};
use crate::geometry::topology;
use crate::state::layout::Stage;
use crate::state::layout::{boundary, particles, MeshView};

/// `mesh`: the alpha-complex of the detected boundary (docs/method.md §3): Delaunay
/// triangles with circumradius `<= r`, counter-clockwise, with quality figures,
/// connected pieces, free particles and dangling segments.
///
/// Uses what `detect` left in a [`GeomCache`] when it belongs to the input's
/// positions and radius. The output knows whether its mesh still joins the
/// loads ([`connects_loads`]), so that `pfem run` and `solve` do not work it
/// out again.
pub fn run(input: Loaded, cache: &GeomCache) -> Result<(Loaded, Report)> {
    let step = input.require(&[Stage::Detect], Stage::Mesh)?;
    let (mut out, scene) = input.into_scene()?;
    let input = &out;
    let x = input.field(particles::X, 0).map_err(Error::Input)?;
    // The hash of the positions (is the boundary stale?) on the other core
    // while the complex is built; a stale boundary is reported first, as if
    // checked before.
    let (x_hash, built) = rayon::join(|| input.hash_of(&[particles::X.path]), || complex(input, &x, cache));
    if input.attr_str(boundary::GROUP, "x_hash") != Some(x_hash.as_str()) {
        return Err(Error::Input(
            "/boundary was detected on other particle positions than /particles/x (stale): run `pfem detect` again"
                .into(),
        ));
    }
    let Complex {
        r,
        segs,
        tris,
        neighbors,
        reused,
    } = built?;
    let figures = topology::triangle_figures(&x, &tris);
    let rep = topology::mesh_report_with_figures(&x, &tris, &neighbors, &figures, &segs);
    drop(neighbors);
    let area: Vec<f64> = figures.iter().map(|f| f.0).collect();
    drop(figures);
    let area_before = input
        .attr_f64(boundary::GROUP, "previous_mesh_area")
        .unwrap_or(f64::NAN);

    let piece: Vec<i64> = rep.piece.iter().map(|&p| p as i64).collect();
    let n = x.len();
    let connects = sets_of(&out, &scene, n)
        .ok()
        .map(|sets| connects_loads(&scene, &sets, n, &tris, &piece));
    MeshView {
        triangles: tris.clone(),
        piece,
        area,
        free: rep.free.iter().map(|&p| p as i64).collect(),
        dangling: rep.dangling.clone(),
        counts: [
            ("n_triangles", rep.n_triangles),
            ("n_pieces", rep.n_pieces),
            ("n_free", rep.free.len()),
            ("n_dangling", rep.dangling.len()),
            ("n_slivers", rep.n_slivers),
        ],
        figures: [
            ("min_area", rep.min_area),
            ("max_area", rep.max_area),
            ("min_angle_deg", rep.min_angle_deg),
            ("area_total", rep.total_area),
            ("area_before", area_before),
        ],
    }
    .write(&mut out);
    let report = Report {
        stage: Stage::Mesh,
        step,
        parameters: serde_json::json!({"r": r}),
        summary: Summary::Mesh(MeshSummary {
            triangles: rep.n_triangles,
            pieces: rep.n_pieces,
            free: rep.free.len(),
            dangling: rep.dangling.len(),
            slivers: rep.n_slivers,
            min_area: rep.min_area,
            max_area: rep.max_area,
            min_angle_deg: rep.min_angle_deg,
            area: rep.total_area,
            area_before,
            reused: reused.into_iter().map(String::from).collect(),
            skipped: Vec::new(),
        }),
    };
    let mut out = Loaded::output(out, scene, Stage::Mesh, step);
    out.connects = connects;
    Ok((out, report))
}

/// The alpha-complex of a detected state and what comes with it.
struct Complex {
    /// `/boundary@r`.
    r: f64,
    /// `/boundary/segments`.
    segs: Vec<[u32; 2]>,
    /// The complex's triangles, canonical, and their neighbours within it.
    tris: Vec<[u32; 3]>,
    neighbors: Vec<[u32; 3]>,
    /// What was taken from detect's [`GeomCache`].
    reused: Vec<&'static str>,
}

/// The complex of `input` (positions `x`) at its `/boundary@r` and its
/// adjacency for the pieces, through the neighbours of the Delaunay
/// triangulation: detect's (from the cache), or built here (then before its
/// canonical form: only the complex's is needed).
fn complex(input: &crate::state::State, x: &[crate::Point], cache: &GeomCache) -> Result<Complex> {
    let r = input
        .attr_f64(boundary::GROUP, "r")
        .ok_or_else(|| Error::Input("/boundary@r: missing".into()))?;
    let segs = input.field(boundary::SEGMENTS, x.len()).map_err(Error::Input)?;
    let mut reused: Vec<&'static str> = Vec::new();
    let (tris, neighbors) = match cache.triangulation_of(x) {
        Some(tri) => {
            let tris = match &cache.complex {
                Some((rc, t)) if *rc == r => {
                    reused.push("alpha-complex of detect");
                    t.clone()
                }
                _ => {
                    reused.push("triangulation of detect");
                    alpha_shape::alpha_shape_of(tri, x, r)
                        .map_err(|e| geometry_error(input, e))?
                        .triangles
                }
            };
            let neighbors = topology::complex_neighbors(tri, &tris);
            (tris, neighbors)
        }
        None => {
            if !(r.is_finite() && r > 0.0) {
                return Err(geometry_error(input, GeometryError::InvalidRadius { r }));
            }
            let u = delaunay::triangulate_unordered(x).map_err(|e| geometry_error(input, e))?;
            let inside = alpha_shape::complex_flags(&u, r).map_err(|e| geometry_error(input, e))?;
            let part = u.into_canonical_part(&inside);
            (part.triangles, part.neighbors)
        }
    };
    Ok(Complex {
        r,
        segs,
        tris,
        neighbors,
        reused,
    })
}
