//! Particle sets of the boundary conditions, and the prescribed displacements
//! of a load step.
//!
//! **Selection** happens once, on the reference positions `X0`:
//!
//! * `bottom | top | left | right`: particles within `tol` of the matching edge
//!   of the bounding box of `X0`, with `tol = 1e-6 * max(extent_x, extent_y)`
//!   ([`edge_tolerance`]). (With a hex lattice the left/right edges are zigzag:
//!   only the even rows touch them.)
//! * `hole` (plate_with_hole): `|X0 - c| <= hole_radius + tol`, `c` the plate's
//!   centre — the ring on the hole boundary.
//! * `inner` / `outer` (annulus): `|X0 - c| <= inner_radius + tol` /
//!   `>= outer_radius - tol`, `c = origin`.
//! * `all`; `{ box = [xmin, ymin, xmax, ymax] }` inclusive, widened by `tol`;
//!   `{ ids = [..] }` particle indices (rows of `X0`), each must exist.
//!
//! An empty set is an error naming the entry: `scene.toml: bc[2].on = "hole":
//! selects no particle`.
//!
//! **Prescription** at step `n` of `N` (`t = n/N`), per constrained component,
//! as a TOTAL displacement from `X0` (so nothing drifts over the steps):
//!
//! * `fix`: `u = 0`;
//! * `displace`: `u = value * t`;
//! * `affine`: `u = t (A - I) (X0 - about)` (both components).
//!
//! **Override rule**: when several entries constrain the same degree of freedom,
//! the LAST entry in the file wins (write general conditions first and
//! specific ones after them). [`overrides`] lists where that happens.
//!
//! The increment of the step is `target - (x_current - X0)`. Every kind is
//! affine in `t`, so sub-incrementing a step by fractions `f` of its increment
//! visits exactly the targets at `t_{n-1} + f (t_n - t_{n-1})` when the step
//! starts on the previous targets (`tests/scene/sets.rs` checks it).

use std::collections::BTreeMap;

use crate::scene::NamedSet;
use crate::scene::{Bc, BcAction, Num, NumPoint, Scene, Selector, Shape};
use crate::Point;

/// Error of a set or boundary-condition resolution.
#[derive(Debug, thiserror::Error)]
pub enum SetError {
    /// The selector matches no particle.
    #[error("{origin}: bc[{index}].on = {selector}: selects no particle")]
    Empty {
        origin: String,
        index: usize,
        selector: String,
    },
    /// `ids` names a particle that does not exist.
    #[error("{origin}: bc[{index}].on.ids: particle {id} does not exist (there are {count} particles)")]
    NoSuchParticle {
        origin: String,
        index: usize,
        id: u32,
        count: usize,
    },
    /// The set needs geometry the scene does not have (e.g. `hole` on a rectangle).
    #[error("{origin}: bc[{index}].on = {selector}: {message}")]
    Unavailable {
        origin: String,
        index: usize,
        selector: String,
        message: String,
    },
    /// Positions arrays of different length.
    #[error("prescribed displacements: X0 has {x0} particles but x has {x}")]
    LengthMismatch { x0: usize, x: usize },
    /// Step outside `0..=count`.
    #[error("prescribed displacements: step {step} is outside 0..={count}")]
    StepOutOfRange { step: u32, count: u32 },
    /// The prescribed displacement of a particle overflows (e.g. a huge
    /// affine map far from `about`): the solver could not apply it.
    #[error("{origin}: bc[{index}]: the displacement it prescribes to particle {particle} at {} is not a finite number ({}, {})", NumPoint(*.x0), Num(.u[0]), Num(.u[1]))]
    NotFinite {
        origin: String,
        index: usize,
        particle: u32,
        x0: Point,
        u: [f64; 2],
    },
}

/// The resolved particle set of every `[[bc]]` entry, in file order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sets {
    /// `per_bc[i]`: sorted, unique particle indices of `bc[i]`.
    pub per_bc: Vec<Vec<u32>>,
}

