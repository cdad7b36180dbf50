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

/// Run load factor at the end of load step `step` of `count`: `step / count`.
pub fn step_end(step: u32, count: u32) -> f64 {
    step as f64 / count.max(1) as f64
}

/// The tool polygon at the start of load step `step` of `count`, where the
/// step's mesh is made (docs/method.md §3, the tool's cut).
pub fn start_polygon(tool: &scene::Tool, step: u32, count: u32) -> Vec<Point> {
    tool_path(tool).polygon_at(step_start(step, count))
}

/// Sub-segments per degree of rotation in a cutting corner's path
/// ([`corner_paths`]): the chord of an arc of one degree is within
/// `r (1 - cos 0.5 deg) = 3.8e-5 r` of the arc.
pub const PATH_SAMPLES_PER_DEG: f64 = 1.0;

/// The paths of the tool's cutting corners (`tool.cutting_corners`) over
/// load step `step` of `count` (docs/method.md §3, the tip's path): for
/// each corner a polyline of the positions of the point `inset` inside the
/// tool from the corner along its interior bisector, from load factor
/// `(step - 1)/count` to `step/count`, through the keyframe times inside
/// the step (the path bends there) and, within each key interval, at least
/// one point per degree of rotation ([`PATH_SAMPLES_PER_DEG`]; a
/// translation alone is straight). The inset point's path is that of the
/// tool's material right at its tip; it decides on which side of the
/// corner's own path a particle the corner meets head-on stays (the side
/// away from the tool).
pub fn corner_paths(tool: &scene::Tool, step: u32, count: u32, inset: f64) -> Vec<Vec<Point>> {
    if tool.cutting_corners.is_empty() {
        return Vec::new();
    }
    let path = tool_path(tool);
    let (t0, t1) = (step_start(step, count), step_end(step, count));
    let mut times = vec![t0];
    times.extend(tool.keyframes.iter().map(|k| k.t).filter(|&t| t0 < t && t < t1));
    times.push(t1);
    let mut samples = vec![t0];
    for w in times.windows(2) {
        let turn = (path.pose(w[1]).1 - path.pose(w[0]).1).abs().to_degrees();
        let n = (turn * PATH_SAMPLES_PER_DEG).ceil().max(1.0) as usize;
        samples.extend((1..=n).map(|k| w[0] + (w[1] - w[0]) * k as f64 / n as f64));
    }
    let m = tool.polygon.len();
    let inset_point = |poly: &[Point], i: usize| {
        let (u, v, w) = (poly[(i + m - 1) % m], poly[i], poly[(i + 1) % m]);
        let unit = |a: Point| {
            let l = (a[0] - v[0]).hypot(a[1] - v[1]);
            [(a[0] - v[0]) / l, (a[1] - v[1]) / l]
        };
        let (a, b) = (unit(u), unit(w));
        let (bx, by) = (a[0] + b[0], a[1] + b[1]);
        let l = bx.hypot(by);
        [v[0] + inset * bx / l, v[1] + inset * by / l]
    };
    let poses: Vec<Vec<Point>> = samples.iter().map(|&t| path.polygon_at(t)).collect();
    tool.cutting_corners
        .iter()
        .map(|&i| poses.iter().map(|poly| inset_point(poly, i)).collect())
        .collect()
}

/// The tool of load step `step` of `count` (docs/method.md §7): the scene's
/// path ([`tool_path`]) from load factor `(step-1)/count` to `step/count`;
/// the scene's penalty `kappa` (MPa/mm) or the default, on the material
/// `(mu, lambda)` with particle spacing `h`; the scene's friction
/// coefficient (none: frictionless) and its `corners` switch.
pub fn step_contact(tool: &scene::Tool, step: u32, count: u32, mu: f64, lambda: f64, h: f64) -> StepContact {
    StepContact::new(
        tool_path(tool),
        step_start(step, count),
        step_end(step, count),
        tool.penalty,
        mu,
        lambda,
        h,
    )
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

#[cfg(test)]
mod tests {
    use super::*;

    fn tool(text: &str) -> scene::Tool {
        toml::from_str(text).unwrap()
    }

    /// The inset point of a corner is `inset` from it along its interior
    /// bisector, inside the tool; a translation gives the straight segment
    /// of the step, a rotation one point per degree on the circle about the
    /// centre, and a keyframe inside the step is a point of the path.
    #[test]
    fn corner_paths_follow_the_inset_point() {
        // Tip (0, 0) of a right-angled wedge: bisector (1, 1)/sqrt 2.
        let poly = "polygon = [[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]]\ncut = true\ncutting_corners = [0]";
        let t = tool(&format!("{poly}\ntranslate = [0.0, -4.0]"));
        let p = corner_paths(&t, 3, 4, 0.01);
        let s = 0.01 / 2f64.sqrt();
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].len(), 2);
        let near = |a: Point, b: Point| (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12;
        assert!(near(p[0][0], [s, s - 2.0]) && near(p[0][1], [s, s - 3.0]), "{:?}", p[0]);
        // 90 deg about (0, 5) in one step: 90 segments, every point at the inset point's radius.
        let t = tool(&format!("{poly}\nrotate_deg = 90.0\nabout = [0.0, 5.0]"));
        let p = corner_paths(&t, 1, 1, 0.01);
        assert_eq!(p[0].len(), 91);
        let r0 = s.hypot(s - 5.0);
        assert!(p[0].iter().all(|q| (q[0].hypot(q[1] - 5.0) - r0).abs() < 1e-12));
        assert!(near(p[0][90], [5.0 - s, 5.0 + s]), "{:?}", p[0][90]);
        // A keyframe at t = 0.5 inside step 1 of 1: the path goes through it.
        let t = tool(&format!(
            "{poly}\n[[keyframe]]\nt = 0.5\ntranslate = [1.0, 0.0]\n[[keyframe]]\nt = 1.0\ntranslate = [1.0, 1.0]"
        ));
        let p = corner_paths(&t, 1, 1, 0.01);
        assert_eq!(p[0].len(), 3);
        assert!(near(p[0][1], [1.0 + s, s]));
        // No cutting corners: no paths.
        assert!(corner_paths(&tool("polygon = [[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]]"), 1, 1, 0.01).is_empty());
    }
}
