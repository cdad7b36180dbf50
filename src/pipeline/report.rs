//! What the stages report: one typed summary per stage, and the per-step
//! line of a run's `summary.jsonl` built from them. The one-line summary on
//! stderr, `--json`, `summary.jsonl` and the line `pfem resume` recovers from
//! a step file all serialise these types, so a key is named in one place.
//!
//! JSON objects are written through `serde_json::Value`, whose maps keep
//! their keys sorted: the key order of the output is alphabetical, as before
//! these types existed.

use serde::Serialize;
use serde_json::Value;

use crate::scene::Scene;
use crate::state::layout::Stage;
use crate::state::layout::{boundary, gauss, mesh, particles, solution};
use crate::state::State;

/// What a stage did, for the one-line summary and `--json`.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub stage: Stage,
    pub step: i64,
    /// Resolved parameters (recorded in the output's provenance).
    pub parameters: Value,
    /// Counts and figures of the result.
    pub summary: Summary,
}

impl Report {
    /// The summary as a JSON object (keys sorted).
    pub fn summary_value(&self) -> Value {
        serde_json::to_value(&self.summary).expect("a summary serialises")
    }
}

/// The summary of one stage.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum Summary {
    Init(InitSummary),
    Detect(DetectSummary),
    Mesh(MeshSummary),
    Solve(SolveSummary),
    Project(ProjectSummary),
}

