//! `detect`: the alpha-shape boundary of the current particle set
//! (docs/method.md §2), with what a run keeps of the geometry between steps.

use std::collections::BTreeSet;

use super::loaded::{geometry_error, set_scene, Loaded};
use super::report::{DetectSummary, Report, Summary};
use crate::error::{Error, Result};
use crate::geometry::alpha_shape::{self, EdgeKind, Method};
use crate::geometry::delaunay;
use crate::geometry::{dist, topology};
use crate::scene::Scene;
use crate::scene::{AlphaMethod, HMinMode};
use crate::state::layout::Stage;
use crate::state::layout::{self, boundary, mesh, particles, Boundary, Particles};
use crate::state::State;
use crate::{Mat2, Point};

/// Options of `pfem detect`; `None` takes the scene's value.
#[derive(Clone, Debug, Default)]
pub struct DetectOptions {
    pub alpha: Option<f64>,
    pub h_min: Option<HMinMode>,
    pub method: Option<AlphaMethod>,
}

/// Undirected key of a segment in particle ids.
fn id_key(ids: &[i64], s: [u32; 2]) -> (i64, i64) {
    let (a, b) = (ids[s[0] as usize], ids[s[1] as usize]);
    (a.min(b), a.max(b))
}

/// What a caller running many steps keeps of the geometry between `detect`
/// and `mesh` of a step and from one step to the next: the Delaunay
/// triangulation of the last detected positions and, for the Delaunay
/// method, the alpha-complex found with it. `mesh` uses them when its input
/// holds exactly those positions and radius (so it does not triangulate a
/// second time); the results are the same as without the cache.
///
/// A [`GeomCache::one_shot`] cache keeps nothing: for a detection whose
/// triangulation no later stage uses (`pfem detect`), which then skips the
/// canonical form of the triangulation (the segments do not depend on it).
#[derive(Default)]
pub struct GeomCache {
    pub(super) positions: Vec<Point>,
    pub(super) tri: Option<delaunay::Triangulation>,
    pub(super) complex: Option<(f64, Vec<[u32; 3]>)>,
    one_shot: bool,
}

impl GeomCache {
    /// A cache for one detection whose geometry nobody reads afterwards: it
    /// stays empty (see [`GeomCache`]).
    pub fn one_shot() -> GeomCache {
        GeomCache {
            one_shot: true,
            ..GeomCache::default()
        }
    }

    pub(super) fn triangulation_of(&self, x: &[Point]) -> Option<&delaunay::Triangulation> {
        self.tri.as_ref().filter(|_| self.positions.as_slice() == x)
    }
}

