//! `mesh`: the alpha-complex of the detected boundary (docs/method.md §3).

use super::detect::GeomCache;
use super::loaded::{connects_loads, geometry_error, sets_of, Loaded};
use super::report::{MeshSummary, Report, Summary};
use crate::error::{Error, Result};
use crate::geometry::alpha_shape;
use crate::geometry::apart;
use crate::geometry::cut;
use crate::geometry::delaunay::{self, GeometryError};
use crate::geometry::topology;
use crate::geometry::NONE;
use crate::scene::Scene;
use crate::state::layout::Stage;
use crate::state::layout::{boundary, mesh, particles, MeshView};
use crate::state::{Attr, State};
use crate::Point;

/// `mesh`: the alpha-complex of the detected boundary (docs/method.md §3): Delaunay
/// triangles with circumradius `<= r`, counter-clockwise, with quality figures,
/// connected pieces, free particles and dangling segments. With a `[tool]`
/// and `tool.cut = true`, the triangles that overlap the tool polygon at the step's start are not
/// part of the mesh (`tool_cut`).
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
    let (tris, neighbors, cut_off) = tool_cut(&scene, step as u32, &x, tris, neighbors)?;
    let (tris, neighbors, kept_apart) = keep_apart(input, &scene, x.len(), tris, neighbors)?;
    let (tris, neighbors, kept_apart) = self_apart(input, x.len(), tris, neighbors, kept_apart)?;
    let released = release(input, x.len(), &tris)?;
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
        tool_cut: cut_off.clone(),
    }
    .write(&mut out);
    if let Some(welds) = &kept_apart {
        out.set_index_rows(mesh::KEPT_APART.path, welds);
        out.set_attr(mesh::GROUP, mesh::N_KEPT_APART, Attr::I64(welds.len() as i64));
    }
    out.remove_group(boundary::SELF_APART.path);
    if let Some(v) = &released {
        out.set_points(particles::V.path, v);
        out.remove_group(boundary::V_MATERIAL.path);
    }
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
            tool_cut: cut_off.as_ref().map(Vec::len),
            kept_apart: kept_apart.as_ref().map(Vec::len),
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

/// The kept triangles, their neighbours within the kept set and, with a
/// tool, the removed triangles ([`tool_cut`]).
type Cut = (Vec<[u32; 3]>, Vec<[u32; 3]>, Option<Vec<[u32; 3]>>);

/// The tool's cut of the mesh (docs/method.md §3): with a `[tool]` and
/// `tool.cut = true`, the
/// triangles of the alpha-complex that the tool polygon at the start of load
/// step `step` occupies (the pose of load factor `(step - 1) / count`,
/// [`super::tool::start_polygon`]; the particles are at the step's start,
/// `x`) are removed: those holding a tool corner strictly inside and those
/// whose interior meets the tool eroded by `delta = `[`super::tool::CUT_TOLERANCE`]` h`
/// (`h` the spacing, or the median edge length), the contact's tolerance
/// on penetration ([`cut`]); with `tool.cutting_corners` also those whose
/// interior the path of each listed corner over the step crosses
/// ([`super::tool::corner_paths`] of the point `delta` inside the corner,
/// rectangles of half-width `delta / 4`, [`cut::CutShape::of_paths`]: the
/// tip's path, docs/method.md §3). So the mesh the step solves on is outside the
/// tool, every tool corner lies on or outside its boundary, and the edges of
/// the removed triangles that no kept triangle shares are boundary edges of
/// the mesh (the contact's segments, docs/method.md §7). The tests are exact
/// ([`cut::overlapping`]). Returns the kept triangles (in their order),
/// their `neighbors` renumbered to the kept set (a removed neighbour becomes
/// [`NONE`]) and the removed ones; without a tool or the switch `tris` and
/// `neighbors` as they are and `None` (the mesh is then the alpha-complex,
/// bit for bit).
fn tool_cut(scene: &Scene, step: u32, x: &[Point], tris: Vec<[u32; 3]>, neighbors: Vec<[u32; 3]>) -> Result<Cut> {
    let Some(tool) = scene.tool.as_ref().filter(|t| t.cut) else {
        return Ok((tris, neighbors, None));
    };
    let poly = super::tool::start_polygon(tool, step, scene.steps.count);
    let h = scene
        .particles
        .spacing
        .unwrap_or_else(|| crate::mechanics::contact::median_edge_length(x, &tris));
    let mut shape = cut::CutShape::new(&poly, super::tool::CUT_TOLERANCE * h).ok_or_else(|| {
        Error::Input(format!(
            "tool.polygon at the start of step {step} is not a simple counter-clockwise polygon (no ear to split it into convex pieces)"
        ))
    })?;
    // The cutting corners' paths: more convex pieces no triangle may overlap.
    let paths = super::tool::corner_paths(tool, step, scene.steps.count, super::tool::CUT_TOLERANCE * h);
    shape
        .eroded
        .extend(cut::CutShape::of_paths(&paths, 0.25 * super::tool::CUT_TOLERANCE * h).eroded);
    let over = cut::overlapping(x, &tris, &shape);
    let (kept, kept_neighbors, removed) = remove_flagged(tris, &neighbors, &over);
    Ok((kept, kept_neighbors, Some(removed)))
}

