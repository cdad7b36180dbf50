//! The scene's `[tool]` as the mechanics sees it in one load step
//! ([`crate::mechanics::contact::StepContact`]): the mechanics never reads
//! the scene, so the mapping lives here.

use crate::mechanics::contact::{Keyframe, StepContact, ToolPath};
use crate::scene;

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

/// The tool of load step `step` of `count` (docs/method.md §7): the scene's
/// path ([`tool_path`]) from load factor `(step-1)/count` to `step/count`;
/// the scene's penalty `kappa` (MPa/mm) or the default, on the material
/// `(mu, lambda)` with particle spacing `h`; the scene's friction
/// coefficient (none: frictionless) and its `corners` switch.
pub fn step_contact(tool: &scene::Tool, step: u32, count: u32, mu: f64, lambda: f64, h: f64) -> StepContact {
    let count = count.max(1) as f64;
    let t1 = step as f64 / count;
    let t0 = (step.max(1) - 1) as f64 / count;
    StepContact::new(tool_path(tool), t0, t1, tool.penalty, mu, lambda, h)
        .with_friction(tool.friction.unwrap_or(0.0))
        .with_corners(tool.corners)
}