/// `detect`: alpha-shape boundary of the current particle set (docs/method.md §2).
///
/// `r = alpha h_min` (eq. 4) with `h_min` from the reference set `X0` (default,
/// stored at init so that `alpha` is a critical stretch, eq. 20) or from the
/// current `x`. Per segment the stretch `h/H = |x_i - x_j| / |X0_i - X0_j|`
/// (eq. 20) and the continuum prediction `sqrt(N . C N)`, `N = H/|H|`,
/// `C = F^T F` with `F` the mean of the two particles' nodal `F` (eqs. 21–25).
/// Segments of the input's boundary (the previous step) that are gone are
/// recorded as lost, new ones as gained, by particle id.
///
/// Uses and refreshes the [`GeomCache`] of a run (see there).
pub fn run(input: &Loaded, opts: &DetectOptions, cache: &mut GeomCache) -> Result<(Loaded, Report)> {
    let step = input.require(&[Stage::Init, Stage::Project], Stage::Detect)? + 1;
    let mut scene = input.scene()?.clone();
    apply_options(&mut scene, opts)?;
    let alpha = scene.alpha_shape.alpha;
    let current = matches!(scene.alpha_shape.h_min, HMinMode::Current);
    let method = match scene.alpha_shape.method {
        AlphaMethod::Delaunay => Method::Delaunay,
        AlphaMethod::Pairs => Method::Pairs,
    };
    let input = &input.state;

    let Particles { id: ids, x0, x, f } = Particles::read(input).map_err(Error::Input)?;
    let n = x.len();

    // The geometry, and on the other core meanwhile what does not depend on
    // it: the previous boundary, the previous mesh's area, the copy of the
    // input and the hash of the positions (rayon's pool; the same results in
    // either order, or in one thread).
    let (detected, prepared) = rayon::join(
        || detect_boundary(input, &x, &x0, alpha, current, method, cache),
        || prepare(input, &x, &scene, n),
    );
    let Detected {
        shape,
        h_min,
        r,
        delaunay_how,
        reused,
    } = detected?;
    let Prepared {
        prev,
        area_before,
        mut out,
        x_hash,
    } = prepared?;

    let segs = &shape.segments;
    let stretch_of = |s: [u32; 2]| {
        let (i, j) = (s[0] as usize, s[1] as usize);
        dist(x[i], x[j]) / dist(x0[i], x0[j])
    };
    let stretch: Vec<f64> = segs.iter().map(|&s| stretch_of(s)).collect();
    let continuum: Vec<f64> = segs
        .iter()
        .map(|&s| {
            let (i, j) = (s[0] as usize, s[1] as usize);
            let h = nalgebra::Vector2::new(x0[i][0] - x0[j][0], x0[i][1] - x0[j][1]).normalize();
            let fm: Mat2 = (f[i] + f[j]) * 0.5;
            (h.dot(&(fm.transpose() * fm * h))).sqrt()
        })
        .collect();

    // Lost and gained against the previous boundary (by particle id).
    let now: BTreeSet<(i64, i64)> = segs.iter().map(|&s| id_key(&ids, s)).collect();
    let prev_set: BTreeSet<(i64, i64)> = prev.iter().map(|&s| id_key(&ids, s)).collect();
    let lost: Vec<(i64, i64)> = prev_set.difference(&now).copied().collect();
    let gained: Vec<(i64, i64)> = if prev.is_empty() {
        Vec::new()
    } else {
        now.difference(&prev_set).copied().collect()
    };
    // rows of the ids of lost and gained segments only (a map of all 1e6 ids took 0.2 s)
    let wanted: BTreeSet<i64> = lost.iter().chain(&gained).flat_map(|&(a, b)| [a, b]).collect();
    let row_of: std::collections::HashMap<i64, usize> = if wanted.is_empty() {
        Default::default()
    } else {
        ids.iter()
            .enumerate()
            .filter(|(_, id)| wanted.contains(id))
            .map(|(k, &id)| (id, k))
            .collect()
    };
    let stretch_ids = |(a, b): (i64, i64)| {
        let (i, j) = (row_of[&a], row_of[&b]);
        dist(x[i], x[j]) / dist(x0[i], x0[j])
    };

    Boundary {
        segments: segs.clone(),
        kind: shape
            .edge_kind
            .iter()
            .map(|k| matches!(k, EdgeKind::Singular) as i64)
            .collect(),
        stretch: stretch.clone(),
        continuum_stretch: continuum,
        on_boundary: alpha_shape::boundary_flags(n, segs).iter().map(|&b| b as u8).collect(),
        lost_stretch: lost.iter().map(|&p| stretch_ids(p)).collect(),
        lost: lost.clone(),
        gained_stretch: gained.iter().map(|&p| stretch_ids(p)).collect(),
        gained: gained.clone(),
        alpha,
        h_min,
        h_min_mode: scene.alpha_shape.h_min.as_str(),
        r,
        method: scene.alpha_shape.method.as_str(),
        x_hash,
        previous_mesh_area: area_before,
    }
    .write(&mut out);
    self_apart(input, &mut out, &scene, &x, r)?;

    let max_stretch = stretch.iter().copied().fold(f64::NAN, f64::max);
    let report = Report {
        stage: Stage::Detect,
        step,
        parameters: serde_json::json!({"alpha": alpha, "h_min": scene.alpha_shape.h_min.as_str(), "method": scene.alpha_shape.method.as_str()}),
        summary: Summary::Detect(DetectSummary {
            particles: n,
            segments: segs.len(),
            singular: shape
                .edge_kind
                .iter()
                .filter(|k| matches!(k, EdgeKind::Singular))
                .count(),
            lost: lost.len(),
            gained: gained.len(),
            h_min,
            r,
            max_stretch,
            critical_stretch: 2.0 * alpha,
            delaunay: delaunay_how,
            reused,
            skipped: Vec::new(),
        }),
    };
    Ok((Loaded::output(out, scene, Stage::Detect, step), report))
}

/// What `detect` takes from its input besides the geometry.
struct Prepared {
    /// The input's boundary segments (none after init).
    prev: Vec<[u32; 2]>,
    /// Area of the input's mesh at the current positions (NaN without a mesh).
    area_before: f64,
    /// The output so far: the input without what this step recomputes, with
    /// the scene and the carried increments.
    out: State,
    /// The hash of `/particles/x` the boundary is detected on.
    x_hash: String,
}