/// `1e-6 * max(extent_x, extent_y)` of the points' bounding box (0 for one point).
pub fn edge_tolerance(x0: &[Point]) -> f64 {
    let (lo, hi) = bounding_box(x0);
    1e-6 * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(0.0)
}

/// Bounding box `(min, max)` of the points.
pub fn bounding_box(x0: &[Point]) -> (Point, Point) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in x0 {
        for c in 0..2 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    (lo, hi)
}

/// Particles of one selector on `X0` (sorted), see the module docs. `scene`
/// provides the hole/annulus geometry. The result may be empty; `Err` when the
/// selector needs geometry the scene lacks (the message says why).
pub fn select(scene: &Scene, selector: &Selector, x0: &[Point]) -> Result<Vec<u32>, String> {
    let (lo, hi) = bounding_box(x0);
    let tol = edge_tolerance(x0);
    let idx = |pred: &dyn Fn(Point) -> bool| -> Vec<u32> {
        x0.iter()
            .enumerate()
            .filter(|(_, p)| pred(**p))
            .map(|(i, _)| i as u32)
            .collect()
    };
    let p = &scene.particles;
    let radius = |p: Point, c: Point| crate::scene::particles::dist(p, c);
    Ok(match selector {
        Selector::Named(n) => match n {
            NamedSet::Bottom => idx(&|q| q[1] <= lo[1] + tol),
            NamedSet::Top => idx(&|q| q[1] >= hi[1] - tol),
            NamedSet::Left => idx(&|q| q[0] <= lo[0] + tol),
            NamedSet::Right => idx(&|q| q[0] >= hi[0] - tol),
            NamedSet::All => (0..x0.len() as u32).collect(),
            NamedSet::Hole => {
                let (Shape::PlateWithHole, Some(c), Some(r)) = (p.shape, scene.centre(), p.hole_radius) else {
                    return Err(format!("shape \"{}\" has no hole", p.shape.as_str()));
                };
                idx(&|q| radius(q, c) <= r + tol)
            }
            NamedSet::Inner | NamedSet::Outer => {
                let (Shape::Annulus, Some(c), Some(ri), Some(ro)) =
                    (p.shape, scene.centre(), p.inner_radius, p.outer_radius)
                else {
                    return Err(format!("shape \"{}\" is not an annulus", p.shape.as_str()));
                };
                if *n == NamedSet::Inner {
                    idx(&|q| radius(q, c) <= ri + tol)
                } else {
                    idx(&|q| radius(q, c) >= ro - tol)
                }
            }
        },
        Selector::Box(b) => {
            idx(&|q| q[0] >= b[0] - tol && q[0] <= b[2] + tol && q[1] >= b[1] - tol && q[1] <= b[3] + tol)
        }
        Selector::Ids(ids) => {
            let mut v = ids.clone();
            v.sort_unstable();
            v.dedup();
            v
        }
    })
}

/// Resolve the set of every `[[bc]]` entry on `X0`. `origin` names the scene in
/// messages. Empty sets and unknown ids are errors.
pub fn resolve_sets(scene: &Scene, x0: &[Point], origin: &str) -> Result<Sets, SetError> {
    let mut per_bc = Vec::with_capacity(scene.bc.len());
    for (index, bc) in scene.bc.iter().enumerate() {
        let selector = bc.on.to_string();
        let set = select(scene, &bc.on, x0).map_err(|message| SetError::Unavailable {
            origin: origin.to_string(),
            index,
            selector: selector.clone(),
            message,
        })?;
        if let Some(&id) = set.iter().find(|&&i| i as usize >= x0.len()) {
            return Err(SetError::NoSuchParticle {
                origin: origin.to_string(),
                index,
                id,
                count: x0.len(),
            });
        }
        if set.is_empty() {
            return Err(SetError::Empty {
                origin: origin.to_string(),
                index,
                selector,
            });
        }
        per_bc.push(set);
    }
    Ok(Sets { per_bc })
}

/// One prescribed degree of freedom: particle index, component (0 = ux,
/// 1 = uy) and a displacement value (total or increment, as documented where
/// it is returned).
pub type Dof = (u32, u8, f64);

