//! The scene's `[tool]` as the mechanics sees it in one load step
//! ([`crate::mechanics::contact::StepContact`]): the mechanics never reads
//! the scene, so the mapping lives here.

use crate::mechanics::contact::{Keyframe, StepContact, ToolPath};
use crate::mechanics::piece_contact::PieceContact;
use crate::scene;
use crate::Point;

/// The tool's path over the run: the scene's polygon moved by `translate`
/// and `rotate_deg` about `about`, or through its `[[tool.keyframe]]`s.
pub fn tool_path(tool: &scene::Tool) -> ToolPath {
    if tool.keyframes.is_empty() {
        return ToolPath::new(
            tool.polygon.clone(),
            tool.translate,
            tool.rotate_deg.to_radians(),
            tool.about,
        );
    }
    let keys = tool
        .keyframes
        .iter()
        .map(|k| Keyframe {
            t: k.t,
            translate: k.translate,
            rotate: k.rotate_deg.to_radians(),
        })
        .collect();
    ToolPath::keyframed(tool.polygon.clone(), tool.about, keys)
}

/// The tolerance of the tool's cut of the mesh as a fraction of the spacing
/// (docs/method.md §3, [`crate::geometry::cut`]): triangles inside the tool
/// by less than this (particles in penalty contact) are kept. The contact's
/// target on the largest penetration, 1 % of the spacing.
pub const CUT_TOLERANCE: f64 = 0.01;

/// Run load factor at the start of load step `step` of `count`:
/// `(step - 1) / count` (the end of the step before; 0 for step 1).
pub fn step_start(step: u32, count: u32) -> f64 {
    (step.max(1) - 1) as f64 / count.max(1) as f64
}

/// The tool polygon at the start of load step `step` of `count`, where the
/// step's mesh is made (docs/method.md §3, the tool's cut).
pub fn start_polygon(tool: &scene::Tool, step: u32, count: u32) -> Vec<Point> {
    tool_path(tool).polygon_at(step_start(step, count))
}

/// The tool of load step `step` of `count` (docs/method.md §7): the scene's
/// path ([`tool_path`]) from load factor `(step-1)/count` to `step/count`;
/// the scene's penalty `kappa` (MPa/mm) or the default, on the material
/// `(mu, lambda)` with particle spacing `h`; the scene's friction
/// coefficient (none: frictionless) and its `corners` switch.
pub fn step_contact(tool: &scene::Tool, step: u32, count: u32, mu: f64, lambda: f64, h: f64) -> StepContact {
    let t1 = step as f64 / count.max(1) as f64;
    let t0 = step_start(step, count);
    StepContact::new(tool_path(tool), t0, t1, tool.penalty, mu, lambda, h)
        .with_friction(tool.friction.unwrap_or(0.0))
        .with_corners(tool.corners)
}

/// The displacement of every particle predicted for a step, for the reach
/// of the contact between pieces ([`PieceContact::new`]): `dt v` in a
/// dynamic step (start velocity `v`), else the previous step's increment,
/// else none (zero). Not `dt v + dt^2/2 a`: the Newmark acceleration of a
/// particle the contact has just moved is noise (up to 4e10 mm/s^2 in the
/// dynamic vertical cut at 0.25, a predicted travel of 48 mm in a step of
/// 5e-5 s, where `dt v` is at most 2.4 mm).
pub fn predicted_travel(n: usize, dt: Option<f64>, v: Option<&[Point]>, previous: Option<&[Point]>) -> Vec<Point> {
    match (dt, v) {
        (Some(dt), Some(v)) => v.iter().map(|q| [dt * q[0], dt * q[1]]).collect(),
        _ => previous.map_or_else(|| vec![[0.0; 2]; n], <[Point]>::to_vec),
    }
}

/// Contact between the pieces of a step's mesh (docs/method.md §7 (contact between pieces)) with
/// `tool.contact_pieces`: the pairs of the mesh `triangles` at `xi` with the
/// tool's penalty and spacing ([`StepContact::eps`], [`StepContact::spacing`])
/// and the predicted `travel` ([`predicted_travel`]), with the pairs of a
/// piece with itself under `tool.self_contact` (docs/method.md §7
/// (self-contact)) with their own travel `own_travel` (the previous step's
/// increment; `travel` without one); `None` without the switch.
pub fn piece_contact(
    tool: &scene::Tool,
    c: &StepContact,
    xi: &[Point],
    triangles: &[[u32; 3]],
    travel: &[Point],
    own_travel: Option<&[Point]>,
) -> Option<PieceContact> {
    tool.contact_pieces.then(|| {
        if tool.self_contact {
            PieceContact::with_self_contact(xi, triangles, c.eps, c.spacing, travel, own_travel.unwrap_or(travel))
        } else {
            PieceContact::new(xi, triangles, c.eps, c.spacing, travel)
        }
    })
}