/// [`Prepared`] of `input` (positions `x`, `n` particles) for `scene`.
fn prepare(input: &State, x: &[Point], scene: &Scene, n: usize) -> Result<Prepared> {
    let prev: Vec<[u32; 2]> = if input.has_key(boundary::SEGMENTS) {
        input.field(boundary::SEGMENTS, n).map_err(Error::Input)?
    } else {
        Vec::new()
    };
    // Area of the previous mesh at the moved positions: what remeshing starts from.
    let area_before = match input.field(mesh::TRIANGLES, n) {
        Ok(t) => t
            .iter()
            .map(|t| topology::area_and_min_angle(x[t[0] as usize], x[t[1] as usize], x[t[2] as usize]).0)
            .sum(),
        Err(_) => f64::NAN,
    };
    // The input without what this step recomputes (its boundary, mesh and solution).
    let mut out = input.clone_without(&[
        boundary::GROUP,
        mesh::GROUP,
        layout::gauss::GROUP,
        layout::solution::GROUP,
        layout::contact::GROUP,
    ]);
    set_scene(&mut out, scene);
    carry_increment(input, &mut out, scene, n)?;
    piece_before(input, &mut out, scene, n)?;
    material_velocity(input, &mut out, scene, n)?;
    Ok(Prepared {
        prev,
        area_before,
        out,
        x_hash: input.hash_of(&[particles::X.path]),
    })
}

/// The previous steps' increments for the predicted start of `solve`
/// (docs/method.md §4.6): the input's `/solution/u` as `/particles/u_prev`
/// and its `/particles/u_prev` as `/particles/u_prev2` (particles keep their
/// rows); none after init, and none with
/// `solver.predictor = false` (so such a run's files are as without the
/// predictor).
fn carry_increment(input: &State, out: &mut State, scene: &Scene, n: usize) -> Result<()> {
    out.remove_group(particles::U_PREV.path);
    out.remove_group(particles::U_PREV2.path);
    if !scene.solver.predictor {
        return Ok(());
    }
    for (from, to) in [
        (layout::solution::U, particles::U_PREV),
        (particles::U_PREV, particles::U_PREV2),
    ] {
        if input.has_key(from) {
            let u = input.field(from, n).map_err(Error::Input)?;
            if u.len() != n {
                return Err(Error::Input(format!(
                    "{} has {} rows for {n} particles",
                    from.path,
                    u.len()
                )));
            }
            out.set_points(to.path, &u);
        }
    }
    Ok(())
}

/// With `tool.keep_apart` (docs/method.md §7 (pieces stay apart)): the label of every
/// particle in the input's mesh, the mesh the step starts from
/// ([`crate::geometry::apart::particle_labels`]: its connected pieces, a
/// free particle a label of its own), as `/boundary/piece_before`, for the
/// mesh stage to keep those pieces apart. Nothing without the switch or
/// without an input mesh (after init).
fn piece_before(input: &State, out: &mut State, scene: &Scene, n: usize) -> Result<()> {
    if !scene.tool.as_ref().is_some_and(|t| t.keep_apart) || !input.has_key(mesh::TRIANGLES) {
        return Ok(());
    }
    let tris = input.field(mesh::TRIANGLES, n).map_err(Error::Input)?;
    let label = crate::geometry::apart::particle_labels(n, &tris);
    let label: Vec<i64> = label.into_iter().map(i64::from).collect();
    out.set_i64(boundary::PIECE_BEFORE.path, &label);
    Ok(())
}

/// With `tool.self_contact` (docs/method.md §7 (self-contact)): the pairs of
/// boundary particles of one piece of the input's mesh (the mesh the step
/// starts from) within `2 r` of each other at the positions `x`, not joined
/// by an edge of it and more than [`crate::geometry::apart::FAR_STEPS`]
/// boundary steps apart ([`crate::geometry::apart::far_boundary_pairs`]), as
/// `/boundary/self_apart`, for the mesh stage to drop the triangles that
/// would join them. Nothing without the switch or without an input mesh.
fn self_apart(input: &State, out: &mut State, scene: &Scene, x: &[Point], r: f64) -> Result<()> {
    if !scene.tool.as_ref().is_some_and(|t| t.self_contact) || !input.has_key(mesh::TRIANGLES) {
        return Ok(());
    }
    let n = x.len();
    let tris = input.field(mesh::TRIANGLES, n).map_err(Error::Input)?;
    if tris.iter().flatten().any(|&i| i as usize >= n) {
        return Err(Error::Input(format!(
            "{} does not match {n} particles",
            mesh::TRIANGLES.path
        )));
    }
    let pairs = crate::geometry::apart::far_boundary_pairs(x, &tris, 2.0 * r, crate::geometry::apart::FAR_STEPS);
    out.set_index_rows(boundary::SELF_APART.path, &pairs);
    Ok(())
}