#[derive(Clone, Debug, Serialize)]
pub struct InitSummary {
    pub name: String,
    pub particles: usize,
    pub h_min: f64,
    pub steps: u32,
    /// Particles in each `[[bc]]` set.
    pub sets: Vec<usize>,
    /// Area (mm^2) of the first alpha-complex: the body of step 1.
    pub area: f64,
    /// What the user should know before running the scene (printed as
    /// `pfem: warning: ...` lines by `init`; stored in no file).
    pub warnings: Vec<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct DetectSummary {
    pub particles: usize,
    pub segments: usize,
    pub singular: usize,
    pub lost: usize,
    pub gained: usize,
    pub h_min: f64,
    pub r: f64,
    pub max_stretch: f64,
    pub critical_stretch: f64,
    /// How the Delaunay triangulation was obtained (`fresh` or the warm start's report).
    pub delaunay: String,
    /// Work taken over from the previous step or stage.
    pub reused: Vec<String>,
    /// Work not needed.
    pub skipped: Vec<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct MeshSummary {
    pub triangles: usize,
    pub pieces: usize,
    pub free: usize,
    pub dangling: usize,
    pub slivers: usize,
    pub min_area: f64,
    pub max_area: f64,
    pub min_angle_deg: f64,
    pub area: f64,
    pub area_before: f64,
    pub reused: Vec<String>,
    pub skipped: Vec<String>,
    /// Triangles of the alpha-complex removed because they overlap the
    /// tool at the step's start (docs/method.md §3); absent without a tool.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tool_cut: Option<usize>,
    /// Triangles of the alpha-complex removed because they would weld pieces
    /// of the previous mesh (`tool.keep_apart`, docs/method.md §7 (pieces stay apart)); absent
    /// without the switch.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kept_apart: Option<usize>,
}

#[derive(Clone, Debug, Serialize)]
pub struct SolveSummary {
    pub iterations: usize,
    pub sub_increments: u32,
    pub cuts: u32,
    pub factorization: String,
    pub held_pieces: usize,
    pub free: usize,
    #[serde(rename = "max_lambda_C")]
    pub max_lambda_c: f64,
    #[serde(rename = "critical_lambda_C")]
    pub critical_lambda_c: f64,
    pub final_residual: Option<f64>,
    pub symbolic_reused: bool,
    pub f_old_source: String,
    pub f_old_carried: usize,
    pub reused: Vec<String>,
    pub skipped: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact: Option<ContactSummary>,
    /// Sub-increments whose residual stagnated at its round-off floor above
    /// the tolerance and were taken as converged (docs/method.md §4); absent
    /// when every sub-increment met the tolerance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub roundoff: Option<RoundoffSummary>,
    /// A dynamic step (docs/method.md §13); absent when quasi-static.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dynamics: Option<Box<DynamicsSummary>>,
    /// The adaptive sub-increments (`solver.growth > 1`); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub growth: Option<Box<GrowthSummary>>,
}

/// What a dynamic step did.
#[derive(Clone, Debug, Serialize)]
pub struct DynamicsSummary {
    /// Time at the step's end (s).
    pub time: f64,
    /// The step's time step (s).
    pub dt: f64,
    /// Kinetic energy at the step's end.
    pub kinetic_energy: f64,
    /// Pieces with no path to a support, moving under their inertia.
    pub loose_pieces: usize,
}

/// How the sub-increments of a step grew and shrank.
#[derive(Clone, Debug, Serialize)]
pub struct GrowthSummary {
    /// The first sub-increment tried (fraction of the step).
    pub first: f64,
    /// The smallest one that converged.
    pub smallest: f64,
    /// The next step's first sub-increment.
    pub next: f64,
    /// How many times a sub-increment grew.
    pub grown: u32,
}

/// The sub-increments of a step that converged at round-off.
#[derive(Clone, Debug, Serialize)]
pub struct RoundoffSummary {
    pub sub_increments: usize,
    /// The largest final residual among them, its floor and its tolerance.
    pub residual: f64,
    pub floor: f64,
    pub tolerance: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct ContactSummary {
    /// Force of the body on the tool.
    pub force: [f64; 2],
    pub n_active: usize,
    pub max_penetration: f64,
    pub penalty: f64,
    pub sub_increments: u32,
    pub stabilised_pieces: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct ProjectSummary {
    pub particles: usize,
    pub projection_smoothing: f64,
}

/// Wall time of each part of a load step, in seconds.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Seconds {
    pub detect: f64,
    pub mesh: f64,
    pub solve: f64,
    pub project: f64,
    /// Writing the step file, on the writer thread while the next step
    /// computes (not part of `step`).
    pub write: f64,
    /// The step's wall time in `pfem run`'s main loop: from the start of
    /// detect until the step file is handed to the writer thread, with the
    /// provenance hash, the results row and the wait for the previous
    /// step's write in it. What a user waits per step.
    pub step: f64,
}

/// One line of a run's `summary.jsonl`: what the one-line summary on stderr shows.
#[derive(Clone, Debug, Serialize)]
pub struct StepLine {
    pub step: u32,
    pub particles: usize,
    pub triangles: usize,
    pub segments: usize,
    pub lost: usize,
    pub gained: usize,
    pub free: usize,
    pub newton_iterations: Option<u64>,
    pub sub_increments: Option<u64>,
    #[serde(rename = "max_lambda_C")]
    pub max_lambda_c: f64,
    #[serde(rename = "critical_lambda_C")]
    pub critical_lambda_c: f64,
    pub max_stretch: f64,
    /// `None` for a line recovered from a step file.
    pub seconds: Option<Seconds>,
    /// The stages' `reused` and `skipped` lists as `"stage: item"` (not in a recovered line).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reused: Option<Vec<String>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<Vec<String>>,
    /// `true` for a line that `pfem resume` recovered from a step file (a kill
    /// between the file and its line).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recovered: Option<bool>,
    /// The solve's sub-increments that converged at round-off
    /// ([`SolveSummary::roundoff`]); absent when the tolerance was met.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub roundoff: Option<RoundoffSummary>,
    /// A dynamic step's time, kinetic energy and loose pieces
    /// ([`SolveSummary::dynamics`]); absent when quasi-static.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dynamics: Option<DynamicsSummary>,
    /// The adaptive sub-increments ([`SolveSummary::growth`]); absent
    /// without `solver.growth > 1` and in a recovered line.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub growth: Option<GrowthSummary>,
    /// The step's row of the results table ([`super::results`]) as an object
    /// `{column: value}`, computed from the step file's state, so a line
    /// recovered from the file holds the same values; absent only when the
    /// row cannot be computed (the reason is printed as a warning).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub results: Option<Value>,
}

impl StepLine {
    /// The line of a finished step from its stage summaries.
    pub fn of_step(
        step: u32,
        d: &DetectSummary,
        m: &MeshSummary,
        s: &SolveSummary,
        seconds: Seconds,
        stages: [(Stage, &[String], &[String]); 3],
        results: Option<Value>,
    ) -> StepLine {
        let tagged = |reused: bool| -> Vec<String> {
            let mut all = Vec::new();
            for (stage, r, k) in &stages {
                let items: &[String] = if reused { r } else { k };
                all.extend(items.iter().map(|it| format!("{stage}: {it}")));
            }
            all
        };
        StepLine {
            step,
            particles: d.particles,
            triangles: m.triangles,
            segments: d.segments,
            lost: d.lost,
            gained: d.gained,
            free: m.free,
            newton_iterations: Some(s.iterations as u64),
            sub_increments: Some(s.sub_increments as u64),
            max_lambda_c: s.max_lambda_c,
            critical_lambda_c: s.critical_lambda_c,
            max_stretch: d.max_stretch,
            seconds: Some(seconds),
            reused: Some(tagged(true)),
            skipped: Some(tagged(false)),
            recovered: None,
            roundoff: s.roundoff.clone(),
            dynamics: s.dynamics.as_deref().cloned(),
            growth: s.growth.as_deref().cloned(),
            results,
        }
    }

    /// The line of step `step` recovered from its step file (no wall times),
    /// with the results row of the state and its scene `scene`.
    pub fn recovered(step: u32, st: &State, scene: Option<&Scene>) -> StepLine {
        let count = |p: &str| st.rows(p).unwrap_or(0);
        let eig = st.field(gauss::EIG_C, 0).unwrap_or_default();
        let alpha = st.attr_f64(boundary::GROUP, "alpha").unwrap_or(f64::NAN);
        StepLine {
            step,
            particles: count(particles::ID.path),
            triangles: count(mesh::TRIANGLES.path),
            segments: count(boundary::SEGMENTS.path),
            lost: count(boundary::LOST.path),
            gained: count(boundary::GAINED.path),
            free: count(mesh::FREE.path),
            newton_iterations: st.attr_i64(solution::GROUP, "iterations").map(|v| v as u64),
            sub_increments: st.attr_i64(solution::GROUP, "sub_increments").map(|v| v as u64),
            max_lambda_c: eig.iter().step_by(2).copied().fold(f64::NAN, f64::max),
            critical_lambda_c: 4.0 * alpha * alpha,
            max_stretch: st
                .field(boundary::STRETCH, 0)
                .unwrap_or_default()
                .into_iter()
                .fold(f64::NAN, f64::max),
            seconds: None,
            reused: None,
            skipped: None,
            recovered: Some(true),
            roundoff: None,
            dynamics: match (
                st.attr_f64(solution::GROUP, solution::TIME),
                st.attr_f64(solution::GROUP, solution::KINETIC_ENERGY),
                st.attr_i64(solution::GROUP, solution::LOOSE_PIECES),
                scene.and_then(|sc| sc.steps.time_step()),
            ) {
                (Some(time), Some(kinetic_energy), Some(loose), Some(dt)) => Some(DynamicsSummary {
                    time,
                    dt,
                    kinetic_energy,
                    loose_pieces: loose as usize,
                }),
                _ => None,
            },
            growth: None,
            results: scene.and_then(|sc| {
                super::results::row(st, sc)
                    .ok()
                    .map(|r| r.to_json(&super::results::columns(sc)))
            }),
        }
    }

    /// The JSON line (keys sorted).
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).expect("a summary line serialises")
    }
}
