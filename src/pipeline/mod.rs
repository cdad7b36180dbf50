//! The stages and the load-step loop: each stage is a plain function from a
//! [`Loaded`] input (a state read, validated and with its scene parsed once)
//! to an output plus a typed [`Report`]. The command line ([`crate::cli`])
//! reads and writes the files; the numerical core ([`crate::geometry`],
//! [`crate::mechanics`]) never sees a state.
//!
//! Stage order within load step `n` (docs/method.md §1):
//! `init (step 0) -> detect (n) -> mesh (n) -> solve (n) -> project (n) -> detect (n+1) ...`
//! Each stage checks that its input comes from the stage before it and is not
//! stale (the boundary was detected on the positions the file holds), and says
//! what to run otherwise.
//!
//! | file | what |
//! |---|---|
//! | [`init`](mod@init), [`detect`](mod@detect), [`mesh`](mod@mesh), [`solve`](mod@solve), [`project`](mod@project) | one stage each |
//! | [`loaded`] | [`Loaded`], the input of a stage, and what the stages share |
//! | [`report`] | the typed stage summaries and the per-step line of `summary.jsonl` |
//! | [`run`] | `pfem run` / `pfem resume`: the loop in one process |
//! | [`archive`] | a run folder packed into one file, and back |
//! | [`separation`] | the separation analysis over a run |
//! | [`results`] | the results table: one row per step from its state (`pfem results`, `summary.jsonl`) |

pub mod archive;
pub mod detect;
pub mod init;
pub mod loaded;
pub mod mesh;
pub mod project;
pub mod report;
pub mod results;
pub mod run;
pub mod run_dir;
pub mod separation;
pub mod solve;
pub mod tool;

use crate::error::Result;
use crate::state::State;

pub use crate::state::layout::Stage;
pub use detect::{DetectOptions, GeomCache};
pub use init::{apply_overrides, init};
pub use loaded::{connects_loads, scene_of, set_scene, Loaded};
pub use report::{
    ContactSummary, DetectSummary, InitSummary, MeshSummary, ProjectSummary, Report, SolveSummary, StepLine, Summary,
};
pub use solve::SolveOptions;

/// `detect` of a state (validated and parsed first): see [`detect::run`].
pub fn detect(input: &State, opts: &DetectOptions) -> Result<(State, Report)> {
    detect_with(input, opts, &mut GeomCache::one_shot())
}

/// [`detect()`] with a [`GeomCache`].
pub fn detect_with(input: &State, opts: &DetectOptions, cache: &mut GeomCache) -> Result<(State, Report)> {
    let (out, rep) = detect::run(&Loaded::new(input.clone())?, opts, cache)?;
    Ok((out.state, rep))
}

/// `mesh` of a state: see [`mesh::run`].
pub fn mesh(input: &State) -> Result<(State, Report)> {
    mesh_with(input, &GeomCache::default())
}

/// [`mesh()`] with what `detect` left in a [`GeomCache`].
pub fn mesh_with(input: &State, cache: &GeomCache) -> Result<(State, Report)> {
    let (out, rep) = mesh::run(Loaded::new(input.clone())?, cache)?;
    Ok((out.state, rep))
}

/// `solve` of a state: see [`solve::run`].
pub fn solve(input: &State, opts: &SolveOptions) -> Result<(State, Report)> {
    solve_with(input, opts, &mut crate::mechanics::newton::Reuse::default())
}

/// [`solve()`] with the solver's cache of pattern and symbolic factorisation.
pub fn solve_with(
    input: &State,
    opts: &SolveOptions,
    reuse: &mut crate::mechanics::newton::Reuse,
) -> Result<(State, Report)> {
    let (out, rep) = solve::run(Loaded::new(input.clone())?, opts, reuse)?;
    Ok((out.state, rep))
}

/// `project` of a state: see [`project::run`].
pub fn project(input: &State) -> Result<(State, Report)> {
    let (out, rep) = project::run(Loaded::new(input.clone())?)?;
    Ok((out.state, rep))
}