/// Total displacement `u = x - X0` of bc entry `index` on particle `p` at time
/// `t`, per component it constrains.
fn targets_of(action: &BcAction<'_>, x0: Point, t: f64) -> [Option<f64>; 2] {
    match *action {
        BcAction::Fix(comps) => {
            let mut out = [None, None];
            for c in comps {
                out[c.index() as usize] = Some(0.0);
            }
            out
        }
        BcAction::Displace { ux, uy } => [ux.map(|v| v * t), uy.map(|v| v * t)],
        BcAction::Affine { a, about } => {
            // u = t (A - I) (X0 - about)
            let d = [x0[0] - about[0], x0[1] - about[1]];
            let ux = (a[0][0] - 1.0) * d[0] + a[0][1] * d[1];
            let uy = a[1][0] * d[0] + (a[1][1] - 1.0) * d[1];
            [Some(t * ux), Some(t * uy)]
        }
    }
}

/// The displacement `u = x - X0` entry `bc` prescribes at load factor `t`
/// on its set `set`, per component (`None` for a component it leaves free):
/// `fix` 0, `displace` `value * t` (the solver's target, bit for bit), and
/// for `affine`, whose displacement varies over the set, the mean over the
/// set's particles of `t (A - I) (X0 - about)`, i.e. the displacement of the
/// set's centroid (the map is affine). The entry's own prescription: where a
/// later entry overrides it on a particle, that particle still counts.
pub fn entry_displacement(bc: &Bc, set: &[u32], x0: &[Point], t: f64) -> [Option<f64>; 2] {
    let action = bc.action();
    match action {
        BcAction::Fix(_) | BcAction::Displace { .. } => targets_of(&action, [0.0, 0.0], t),
        BcAction::Affine { .. } => {
            if set.is_empty() {
                return [None, None];
            }
            let mut sum = [0.0, 0.0];
            for &p in set {
                let u = targets_of(&action, x0[p as usize], t);
                for c in 0..2 {
                    sum[c] += u[c].unwrap_or(0.0);
                }
            }
            let n = set.len() as f64;
            [Some(sum[0] / n), Some(sum[1] / n)]
        }
    }
}

/// For each constrained dof, `(bc index that wins, total displacement)`, keyed
/// by `(particle, component)`.
fn winning_targets(scene: &Scene, sets: &Sets, x0: &[Point], step: u32) -> BTreeMap<(u32, u8), (usize, f64)> {
    let t = step as f64 / scene.steps.count as f64;
    let mut map = BTreeMap::new();
    for (i, (bc, set)) in scene.bc.iter().zip(&sets.per_bc).enumerate() {
        let action = bc.action();
        for &p in set {
            let u = targets_of(&action, x0[p as usize], t);
            for (c, v) in u.iter().enumerate() {
                if let Some(v) = v {
                    // Later entries override earlier ones.
                    map.insert((p, c as u8), (i, *v));
                }
            }
        }
    }
    map
}

fn check(scene: &Scene, x0: &[Point], x: Option<&[Point]>, step: u32) -> Result<(), SetError> {
    if let Some(x) = x {
        if x.len() != x0.len() {
            return Err(SetError::LengthMismatch {
                x0: x0.len(),
                x: x.len(),
            });
        }
    }
    if step > scene.steps.count {
        return Err(SetError::StepOutOfRange {
            step,
            count: scene.steps.count,
        });
    }
    Ok(())
}

/// Total prescribed displacement `u = x - X0` of every constrained dof at step
/// `step` (0 = start, `steps.count` = end), sorted by (particle, component).
/// Setting `x[p][c] = X0[p][c] + u` reaches the target bit for bit.
pub fn prescribed_targets(scene: &Scene, sets: &Sets, x0: &[Point], step: u32) -> Result<Vec<Dof>, SetError> {
    check(scene, x0, None, step)?;
    Ok(winning_targets(scene, sets, x0, step)
        .into_iter()
        .map(|((p, c), (_, u))| (p, c, u))
        .collect())
}