/// With `tool.release_material` (docs/method.md §13 (released particles)): the velocity of the
/// material around every particle in the input's mesh, the mesh the step
/// starts from ([`crate::mechanics::dynamics::material_velocity`] of
/// `/particles/v`), as `/boundary/v_material`, for the mesh stage to give it
/// to the particles that leave the mesh. Nothing without the switch, or
/// without an input mesh and velocity (after init).
fn material_velocity(input: &State, out: &mut State, scene: &Scene, n: usize) -> Result<()> {
    if !scene.tool.as_ref().is_some_and(|t| t.release_material)
        || !input.has_key(mesh::TRIANGLES)
        || !input.has_key(particles::V)
    {
        return Ok(());
    }
    let tris = input.field(mesh::TRIANGLES, n).map_err(Error::Input)?;
    let x = input.field(particles::X, n).map_err(Error::Input)?;
    let v = input.field(particles::V, n).map_err(Error::Input)?;
    if v.len() != n || x.len() != n || tris.iter().flatten().any(|&i| i as usize >= n) {
        return Err(Error::Input(format!(
            "{}, {} or {} do not match {n} particles",
            particles::X.path,
            particles::V.path,
            mesh::TRIANGLES.path
        )));
    }
    let w = crate::mechanics::dynamics::material_velocity(&x, &tris, &v);
    out.set_points(boundary::V_MATERIAL.path, &w);
    Ok(())
}

/// The command-line options over the scene's `[alpha_shape]`, checked.
fn apply_options(scene: &mut Scene, opts: &DetectOptions) -> Result<()> {
    if let Some(a) = opts.alpha {
        // The scene's rule of alpha_shape.alpha, the one rule of alpha.
        crate::scene::alpha_rule(a).map_err(|m| Error::Input(format!("--alpha {}: {m}", crate::scene::Num(a))))?;
        scene.alpha_shape.alpha = a;
    }
    if let Some(h) = opts.h_min {
        scene.alpha_shape.h_min = h;
    }
    if let Some(m) = opts.method {
        scene.alpha_shape.method = m;
    }
    Ok(())
}

/// The alpha shape of one detection and how it was found.
struct Detected {
    shape: alpha_shape::AlphaShape,
    h_min: f64,
    r: f64,
    /// How the Delaunay triangulation was obtained (`fresh` or the warm start's report).
    delaunay_how: String,
    reused: Vec<String>,
}

/// The triangulation of `x` (warm from the cache's previous one when it has
/// the same particles), `h_min`, `r = alpha h_min` (eq. 4) and the alpha
/// shape; the cache keeps the triangulation and, for the Delaunay method,
/// the alpha-complex for `mesh`.
fn detect_boundary(
    input: &State,
    x: &[Point],
    x0: &[Point],
    alpha: f64,
    current: bool,
    method: Method,
    cache: &mut GeomCache,
) -> Result<Detected> {
    let n = x.len();
    let h_min_reference = || match input.attr_f64(particles::GROUP, particles::H_MIN_REFERENCE) {
        Some(h) => Ok(h),
        None => alpha_shape::h_min(x0).map_err(|e| geometry_error(input, e)),
    };
    if cache.one_shot {
        // Nothing is kept: the triangulation before its canonical form.
        let tri = delaunay::triangulate_unordered(x).map_err(|e| geometry_error(input, e))?;
        let h_min = if current {
            tri.shortest_edge()
        } else {
            h_min_reference()?
        };
        let r = alpha * h_min;
        let shape = match method {
            Method::Delaunay => alpha_shape::alpha_shape_unordered(&tri, r),
            Method::Pairs => alpha_shape::alpha_shape_pairs(x, r),
        }
        .map_err(|e| geometry_error(input, e))?;
        return Ok(Detected {
            shape,
            h_min,
            r,
            delaunay_how: "fresh".to_string(),
            reused: Vec::new(),
        });
    }
    // Warm start (docs/method.md §2 unchanged): the previous step's triangulation of the
    // same particles repaired by edge flips; exactly the fresh result.
    let mut reused: Vec<String> = Vec::new();
    let (tri, delaunay_how) = match cache
        .tri
        .take()
        .filter(|t| cache.positions.len() == n && !t.triangles.is_empty())
    {
        Some(prev) => {
            let (tri, rep) = delaunay::retriangulate(&prev, x).map_err(|e| geometry_error(input, e))?;
            if rep.fallback.is_none() {
                reused.push(format!("triangulation of the previous step ({rep})"));
            }
            (tri, rep.to_string())
        }
        None => (
            delaunay::triangulate(x).map_err(|e| geometry_error(input, e))?,
            "fresh".to_string(),
        ),
    };
    let h_min = if current {
        tri.shortest_edge(x)
    } else {
        h_min_reference()?
    };
    let r = alpha * h_min;
    let shape = match method {
        Method::Delaunay => alpha_shape::alpha_shape_of(&tri, x, r),
        Method::Pairs => alpha_shape::alpha_shape_pairs(x, r),
    }
    .map_err(|e| geometry_error(input, e))?;
    cache.positions.clear();
    cache.positions.extend_from_slice(x);
    cache.complex = (method == Method::Delaunay).then(|| (r, shape.triangles.clone()));
    cache.tri = Some(tri);
    Ok(Detected {
        shape,
        h_min,
        r,
        delaunay_how,
        reused,
    })
}