/// Material that separated stays separated (docs/method.md §7 (pieces stay apart)): with a
/// `[tool]` and `tool.keep_apart = true`, the triangles of the complex whose
/// particles carry different labels of the mesh the step starts from
/// (`/boundary/piece_before`, written by detect: the previous mesh's
/// connected pieces, a free particle a label of its own) are removed
/// ([`apart::welding`]), so pieces that came apart are not meshed into one
/// another again and a free particle stays free. Returns the kept triangles,
/// their neighbours renumbered and the removed ones; without the switch, or
/// without labels (the first step), everything as it is and `None`.
fn keep_apart(input: &State, scene: &Scene, n: usize, tris: Vec<[u32; 3]>, neighbors: Vec<[u32; 3]>) -> Result<Cut> {
    if !scene.tool.as_ref().is_some_and(|t| t.keep_apart) || !input.has_key(boundary::PIECE_BEFORE) {
        return Ok((tris, neighbors, None));
    }
    let label = input.field(boundary::PIECE_BEFORE, n).map_err(Error::Input)?;
    if label.len() != n || label.iter().any(|&l| !(0..NONE as i64).contains(&l)) {
        return Err(Error::Input(format!(
            "{}: {} rows for {n} particles, or a label outside 0 .. {}",
            boundary::PIECE_BEFORE.path,
            label.len(),
            NONE
        )));
    }
    let label: Vec<u32> = label.into_iter().map(|l| l as u32).collect();
    let weld = apart::welding(&tris, &label);
    let (kept, kept_neighbors, removed) = remove_flagged(tris, &neighbors, &weld);
    Ok((kept, kept_neighbors, Some(removed)))
}

/// Faces of one piece far apart along its boundary are not welded
/// (docs/method.md §7 (self-contact), `tool.self_contact`): with
/// `/boundary/self_apart` (written by detect), the triangles with an edge on
/// one of its pairs are removed ([`apart::joins_far_pair`]) and added to the
/// kept-apart triangles `kept`. Without the dataset everything as it is.
fn self_apart(
    input: &State,
    n: usize,
    tris: Vec<[u32; 3]>,
    neighbors: Vec<[u32; 3]>,
    kept: Option<Vec<[u32; 3]>>,
) -> Result<Cut> {
    if !input.has_key(boundary::SELF_APART) {
        return Ok((tris, neighbors, kept));
    }
    let mut pairs = input.field(boundary::SELF_APART, n).map_err(Error::Input)?;
    if pairs.iter().flatten().any(|&i| i as usize >= n) {
        return Err(Error::Input(format!(
            "{}: a particle index outside 0 .. {n}",
            boundary::SELF_APART.path
        )));
    }
    for p in pairs.iter_mut() {
        *p = [p[0].min(p[1]), p[0].max(p[1])];
    }
    pairs.sort_unstable();
    let join = apart::joins_far_pair(&tris, &pairs);
    let (kept_tris, kept_neighbors, removed) = remove_flagged(tris, &neighbors, &join);
    let mut all = kept.unwrap_or_default();
    all.extend(removed);
    Ok((kept_tris, kept_neighbors, Some(all)))
}

/// A particle that leaves the mesh keeps the velocity of the material
/// around it (docs/method.md §13 (released particles), `tool.release_material`): with
/// `/boundary/v_material` (written by detect), the velocity `/particles/v`
/// of every particle in no triangle of the new mesh `tris` and that value
/// (a particle free before has its own velocity there, so it keeps it).
/// `None` without the dataset.
fn release(input: &State, n: usize, tris: &[[u32; 3]]) -> Result<Option<Vec<Point>>> {
    if !input.has_key(boundary::V_MATERIAL) || !input.has_key(particles::V) {
        return Ok(None);
    }
    let w = input.field(boundary::V_MATERIAL, n).map_err(Error::Input)?;
    let mut v = input.field(particles::V, n).map_err(Error::Input)?;
    if w.len() != n || v.len() != n {
        return Err(Error::Input(format!(
            "{} or {} has not {n} rows",
            boundary::V_MATERIAL.path,
            particles::V.path
        )));
    }
    let mut in_mesh = vec![false; n];
    for &i in tris.iter().flatten() {
        in_mesh[i as usize] = true;
    }
    for i in (0..n).filter(|&i| !in_mesh[i]) {
        v[i] = w[i];
    }
    Ok(Some(v))
}

/// The kept triangles, their neighbours within the kept set and the removed
/// triangles ([`remove_flagged`]).
type Split = (Vec<[u32; 3]>, Vec<[u32; 3]>, Vec<[u32; 3]>);

/// The triangles not `flagged` (in their order), their `neighbors`
/// renumbered to the kept set (a removed neighbour becomes [`NONE`]), and
/// the flagged ones (in their order).
fn remove_flagged(tris: Vec<[u32; 3]>, neighbors: &[[u32; 3]], flagged: &[bool]) -> Split {
    // The new index of every kept triangle, NONE for a removed one.
    let mut new_index = vec![NONE; tris.len()];
    let mut next = 0u32;
    for (i, o) in flagged.iter().enumerate() {
        if !*o {
            new_index[i] = next;
            next += 1;
        }
    }
    let renumber = |n: u32| if n == NONE { NONE } else { new_index[n as usize] };
    let kept_neighbors: Vec<[u32; 3]> = neighbors
        .iter()
        .zip(flagged)
        .filter(|(_, o)| !**o)
        .map(|(n, _)| [renumber(n[0]), renumber(n[1]), renumber(n[2])])
        .collect();
    let (removed, kept): (Vec<_>, Vec<_>) = tris.into_iter().zip(flagged).partition(|(_, o)| **o);
    (
        kept.into_iter().map(|(t, _)| t).collect(),
        kept_neighbors,
        removed.into_iter().map(|(t, _)| t).collect(),
    )
}