/// Displacement increments of step `step` from the current positions:
/// `target(step) - (x_current - X0)` per constrained dof, sorted by (particle,
/// component). Because the target is total, errors of earlier steps do not
/// accumulate.
pub fn prescribed_increments(
    scene: &Scene,
    sets: &Sets,
    x0: &[Point],
    x_current: &[Point],
    step: u32,
) -> Result<Vec<Dof>, SetError> {
    check(scene, x0, Some(x_current), step)?;
    Ok(winning_targets(scene, sets, x0, step)
        .into_iter()
        .map(|((p, c), (_, u))| {
            let now = x_current[p as usize][c as usize] - x0[p as usize][c as usize];
            (p, c, u - now)
        })
        .collect())
}

/// A dof constrained by more than one entry: `(particle, component, earlier
/// entry, later entry that wins)`. One row per overridden pair, sorted.
pub fn overrides(scene: &Scene, sets: &Sets) -> Vec<(u32, u8, usize, usize)> {
    let mut owner: BTreeMap<(u32, u8), usize> = BTreeMap::new();
    let mut out = Vec::new();
    for (i, (bc, set)) in scene.bc.iter().zip(&sets.per_bc).enumerate() {
        let comps: Vec<u8> = match bc.action() {
            BcAction::Fix(c) => c.iter().map(|c| c.index()).collect(),
            BcAction::Displace { ux, uy } => [(0u8, ux.is_some()), (1, uy.is_some())]
                .iter()
                .filter(|x| x.1)
                .map(|x| x.0)
                .collect(),
            BcAction::Affine { .. } => vec![0, 1],
        };
        for &p in set {
            for &c in &comps {
                if let Some(prev) = owner.insert((p, c), i) {
                    out.push((p, c, prev, i));
                }
            }
        }
    }
    out.sort_unstable();
    out
}

/// Every `[[bc]]` entry's displacement at the last step (the largest: each
/// kind is linear in `t`) is finite on every particle of its set, so no step
/// can hand the solver a non-finite increment. Checked by `pfem init`.
pub fn check_finite(scene: &Scene, sets: &Sets, x0: &[Point], origin: &str) -> Result<(), SetError> {
    for (index, (bc, set)) in scene.bc.iter().zip(&sets.per_bc).enumerate() {
        let action = bc.action();
        for &p in set {
            let u = targets_of(&action, x0[p as usize], 1.0);
            if u.iter().flatten().any(|v| !v.is_finite()) {
                return Err(SetError::NotFinite {
                    origin: origin.to_string(),
                    index,
                    particle: p,
                    x0: x0[p as usize],
                    u: [u[0].unwrap_or(0.0), u[1].unwrap_or(0.0)],
                });
            }
        }
    }
    Ok(())
}

/// Two `[[bc]]` entries that prescribe different motions to the same
/// components of the same particles: `later` wins there (the override rule).
#[derive(Debug, Clone, PartialEq)]
pub struct Conflict {
    pub earlier: usize,
    pub later: usize,
    /// The components in conflict (0 = ux, 1 = uy), sorted.
    pub comps: Vec<u8>,
    /// The particles in conflict, sorted.
    pub particles: Vec<u32>,
}

/// The [`overrides`] whose two entries disagree (a `fix` overriding a `fix`
/// changes nothing and is not listed), grouped by pair of entries.
pub fn conflicts(scene: &Scene, sets: &Sets, x0: &[Point]) -> Vec<Conflict> {
    let mut by_pair: BTreeMap<(usize, usize), (std::collections::BTreeSet<u8>, std::collections::BTreeSet<u32>)> =
        BTreeMap::new();
    for (p, c, earlier, later) in overrides(scene, sets) {
        let at = |i: usize| targets_of(&scene.bc[i].action(), x0[p as usize], 1.0)[c as usize];
        if at(earlier) != at(later) {
            let e = by_pair.entry((earlier, later)).or_default();
            e.0.insert(c);
            e.1.insert(p);
        }
    }
    by_pair
        .into_iter()
        .map(|((earlier, later), (comps, particles))| Conflict {
            earlier,
            later,
            comps: comps.into_iter().collect(),
            particles: particles.into_iter().collect(),
        })
        .collect()
}
