//! One load step of the nonlinear FE problem (docs/method.md §4, paper Sec. 3).
//!
//! Unknowns are the current positions `x` of the particles that belong to at
//! least one triangle. Equilibrium `div sigma + f = 0` (eq. 11) in weak form:
//! `R(x) = f_int(x) - f_ext = 0` on the free dofs, with `f_int`, `K = dR/dx`
//! from [`crate::mechanics::element`] (`F = F_act F_old`, eq. 7).
//!
//! * **Dirichlet dofs are eliminated**: a prescribed dof moves to
//!   `xi + t * increment`; its row/column are not in the system. The
//!   reaction at a prescribed dof is `f_int - f_ext` there.
//! * **Free particles** (in no triangle) have no dofs and `u = 0`.
//!   A prescribed condition on a free particle is ignored.
//! * **Unsupported pieces are held still** (docs/method.md §3 rule): the
//!   node-connected pieces whose prescribed dofs leave a rigid mode free, and
//!   the edge-connected sub-pieces hanging on hinge nodes
//!   ([`crate::mechanics::pieces`]). Held pieces get all their dofs
//!   prescribed to a zero increment and are reported.
//! * **Newton–Raphson** with the consistent tangent. The first iteration of a
//!   sub-increment is the tangent predictor `K_ff du_f = -(R_f + K_fp du_p)`
//!   (the prescribed increment enters through the coupling block, evaluated
//!   at the converged state, so the trial state is not built by moving the
//!   boundary alone). Convergence: `||R_f|| <= tol_rel * max(||f_int||, ||f_ext||) + tol_abs`,
//!   or, where round-off does not allow that, the residual stagnating at its
//!   round-off floor ([`at_roundoff`]; reported per step as [`RoundoffExit`]s).
//! * **Linear solver**: sparse Cholesky, then LDL^T, then LU
//!   ([`crate::mechanics::linear_solver`]); the symbolic factorisation is
//!   reused across iterations, sub-increments and — through [`Reuse`] —
//!   steps. The one used is reported. The factorisation runs on
//!   [`NewtonOptions::factor_threads`] threads (the same bits for one count,
//!   round-off between counts: [`crate::mechanics::linear_solver`]); the
//!   element loops run on [`NewtonOptions::threads`] threads and add in
//!   element order, so they give the same bits for every count.
//! * **Line search**: trial states with `J <= 0`, `J_act <= 0` or NaN are
//!   rejected by halving the step (always); with `line_search` on, a step
//!   that increases `||R||` is halved too (up to 10 times, then the best
//!   admissible trial is taken), and with `energy_check` on a step that
//!   increases the energy `sum_e A_X W - f_ext·x` is rejected as well.
//! * **Sub-increments**: if Newton fails (no convergence in `max_iter`,
//!   inversion in the predictor, no admissible trial, singular matrix), the
//!   state returns to the last converged one and the remaining increment is
//!   halved, at most `max_cuts` times in total. The error then names the
//!   sub-increment, the iteration and the worst element.
//! * **Rigid tool** ([`StepProblem::contact`], [`crate::mechanics::contact`]): an
//!   optional penalty term (residual and consistent 2x2 nodal tangent, the
//!   tool at the load factor of the current sub-increment, active set
//!   re-evaluated in every evaluation). When the tool's swept box reaches the
//!   body, the step starts with equal sub-increments limiting the tool's
//!   travel, the pieces the rule above would hold but which lie in the swept
//!   box get weak stabilisation springs instead (so the tool can push them),
//!   and the absolute tolerance gets the penalty forces' round-off floor
//!   `1e-14 eps sqrt(area) sqrt(n)`. Without a tool (or with one that never
//!   comes near) none of this runs and the result is bit-identical.
//!
//! * **Material and triangle** ([`StepProblem::material`],
//!   [`StepProblem::element`], docs/method.md §12.4): neo-Hooke or J2
//!   plasticity, the linear or the F-bar triangle. With J2 the trial state
//!   is `b_e^tr = F_act C F_act^T` from the committed history `C` of each
//!   triangle (`b_e,n` of [`StepProblem::history`] at the step start, then
//!   the state of the last converged sub-increment pulled back to the step
//!   start); a cut sub-increment leaves `C` alone; the end state is
//!   [`StepSolution::history`]. With F-bar the pattern holds the patch
//!   couplings and the element loop runs on one thread.
//!
//! [`solve_step`] runs the step in three parts: `Setup::new` (validation,
//! dof numbering, held pieces, the tool's reach, the pattern cache, `f_ext`,
//! the tolerance), `Setup::sub_increments` (the loop of Newton attempts,
//! `Newton::attempt`) and `Setup::finish` (stresses, reactions, the contact
//! report).

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` deliberately rejects NaN too

use crate::mechanics::assembly::{Pattern, NONE};
use crate::mechanics::contact::{ContactReport, ContactTerm, StepContact};
use crate::mechanics::dynamics::{self, Dynamics, Inertia};
use crate::mechanics::element::{self, ElementError, ElementState, RefGeometry};
use crate::mechanics::fbar::{FbarError, J2Step, Patches, Volume};
use crate::mechanics::linear_solver::LinearSolver;
use crate::mechanics::material::MaterialError;
use crate::mechanics::piece_contact::{PieceContact, PieceTerm};
use crate::mechanics::plasticity::{History, J2State, PlasticityError};
use crate::mechanics::tensor::det;
use crate::{Mat2, Point};
use rayon::prelude::*;
use std::cell::RefCell;
use std::sync::RwLock;
use std::time::Instant;
use thiserror::Error;

pub use crate::mechanics::assembly::NONE as NO_EQUATION;
pub use crate::mechanics::element::ElementKind;
pub use crate::mechanics::linear_solver::{Factorization, Reuse, ReuseStats};
pub use crate::mechanics::material::Material;
pub use crate::mechanics::pieces::{find_held_pieces, HeldPiece, HoldReason};
pub use crate::mechanics::plasticity::GaussHistory;

/// A prescribed displacement increment of this step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prescribed {
    /// Particle index.
    pub node: u32,
    /// 0 = x, 1 = y.
    pub comp: u8,
    /// Displacement increment over the step.
    pub increment: f64,
}

/// Newton options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonOptions {
    /// Relative residual tolerance (to `max(||f_int||, ||f_ext||)`).
    pub tol_rel: f64,
    /// Absolute residual tolerance (force units); `None` =
    /// `1e-14 (mu + lambda) sqrt(total area)` (a round-off floor).
    pub tol_abs: Option<f64>,
    /// Maximum Newton iterations per sub-increment.
    pub max_iter: u32,
    /// Maximum number of halvings of the increment over the step.
    pub max_cuts: u32,
    /// Backtrack when the residual norm grows.
    pub line_search: bool,
    /// What the line search asks of a trial step (with `line_search` on):
    /// a smaller residual norm ([`Merit::Residual`], the default) or a small
    /// enough directional derivative of the energy ([`Merit::Energy`]).
    pub merit: Merit,
    /// Also reject trial steps that increase the total potential energy.
    pub energy_check: bool,
    /// Threads for the element loops (1 = sequential, the default): the
    /// element vectors and matrices of a chunk are computed in parallel and
    /// added in element order, so the results are the same bit for bit for
    /// every count.
    pub threads: usize,
    /// Threads for faer's numeric factorisation (1 = sequential, the
    /// default here; `pfem` uses its `--threads`). Not bit-identical between
    /// counts above about 1e4 nodes: faer's parallel dense kernels sum in
    /// another order; the same count gives the same bits and the difference
    /// is bounded by round-off ([`crate::mechanics::linear_solver`]).
    pub factor_threads: usize,
    /// Growth of the sub-increment after an easy one (docs/method.md §4.4,
    /// [`EASY_ITERATIONS`]): `1` (the default) never grows, so a cut
    /// sub-increment stays cut for the rest of the step and every step
    /// starts with the whole step; `g > 1` multiplies the sub-increment by
    /// `g` after every sub-increment that converged in at most
    /// [`EASY_ITERATIONS`] Newton iterations (up to the whole step, or the
    /// tool's equal sub-increment), and the step starts with
    /// [`NewtonOptions::first_fraction`].
    pub growth: f64,
    /// The smallest sub-increment (fraction of the step) a cut may make; a
    /// cut below it fails the step as running out of cuts does. `0` (the
    /// default): only `max_cuts` limits the cuts.
    pub min_fraction: f64,
    /// The first sub-increment of the step (fraction of the step), used
    /// only with `growth > 1`: the previous step's
    /// [`Growth::next_fraction`]. Default `1`.
    pub first_fraction: f64,
    /// Assemble the tangent in the element loop that evaluates a state
    /// which may start the next iteration (the default; docs/method.md §4.4,
    /// "One element loop per iteration"): the same bits as `false`, one
    /// element loop less per iteration. Never with a tool in reach or
    /// contact between pieces.
    pub fused: bool,
}

/// The line search's test of a trial step `x + s du` (docs/method.md §4.4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Merit {
    /// Accept the step when `||R(x + s du)|| < ||R(x)||`, else halve `s`
    /// (up to 10 times, then the best trial).
    #[default]
    Residual,
    /// Accept the step when the energy's directional derivative along the
    /// Newton direction, `g(s) = du · R(x + s du)`, has fallen to
    /// `|g(s)| <= eta |g(0)|` ([`ENERGY_LS_ETA`] = 0.5) or is still negative (the energy still falls
    /// along `du` at `s`: no step beyond 1 is tried); otherwise `g` changed
    /// sign, the minimum of the energy along `du` lies in `(0, s)`, and `s`
    /// becomes the root of the secant of `g` through `0` and `s`,
    /// `s g(0) / (g(0) - g(s))`, kept in `[0.1 s, 0.9 s]` (at most 5 times,
    /// then the trial with the smallest `|g|`). `g(0) = -du · K du < 0` for
    /// a positive definite tangent. For perfectly plastic flow, where `||R||`
    /// of a full Newton step often grows while Gauss points cross the yield
    /// surface although the step is good, so that halving on `||R||`
    /// shortens it to 1/8..1/32 (docs/method.md §12.4). Crisfield (1991),
    /// *Non-linear Finite Element Analysis of Solids and Structures*, vol.
    /// 1, §9.3.
    Energy,
}

/// The energy line search's tolerance `eta` ([`Merit::Energy`]). Crisfield
/// suggests 0.8; on the Prandtl punch with F-bar (L = 3, 4: total Newton
/// iterations of its 4 steps) 0.3 gave 71, 87; 0.4: 67, 77; 0.5: 63, 82;
/// 0.6: 70, 84; 0.8: 68, 130; 0.95: 164 at L = 3 (the residual search: 92,
/// 150). Measured with tests/mechanics/j2_solve.rs
/// `energy_line_search_on_the_prandtl_punch` (docs/method.md §4.4).
pub const ENERGY_LS_ETA: f64 = 0.5;

impl Merit {
    /// The scene's name (`residual`, `energy`).
    pub fn as_str(self) -> &'static str {
        match self {
            Merit::Residual => "residual",
            Merit::Energy => "energy",
        }
    }
}

/// A sub-increment that converged in at most this many Newton iterations
/// (after its predictor), and in at most half of `max_iter`, is easy: with
/// [`NewtonOptions::growth`] `> 1` the next one grows.
pub const EASY_ITERATIONS: u32 = 4;

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            tol_rel: 1e-10,
            tol_abs: None,
            max_iter: 30,
            max_cuts: 10,
            line_search: true,
            merit: Merit::Residual,
            energy_check: false,
            threads: 1,
            factor_threads: 1,
            growth: 1.0,
            min_fraction: 0.0,
            first_fraction: 1.0,
            fused: true,
        }
    }
}

/// Input of one load step.
#[derive(Clone, Copy, Debug)]
pub struct StepProblem<'a> {
    /// All particles' positions at step start (free particles included).
    pub xi: &'a [Point],
    /// Counter-clockwise triangles (indices into `xi`).
    pub triangles: &'a [[u32; 3]],
    /// `F_old` per triangle (Gauss point), eq. 19.
    pub f_old: &'a [Mat2],
    /// Material: neo-Hooke (no history) or J2 plasticity (docs/method.md §12),
    /// which needs [`StepProblem::history`].
    pub material: Material,
    /// With [`Material::J2`]: the plastic state of each triangle (the rows of
    /// `triangles`) at the step's start ([`GaussHistory`]: `b_e` of the
    /// step-start configuration and the equivalent plastic strain); required
    /// for J2, ignored for neo-Hooke.
    pub history: Option<&'a [GaussHistory]>,
    /// The triangle: linear (the default) or F-bar over nodal patches
    /// (docs/method.md §12.3).
    pub element: ElementKind,
    /// Prescribed displacement increments of this step.
    pub prescribed: &'a [Prescribed],
    /// Body force per current volume (dead over the step, see [`crate::mechanics::element`]).
    pub body_force: Point,
    /// Solver options.
    pub options: NewtonOptions,
    /// Rigid tool of the step ([`crate::mechanics::contact`]): its penalty
    /// term is added to the residual and the tangent of every evaluation,
    /// with the tool at the load factor of the current (sub-)increment; the
    /// step starts with [`StepContact::sub_increments`] equal sub-increments
    /// when the tool's swept box reaches the body; pieces in the swept box
    /// that the held-piece rule would hold get stabilisation springs
    /// instead. `None`: no contact term at all.
    pub contact: Option<&'a StepContact>,
    /// The previous load step's displacement increment per particle (the
    /// rows of `xi`), for the predicted start (`Newton::predicted`, docs/method.md §4.6); `None`:
    /// every step starts with the tangent predictor.
    pub previous: Option<&'a [Point]>,
    /// The increment of the step before the previous one: with it the
    /// predicted start is quadratic ([`predicted_scale`]).
    pub previous2: Option<&'a [Point]>,
    /// Implicit dynamics ([`crate::mechanics::dynamics`], docs/method.md
    /// §13): the inertia of the Bossak scheme is added to every evaluation,
    /// each sub-increment is a time step, loose pieces are not held (their
    /// mass holds them) and there is no predicted start. `None`: quasi-static.
    pub dynamics: Option<Dynamics<'a>>,
    /// Contact between the mesh's pieces ([`crate::mechanics::piece_contact`],
    /// docs/method.md §7 (contact between pieces)): its pairs' penalty term is added to every
    /// evaluation, the pattern holds their couplings, and the step starts
    /// with at least its sub-increments. `None`: no such term.
    pub pieces: Option<&'a PieceContact>,
}

impl<'a> StepProblem<'a> {
    /// A step without body force and tool, with the default options, the
    /// linear triangle and no history (`material`: a [`NeoHooke`](crate::mechanics::material::NeoHooke),
    /// a [`J2`](crate::mechanics::plasticity::J2) or a [`Material`]).
    pub fn new(
        xi: &'a [Point],
        triangles: &'a [[u32; 3]],
        f_old: &'a [Mat2],
        material: impl Into<Material>,
        prescribed: &'a [Prescribed],
    ) -> StepProblem<'a> {
        StepProblem {
            xi,
            triangles,
            f_old,
            material: material.into(),
            history: None,
            element: ElementKind::Linear,
            prescribed,
            body_force: [0.0, 0.0],
            options: NewtonOptions::default(),
            contact: None,
            previous: None,
            previous2: None,
            dynamics: None,
            pieces: None,
        }
    }

    /// The same step with contact between its pieces (`None`: without).
    pub fn with_pieces(self, pieces: Option<&'a PieceContact>) -> StepProblem<'a> {
        StepProblem { pieces, ..self }
    }

    /// The same step with the plastic history `history` (one per triangle).
    pub fn with_history(self, history: Option<&'a [GaussHistory]>) -> StepProblem<'a> {
        StepProblem { history, ..self }
    }

    /// The same step with the triangle `element`.
    pub fn with_element(self, element: ElementKind) -> StepProblem<'a> {
        StepProblem { element, ..self }
    }

    /// The same step with the dynamics `dynamics` (`None`: quasi-static).
    pub fn with_dynamics(self, dynamics: Option<Dynamics<'a>>) -> StepProblem<'a> {
        StepProblem { dynamics, ..self }
    }

    /// The same step with the Newton options `options`.
    pub fn with_options(self, options: NewtonOptions) -> StepProblem<'a> {
        StepProblem { options, ..self }
    }

    /// The same step with the body force `body_force`.
    pub fn with_body_force(self, body_force: Point) -> StepProblem<'a> {
        StepProblem { body_force, ..self }
    }

    /// The same step with the tool `contact`.
    pub fn with_contact(self, contact: Option<&'a StepContact>) -> StepProblem<'a> {
        StepProblem { contact, ..self }
    }

    /// The same step with the previous steps' increments `previous` (the
    /// last step's) and `previous2` (the one before) for the predicted start.
    pub fn with_previous(self, previous: Option<&'a [Point]>, previous2: Option<&'a [Point]>) -> StepProblem<'a> {
        StepProblem {
            previous,
            previous2,
            ..self
        }
    }
}

/// One Newton iteration of the log.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonIter {
    /// Sub-increment (attempt) number, from 0; failed attempts included.
    pub sub_increment: u32,
    /// Load factor the attempt is aiming at (1 = end of step).
    pub load_factor: f64,
    /// Iteration (0 = predictor).
    pub iteration: u32,
    /// `||R_f||` after the update.
    pub residual_norm: f64,
    /// `|du · R|` before the update (the Newton decrement); for the
    /// predictor `|du_f · (R_f + K_fp du_p)|`.
    pub energy_norm: f64,
    /// Line-search step length taken.
    pub step_length: f64,
    /// Factorisation used for this iteration.
    pub factorization: Factorization,
}

/// Result of a load step.
#[derive(Clone, Debug)]
pub struct StepSolution {
    /// Displacement increment per particle (0 for free particles).
    pub u: Vec<Point>,
    /// Total `F` at each Gauss point.
    pub gauss_f: Vec<Mat2>,
    /// Cauchy stress at each Gauss point (with F-bar: `tau / Jbar`, the
    /// stress of the modified gradient).
    pub cauchy: Vec<Mat2>,
    /// Out-of-plane Cauchy stress `sigma33` at each Gauss point.
    pub cauchy_33: Vec<f64>,
    /// Reaction force per particle (nonzero only at prescribed dofs and held pieces).
    pub reactions: Vec<Point>,
    /// Newton log.
    pub log: Vec<NewtonIter>,
    /// The sub-increments that converged at the round-off floor of their
    /// residual, above the tolerance ([`at_roundoff`]); empty when every one
    /// met the tolerance.
    pub roundoff: Vec<RoundoffExit>,
    /// Number of converged sub-increments.
    pub sub_increments: u32,
    /// Number of halvings done.
    pub cuts: u32,
    /// The most robust factorisation that had to be used.
    pub factorization: Factorization,
    /// Pieces held still.
    pub held_pieces: Vec<HeldPiece>,
    /// Particles in no triangle.
    pub free_particles: usize,
    /// Total stored (elastic) energy `sum_e A_X W` at the end: `W(F)` for
    /// neo-Hooke (`W(Fbar)` with F-bar), the elastic `W_e(b_e)` for J2 (not
    /// the dissipation).
    pub energy: f64,
    /// With [`Material::J2`]: the converged plastic state of each triangle at
    /// the end of the step (`b_e` of the end configuration); empty for
    /// neo-Hooke.
    pub history: Vec<GaussHistory>,
    /// Number of equations.
    pub n_equations: usize,
    /// Where the time went.
    pub timings: StepTimings,
    /// Tool contact at the end of the step (with [`StepProblem::contact`] only).
    pub contact: Option<ContactReport>,
    /// The predicted start, when the step had one ([`predicted_scale`]).
    pub prediction: Option<Prediction>,
    /// The pieces with no path to a support ([`find_held_pieces`]): held
    /// still in a quasi-static step (then they are `held_pieces` too, except
    /// those a tool may push), moving under their inertia in a dynamic one.
    pub loose_pieces: Vec<HeldPiece>,
    /// With dynamics: the end of the step's motion.
    pub motion: Option<Motion>,
    /// With [`NewtonOptions::growth`] `> 1`: how the sub-increments grew.
    pub growth: Option<Growth>,
}

/// The velocity and acceleration at the end of a dynamic step.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    /// Velocity per particle.
    pub v: Vec<Point>,
    /// Acceleration per particle.
    pub a: Vec<Point>,
    /// Kinetic energy `1/2 v^T M v` of the mesh's particles (lumped mass of
    /// the step's triangles).
    pub kinetic_energy: f64,
    /// Total mass of the step's triangles.
    pub mass: f64,
}

/// What the adaptive sub-increments did in a step ([`NewtonOptions::growth`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Growth {
    /// The first sub-increment tried (fraction of the step).
    pub first_fraction: f64,
    /// The sub-increment the next step starts with: the last one, grown if
    /// it was easy, at most the whole step.
    pub next_fraction: f64,
    /// How many times a sub-increment grew.
    pub grown: u32,
    /// The smallest sub-increment that converged.
    pub smallest: f64,
}

/// The predicted start of a step ([`predicted_scale`]) and what became of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    /// How the start was extrapolated.
    pub extrapolation: Extrapolation,
    /// `||R_f||` at the predicted start (NaN when an element inverted there).
    pub residual_norm: f64,
    /// The attempt from the predicted start failed, and the step was solved
    /// from the tangent predictor instead (its iterations are in the log as
    /// attempt 0; it is not a cut).
    pub fell_back: bool,
}

/// Relative mismatch up to which this step's prescribed increments count as
/// proportional to the previous step's ([`predicted_scale`]).
pub const PREDICTOR_PROPORTIONALITY: f64 = 1e-6;

/// The predicted start of a step (docs/method.md §4.6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extrapolation {
    /// `s`: this step's prescribed increment over the previous step's.
    pub scale: f64,
    /// `r`: the previous step's prescribed increment over the one before
    /// (`None`: linear start from the previous increment only).
    pub previous_ratio: Option<f64>,
}

impl Extrapolation {
    /// The predicted increment of one dof from the previous increments
    /// `u1` (last step) and `u2` (the one before): the polynomial through
    /// the last two (linear) or three (quadratic) converged states, at this
    /// step's load. In units of the previous step's load increment (steps
    /// `1/r`, `1`, `s`): `du = s u1` (linear), and
    /// `du = s u1 + s (s + 1) (u1 - r u2) / (1 + 1/r)` (quadratic; `2 u1 - u2`
    /// for equal steps).
    pub fn increment(&self, u1: f64, u2: f64) -> f64 {
        let s = self.scale;
        match self.previous_ratio {
            None => s * u1,
            Some(r) => s * u1 + s * (s + 1.0) * (u1 - r * u2) / (1.0 + 1.0 / r),
        }
    }
}

/// `a ≈ k b` over the prescribed dofs `p` of this step (in the mesh, `presc`
/// not NaN, held pieces included at their zero increment): the least-squares
/// `k = sum_p a_p b_p / sum_p b_p^2` when `k > 0` and
/// `max_p |a_p - k b_p| <=` [`PREDICTOR_PROPORTIONALITY`] `max_p |a_p|`; else `None`.
fn proportion(a: impl Fn(usize) -> f64, b: impl Fn(usize) -> f64, presc: &[f64], in_mesh: &[bool]) -> Option<f64> {
    let dofs = || (0..presc.len()).filter(|&d| in_mesh[d / 2] && !presc[d].is_nan());
    let (mut num, mut den, mut amax) = (0.0f64, 0.0f64, 0.0f64);
    for d in dofs() {
        num += a(d) * b(d);
        den += b(d) * b(d);
        amax = amax.max(a(d).abs());
    }
    if !(den > 0.0) || !(amax > 0.0) {
        return None;
    }
    let k = num / den;
    if !(k > 0.0) || !k.is_finite() {
        return None;
    }
    dofs()
        .all(|d| (a(d) - k * b(d)).abs() <= PREDICTOR_PROPORTIONALITY * amax)
        .then_some(k)
}

/// The predicted start of a step (docs/method.md §4.6), or `None` when the
/// step starts with the tangent predictor as without it.
///
/// The free dofs start at `x = xi + du` with `du` from the previous steps'
/// increments of the particle ([`Extrapolation::increment`]; particles keep
/// their rows, so the increments are carried to the new mesh with them);
/// the prescribed dofs start at their prescribed value `xi + du_p`; dofs of
/// particles in no triangle keep `xi`. The scale `s` is this step's
/// prescribed increments over the previous step's increments at the same
/// dofs (`proportion`), and the start is used only when they are
/// proportional with `s > 0`. That excludes step 1 (no previous increment),
/// a changed set of constrained dofs (a newly fixed or held dof moved in
/// the previous step, a newly displaced one did not move as prescribed), a
/// load that changes direction, a step without prescribed motion. The
/// quadratic form needs the increment before too, proportional in the same
/// way (ratio `r`); otherwise the start is linear. A particle that was free
/// (`u = 0`) in a previous step starts with that zero.
pub fn predicted_scale(
    previous: &[Point],
    previous2: Option<&[Point]>,
    presc: &[f64],
    in_mesh: &[bool],
) -> Option<Extrapolation> {
    let u1 = |d: usize| previous[d / 2][d % 2];
    let scale = proportion(|d| presc[d], u1, presc, in_mesh)?;
    let previous_ratio = previous2.and_then(|p2| proportion(u1, |d| p2[d / 2][d % 2], presc, in_mesh));
    Some(Extrapolation { scale, previous_ratio })
}

/// How a Newton attempt starts.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Start {
    /// The tangent predictor at the last converged state.
    Tangent,
    /// The predicted start ([`predicted_scale`]).
    Predicted(Extrapolation),
}

/// Wall-clock time spent in the parts of a step: defined beside [`Reuse`],
/// which keeps the last step's ([`Reuse::last_timings`]).
pub use crate::mechanics::linear_solver::StepTimings;

/// Errors of a load step.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SolveError {
    /// Inconsistent input.
    #[error("invalid step input: {0}")]
    InvalidInput(String),
    /// A triangle is degenerate/clockwise at the step start or F_old inverted.
    #[error("bad element at step start: {0}")]
    BadElement(ElementError),
    /// Newton failed after all allowed cuts. The load factor `t` of a step
    /// runs from 0 to 1 (the fraction of the step's prescribed increment);
    /// the failed sub-increment was to take it from `load_factor_start` (the
    /// last converged one) to `load_factor`. `pipeline::solve` turns this
    /// into the user's message (particles, the load in words, what to change).
    #[error("load step failed in sub-increment {sub_increment} (load factor {load_factor_start} -> {load_factor}), iteration {iteration}, worst element {}: {reason} ({cuts} cuts done)", .worst_element.map_or_else(|| "unknown".to_string(), |e| e.to_string()))]
    NotConverged {
        /// The attempt number in the step, from 0, failed attempts included.
        sub_increment: u32,
        load_factor: f64,
        load_factor_start: f64,
        /// Iteration of the failure (0 = the predictor, which applies the
        /// sub-increment's prescribed displacement).
        iteration: u32,
        worst_element: Option<usize>,
        reason: String,
        cuts: u32,
        /// What failed, for the advice.
        cause: FailureCause,
        /// The step's first attempt, from the predicted start, failed too
        /// (one failed attempt more than `cuts + 1`; [`Prediction::fell_back`]).
        predicted_fallback: bool,
    },
}

/// A sub-increment whose Newton iterations ended at the residual's round-off
/// floor, above the tolerance ([`at_roundoff`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundoffExit {
    /// The attempt number in the step (as [`NewtonIter::sub_increment`]).
    pub sub_increment: u32,
    /// `||R_f||` at the end.
    pub residual_norm: f64,
    /// The round-off floor estimated at the last tangent.
    pub floor: f64,
    /// The tolerance it did not reach.
    pub tolerance: f64,
}

/// How far above its round-off floor a residual may stagnate and still count
/// as converged ([`at_roundoff`]).
pub const ROUNDOFF_FACTOR: f64 = 4.0;

/// Whether Newton has reached the round-off floor of the residual: the
/// residual is within [`ROUNDOFF_FACTOR`] of the floor and the last iteration
/// reduced it by less than a factor 10 (a Newton step that still converges,
/// linearly or quadratically, gains more than that near the solution).
///
/// The floor (docs/method.md §4, "Convergence at every size") is
/// `eps * sqrt(sum_d sum_(e, a -> d) (f_e,a^2 + sum_b (K_e,ab x_b)^2))` over
/// the free dofs `d`: the internal force of an element is computed from
/// coordinates `x_b` that carry a relative rounding error `eps`, which
/// perturbs its force `f_e,a` by about `sum_b K_e,ab eps x_b`, plus the
/// rounding `eps f_e,a` of the force itself; these are independent between
/// elements and dofs, so they add in squares. The floor grows with the
/// number of dofs and with the size of the coordinates (the body's extent,
/// not the mesh size), while the relative tolerance grows only with the
/// force norm: at 1e5 particles the two meet. Measured on the punched strip
/// (release of 2026-12-17): at 3,008 particles the floor is 1.1e-9 against a
/// tolerance of 1.2e-8; at 100,316 it is 6.5e-9 against 5.1e-9; at 289,824,
/// 1.1e-8 against 4.0e-9, and the residual stagnated at 6.5e-9 and 6.1e-9
/// (0.58 and 0.55 of the estimate), where the tolerance alone failed the
/// step after 8 cuts.
pub fn at_roundoff(rnorm: f64, before: f64, floor: f64) -> bool {
    rnorm <= ROUNDOFF_FACTOR * floor && rnorm > 0.1 * before
}

/// Why the last Newton attempt of a failed step failed.
#[derive(Debug, Clone, PartialEq)]
pub enum FailureCause {
    /// An element inverted or degenerated (in the predictor at iteration 0,
    /// or in every trial of the line search).
    Element(ElementError),
    /// `max_iter` iterations without convergence; the residual norm after
    /// the predictor (`first`) and after the last iteration (`last`).
    NoConvergence { first: f64, last: f64 },
    /// Anything else: a non-finite residual, a singular matrix, no admissible
    /// line-search trial.
    Other,
}

/// A failure of the J2 point of element `element` as an element error (as
/// [`element::evaluate_j2`] reports it).
fn plasticity_error(element: usize, e: PlasticityError) -> ElementError {
    match e {
        PlasticityError::NonPositiveJ { j } => ElementError::InvertedActual { element, j_act: j },
        PlasticityError::NonFinite => ElementError::NonFinite { element },
        source => ElementError::Plasticity { element, source },
    }
}

/// Triangles per chunk of the element loop ([`Ctx::evaluate`]): with more
/// than one thread a chunk's elements are evaluated in parallel, then added
/// in order.
const ASSEMBLY_CHUNK: usize = 8192;

/// One element's state and, where a tangent is assembled, its stiffness.
type ElementResult = (ElementState, Option<[[f64; 6]; 6]>);

/// Per-call work arrays (allocated once per step).
struct Work {
    x: Vec<Point>,
    x_trial: Vec<Point>,
    r_full: Vec<f64>,
    r_trial: Vec<f64>,
    kvals: Vec<f64>,
    rhs: Vec<f64>,
    du: Vec<f64>,
}

/// The discrete system of a step: the problem, the reference geometry of
/// its triangles, the dof numbering and the loads.
struct Ctx<'a> {
    p: &'a StepProblem<'a>,
    geoms: Vec<RefGeometry>,
    eq: Vec<u32>,
    /// Prescribed increment per dof (NaN = not prescribed).
    presc: Vec<f64>,
    f_ext: Vec<f64>,
    /// Tool contact (None: the code path is skipped entirely).
    contact: Option<ContactTerm<'a>>,
    /// Contact between pieces (None: the code path is skipped entirely).
    pieces: Option<PieceTerm<'a>>,
    /// With dynamics: the inertia of the current time (sub-)step, set by
    /// each Newton attempt (None: quasi-static, the code path is skipped).
    inertia: RefCell<Option<Inertia>>,
    /// With dynamics: the lumped mass per dof (empty otherwise).
    mass: Vec<f64>,
    /// With J2: the plastic history of each triangle at the last converged
    /// (sub-)increment, pulled back to the step start (the `C_p^{-1}`
    /// argument of [`crate::mechanics::plasticity::J2::evaluate`] with the
    /// relative gradient `F_act`; at the step start it is `b_e,n`). Replaced
    /// by [`Ctx::commit`] when a sub-increment converges, left alone when it
    /// is cut. Empty for neo-Hooke.
    hist: RwLock<Vec<History>>,
    /// With the F-bar triangle: the step's patches (step-start geometry,
    /// `F_old`, nodal volumes).
    patches: Option<Patches>,
    /// With the F-bar triangle: `theta` of each triangle at the step start.
    theta0: Vec<f64>,
    /// With J2: the material points of the last [`Ctx::commit`] (the
    /// converged state: stress, `b_e`), for [`Setup::finish`].
    points: RwLock<Vec<J2State>>,
    /// Threads of [`Ctx::evaluate`]'s element loop: `options.threads`, or 1
    /// while the symbolic factorisation runs on its own thread before the
    /// first solve (the Newton loop sets it, [`Newton::loop_threads`]). The
    /// loop's sums are the same for every count.
    loop_threads: std::cell::Cell<usize>,
}

struct Eval {
    energy: f64,
    fint_norm: f64,
    /// The residual's round-off floor at this state ([`Ctx::evaluate`]);
    /// computed only where the tangent is assembled (NaN elsewhere).
    floor: f64,
    /// Contact + stabilisation energy (included in `energy`).
    contact_energy: f64,
    /// The inertia potential of a dynamic step (included in `energy`).
    inertia_energy: f64,
}

impl Ctx<'_> {
    /// Evaluates all elements at `x`: `r_full = f_int - f_ext` over all dofs;
    /// optionally assembles K into `kvals` and adds `K_fp du_p` into `rhs_fp`.
    fn evaluate(
        &self,
        x: &[Point],
        r_full: &mut [f64],
        mut k: Option<(&Pattern, &mut [f64])>,
        mut rhs_fp: Option<(&mut [f64], f64)>,
    ) -> Result<Eval, ElementError> {
        r_full.iter_mut().for_each(|v| *v = 0.0);
        if let Some((_, vals)) = k.as_mut() {
            vals.iter_mut().for_each(|v| *v = 0.0);
        }
        let mut energy = 0.0;
        // Squared round-off of each dof's residual (see the doc of `floor`).
        let mut floor_sq = if k.is_some() {
            vec![0.0; r_full.len()]
        } else {
            Vec::new()
        };
        let tangent = k.is_some() || rhs_fp.is_some();
        if let Some(pt) = &self.patches {
            energy = self.fbar_part(pt, x, r_full, &mut k, &mut rhs_fp, &mut floor_sq)?;
        } else {
            let (tris, geoms, f_old, material) = (self.p.triangles, &self.geoms[..], self.p.f_old, &self.p.material);
            let hist_guard = self.hist.read().expect("history lock");
            let hist: &[History] = &hist_guard;
            // The element vectors and matrices of a chunk of triangles, computed
            // in parallel with more than one thread; then added in element order,
            // so the sums are the same bit for bit for every thread count.
            let element_of = |t: usize| -> Result<ElementResult, ElementError> {
                let tri = tris[t];
                let xe = [x[tri[0] as usize], x[tri[1] as usize], x[tri[2] as usize]];
                let st = match material {
                    Material::NeoHooke(m) => element::evaluate(t, &geoms[t], xe, &f_old[t], m)?,
                    Material::J2(m) => element::evaluate_j2(t, &geoms[t], xe, &f_old[t], m, &hist[t])?.0,
                };
                let ke = tangent.then(|| element::stiffness(&st));
                Ok((st, ke))
            };
            let threads = self.loop_threads.get();
            let mut chunk = Vec::new();
            for lo in (0..tris.len()).step_by(ASSEMBLY_CHUNK) {
                let hi = (lo + ASSEMBLY_CHUNK).min(tris.len());
                if threads > 1 {
                    (lo..hi).into_par_iter().map(element_of).collect_into_vec(&mut chunk);
                } else {
                    chunk.clear();
                    chunk.extend((lo..hi).map(element_of));
                }
                for (t, res) in (lo..hi).zip(chunk.drain(..)) {
                    let tri = &tris[t];
                    let xe = [x[tri[0] as usize], x[tri[1] as usize], x[tri[2] as usize]];
                    let (st, ke) = res?;
                    energy += st.energy;
                    for a in 0..6 {
                        r_full[2 * tri[a / 2] as usize + a % 2] += st.f_int[a];
                    }
                    if let Some(ke) = ke {
                        if !floor_sq.is_empty() {
                            for a in 0..6 {
                                let mut e2 = st.f_int[a] * st.f_int[a];
                                for b in 0..6 {
                                    let v = ke[a][b] * xe[b / 2][b % 2];
                                    e2 += v * v;
                                }
                                floor_sq[2 * tri[a / 2] as usize + a % 2] += e2;
                            }
                        }
                        if let Some((pat, vals)) = k.as_mut() {
                            pat.add_element(vals, t, &ke);
                        }
                        if let Some((rhs, scale)) = rhs_fp.as_mut() {
                            let mut dup = [0.0; 6];
                            let mut any = false;
                            for b in 0..6 {
                                let v = self.presc[2 * tri[b / 2] as usize + b % 2];
                                if !v.is_nan() && v != 0.0 {
                                    dup[b] = v * *scale;
                                    any = true;
                                }
                            }
                            if any {
                                for a in 0..6 {
                                    let e = self.eq[2 * tri[a / 2] as usize + a % 2];
                                    if e != NONE {
                                        rhs[e as usize] += (0..6).map(|b| ke[a][b] * dup[b]).sum::<f64>();
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        let mut fint_norm = r_full.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut inertia_energy = 0.0;
        if let Some(inr) = self.inertia.borrow().as_ref() {
            // The inertia force, potential and mass tangent of the Bossak
            // step ([`crate::mechanics::dynamics`]); the force's round-off
            // (its own and that of `c m x`) joins the floor.
            let c = inr.tangent_factor();
            let mut f2 = 0.0;
            for d in 0..r_full.len() {
                let m = inr.mass[d];
                if m == 0.0 {
                    continue;
                }
                let xd = x[d / 2][d % 2];
                let f = inr.force(d, xd);
                r_full[d] += f;
                f2 += f * f;
                inertia_energy += inr.potential(d, xd);
                let e = self.eq[d];
                if e != NONE {
                    if let Some((pat, vals)) = k.as_mut() {
                        vals[pat.diag()[e as usize] as usize] += c * m;
                    }
                    if !floor_sq.is_empty() {
                        let cx = c * m * xd;
                        floor_sq[d] += f * f + cx * cx;
                    }
                }
            }
            fint_norm = fint_norm.max(f2.sqrt());
            energy += inertia_energy;
        }
        let floor = if floor_sq.is_empty() {
            f64::NAN
        } else {
            let free: f64 = (self.eq.iter().zip(&floor_sq))
                .filter(|(&e, _)| e != NONE)
                .map(|(_, v)| v)
                .sum();
            f64::EPSILON * free.sqrt()
        };
        let mut contact_energy = 0.0;
        if let Some(cc) = &self.contact {
            contact_energy = cc.add(self.p.xi, x, r_full, k.as_mut().map(|(_, v)| &mut **v));
            energy += contact_energy;
        }
        if let Some(pt) = &self.pieces {
            let e = pt.add(x, r_full, k.as_mut().map(|(_, v)| &mut **v));
            contact_energy += e;
            energy += e;
        }
        let mut ext_work = 0.0;
        for d in 0..r_full.len() {
            r_full[d] -= self.f_ext[d];
            ext_work += self.f_ext[d] * x[d / 2][d % 2];
        }
        Ok(Eval {
            energy: energy - ext_work,
            fint_norm,
            floor,
            contact_energy,
            inertia_energy,
        })
    }

    fn residual_norm(&self, r_full: &[f64]) -> f64 {
        let mut s = 0.0;
        for (d, &e) in self.eq.iter().enumerate() {
            if e != NONE {
                s += r_full[d] * r_full[d];
            }
        }
        s.sqrt()
    }

    /// The F-bar triangle's part of [`Ctx::evaluate`] (docs/method.md §12.3,
    /// [`crate::mechanics::fbar`]): adds the internal force into `r_full`,
    /// the stiffness entries into `k` (through [`Pattern::slot`]: the patch
    /// pattern holds every entry), `K_fp du_p` into `rhs_fp` and the
    /// round-off estimate into `floor_sq` (per entry `(K_ij x_j)^2`, plus
    /// `R_i^2`: the element-by-element form of the linear triangle's floor,
    /// with the patch's entries in place of the element's). Returns
    /// `sum_e A_X W(Fbar_e)`. Runs on one thread.
    fn fbar_part(
        &self,
        pt: &Patches,
        x: &[Point],
        r_full: &mut [f64],
        k: &mut Option<(&Pattern, &mut [f64])>,
        rhs_fp: &mut Option<(&mut [f64], f64)>,
        floor_sq: &mut [f64],
    ) -> Result<f64, ElementError> {
        let hist = self.hist.read().expect("history lock");
        let st = match &self.p.material {
            Material::NeoHooke(m) => pt.evaluate(x, m).map_err(|e| match e {
                FbarError::Geometry(g) => g,
                FbarError::Material { element, source } => match source {
                    MaterialError::NonPositiveJ { j } => ElementError::InvertedTotal { element, j },
                    _ => ElementError::NonFinite { element },
                },
            })?,
            Material::J2(m) => pt
                .evaluate(
                    x,
                    &J2Step {
                        model: *m,
                        history: &hist,
                        theta0: &self.theta0,
                    },
                )
                .map_err(|e| match e {
                    FbarError::Geometry(g) => g,
                    FbarError::Material { element, source } => plasticity_error(element, source),
                })?,
        };
        let r = pt.residual(&st);
        for (a, b) in r_full.iter_mut().zip(&r) {
            *a += b;
        }
        if k.is_some() || rhs_fp.is_some() {
            let (eq, presc) = (&self.eq, &self.presc);
            pt.stiffness(&st, |i, j, v| {
                if !floor_sq.is_empty() {
                    let q = v * x[j / 2][j % 2];
                    floor_sq[i] += q * q;
                }
                let ei = eq[i];
                if ei == NONE {
                    return;
                }
                let ej = eq[j];
                if ej != NONE {
                    if let Some((pat, vals)) = k.as_mut() {
                        let slot = pat.slot(ei, ej);
                        assert!(slot != NONE, "the patch pattern holds every F-bar entry ({i}, {j})");
                        vals[slot as usize] += v;
                    }
                } else if let Some((rhs, scale)) = rhs_fp.as_mut() {
                    let pv = presc[j];
                    if !pv.is_nan() && pv != 0.0 {
                        rhs[ei as usize] += v * (pv * *scale);
                    }
                }
            });
            if !floor_sq.is_empty() {
                for (f, v) in floor_sq.iter_mut().zip(&r) {
                    *f += v * v;
                }
            }
        }
        Ok(pt.energy(&st))
    }

    /// The material points of every triangle at `x` from the committed
    /// history (J2 only), in triangle order.
    fn j2_points(&self, x: &[Point]) -> Result<Vec<J2State>, ElementError> {
        let Material::J2(m) = &self.p.material else {
            return Ok(Vec::new());
        };
        let hist = self.hist.read().expect("history lock");
        if let Some(pt) = &self.patches {
            let step = J2Step {
                model: *m,
                history: &hist,
                theta0: &self.theta0,
            };
            return pt
                .kinematics(x)?
                .iter()
                .enumerate()
                .map(|(e, k)| step.point(e, k.theta, &k.f_act).map_err(|s| plasticity_error(e, s)))
                .collect();
        }
        let (tris, geoms, f_old) = (self.p.triangles, &self.geoms, self.p.f_old);
        let one = |t: usize| {
            let tri = tris[t];
            let xe = [x[tri[0] as usize], x[tri[1] as usize], x[tri[2] as usize]];
            element::evaluate_j2(t, &geoms[t], xe, &f_old[t], m, &hist[t]).map(|(_, s)| s)
        };
        if self.p.options.threads > 1 {
            (0..tris.len()).into_par_iter().map(one).collect()
        } else {
            (0..tris.len()).map(one).collect()
        }
    }

    /// A sub-increment converged at `x`: its material points become the
    /// committed history (J2; nothing for neo-Hooke).
    fn commit(&self, x: &[Point]) -> Result<(), ElementError> {
        if !self.p.material.has_history() {
            return Ok(());
        }
        let pts = self.j2_points(x)?;
        *self.hist.write().expect("history lock") = pts.iter().map(|s| s.history).collect();
        *self.points.write().expect("history lock") = pts;
        Ok(())
    }

    /// Element with the smallest J at `x` (or the first failing element).
    fn worst_element(&self, x: &[Point]) -> Option<usize> {
        let mut worst = None;
        let mut jmin = f64::INFINITY;
        let hist = self.hist.read().expect("history lock");
        for (t, tri) in self.p.triangles.iter().enumerate() {
            let xe = [x[tri[0] as usize], x[tri[1] as usize], x[tri[2] as usize]];
            let st = match &self.p.material {
                Material::NeoHooke(m) => element::evaluate(t, &self.geoms[t], xe, &self.p.f_old[t], m),
                Material::J2(m) => {
                    element::evaluate_j2(t, &self.geoms[t], xe, &self.p.f_old[t], m, &hist[t]).map(|(st, _)| st)
                }
            };
            match st {
                Ok(st) => {
                    if st.j < jmin {
                        jmin = st.j;
                        worst = Some(t);
                    }
                }
                Err(_) => return Some(t),
            }
        }
        worst
    }

    /// The trial state `x_trial = x + s du` on the free dofs. With
    /// `Some(t)` the prescribed dofs go to `xi + t * increment` exactly,
    /// else they keep `x`.
    fn trial(&self, w: &mut Work, s: f64, prescribed_at: Option<f64>) {
        w.x_trial.copy_from_slice(&w.x);
        for (d, &e) in self.eq.iter().enumerate() {
            if e != NONE {
                w.x_trial[d / 2][d % 2] += s * w.du[e as usize];
            } else if let Some(t) = prescribed_at {
                if !self.presc[d].is_nan() {
                    w.x_trial[d / 2][d % 2] = self.p.xi[d / 2][d % 2] + t * self.presc[d];
                }
            }
        }
    }
}

/// Solves one load step (with the problem's tool, if any), reusing and
/// updating `reuse` (pass `&mut Reuse::default()` for a fresh cache; the
/// results do not depend on it).
pub fn solve_step(p: &StepProblem, reuse: &mut Reuse) -> Result<StepSolution, SolveError> {
    let t0 = Instant::now();
    let setup = Setup::new(p, reuse)?;
    let t_setup = t0.elapsed().as_secs_f64();
    let converged = setup.sub_increments(reuse)?;
    let t1 = Instant::now();
    let pattern = setup.t_pattern;
    let mut sol = setup.finish(converged)?;
    let tm = &mut sol.timings;
    tm.finish = t1.elapsed().as_secs_f64();
    tm.setup = t_setup;
    tm.pattern = pattern;
    tm.total = t0.elapsed().as_secs_f64();
    reuse.last_timings = *tm;
    Ok(sol)
}

/// The discrete system of step `p` at the positions `x` (all particles),
/// with the history of the step's start: the residual `f_int - f_ext` (plus
/// the tool's and the inertia's terms, as in the solve) over all dofs, the
/// tangent's entries on the free equations as `(row, column, value)`, and
/// the equation number of each dof ([`NONE`] for prescribed dofs, held
/// pieces and free particles). For checks of the assembled tangent (finite
/// differences of the residual); the solve never calls it.
pub fn system_at(p: &StepProblem, x: &[Point]) -> Result<AssembledSystem, SolveError> {
    if x.len() != p.xi.len() {
        return Err(SolveError::InvalidInput(format!(
            "{} positions for {} particles",
            x.len(),
            p.xi.len()
        )));
    }
    let mut reuse = Reuse::default();
    let setup = Setup::new(p, &mut reuse)?;
    let ctx = &setup.ctx;
    let pattern = reuse.pattern();
    let mut r = vec![0.0; 2 * x.len()];
    let mut vals = vec![0.0; pattern.nnz()];
    if let Some(cc) = &ctx.contact {
        cc.place_at(1.0);
    }
    ctx.evaluate(x, &mut r, Some((pattern, &mut vals)), None)
        .map_err(SolveError::BadElement)?;
    let sym = pattern.symbolic();
    let (cp, ri) = (sym.col_ptr(), sym.row_idx());
    let mut entries = Vec::with_capacity(vals.len());
    for c in 0..pattern.n_eq() {
        for k in cp[c]..cp[c + 1] {
            entries.push((ri[k], c, vals[k]));
        }
    }
    Ok(AssembledSystem {
        residual: r,
        entries,
        eq: ctx.eq.clone(),
        nnz: pattern.nnz(),
    })
}

/// The output of [`system_at`].
#[derive(Clone, Debug)]
pub struct AssembledSystem {
    /// `f_int - f_ext` per dof (`2 particle + component`).
    pub residual: Vec<f64>,
    /// The tangent on the free equations, `(row, column, value)`.
    pub entries: Vec<(usize, usize, f64)>,
    /// The equation number of each dof ([`NONE`]: none).
    pub eq: Vec<u32>,
    /// Stored entries of the pattern (both triangles).
    pub nnz: usize,
}

/// Checks the input of a step (positions, triangles, `F_old`, prescribed
/// increments, material, body force, options, tool).
fn validate(p: &StepProblem) -> Result<(), SolveError> {
    let n = p.xi.len();
    if let Some(i) = p.xi.iter().position(|q| !q[0].is_finite() || !q[1].is_finite()) {
        return Err(SolveError::InvalidInput(format!(
            "particle {i} has a non-finite position"
        )));
    }
    for (t, tri) in p.triangles.iter().enumerate() {
        if let Some(&a) = tri.iter().find(|&&a| a as usize >= n) {
            return Err(SolveError::InvalidInput(format!(
                "triangle {t} references particle {a}, only {n} particles"
            )));
        }
        if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
            return Err(SolveError::InvalidInput(format!(
                "triangle {t} repeats a particle: {tri:?}"
            )));
        }
    }
    if p.f_old.len() != p.triangles.len() {
        return Err(SolveError::InvalidInput(format!(
            "{} F_old values for {} triangles",
            p.f_old.len(),
            p.triangles.len()
        )));
    }
    for (t, f) in p.f_old.iter().enumerate() {
        if !f.iter().all(|v| v.is_finite()) || !(det(f) > 0.0) {
            return Err(SolveError::InvalidInput(format!(
                "F_old of triangle {t} is not finite or has det <= 0: {f:?}"
            )));
        }
    }
    for (k, pr) in p.prescribed.iter().enumerate() {
        if pr.node as usize >= n || pr.comp > 1 || !pr.increment.is_finite() {
            return Err(SolveError::InvalidInput(format!(
                "prescribed entry {k} (particle {}, component {}, increment {}) is out of range or not finite",
                pr.node, pr.comp, pr.increment
            )));
        }
    }
    for prev in [p.previous, p.previous2].into_iter().flatten() {
        if prev.len() != n {
            return Err(SolveError::InvalidInput(format!(
                "the previous increment has {} rows for {n} particles",
                prev.len()
            )));
        }
        if let Some(i) = prev.iter().position(|q| !q[0].is_finite() || !q[1].is_finite()) {
            return Err(SolveError::InvalidInput(format!(
                "the previous increment of particle {i} is not finite"
            )));
        }
    }
    p.material
        .validate()
        .map_err(|e| SolveError::InvalidInput(e.to_string()))?;
    if p.material.has_history() {
        let Some(h) = p.history else {
            return Err(SolveError::InvalidInput(
                "the J2 material needs the plastic history of each triangle (StepProblem::history)".into(),
            ));
        };
        if h.len() != p.triangles.len() {
            return Err(SolveError::InvalidInput(format!(
                "{} plastic histories for {} triangles",
                h.len(),
                p.triangles.len()
            )));
        }
        for (t, g) in h.iter().enumerate() {
            g.check()
                .map_err(|e| SolveError::InvalidInput(format!("plastic history of triangle {t} ({:?}): {e}", g)))?;
        }
    }

    if !p.body_force[0].is_finite() || !p.body_force[1].is_finite() {
        return Err(SolveError::InvalidInput("body force is not finite".into()));
    }
    let o = &p.options;
    if !(o.tol_rel >= 0.0)
        || o.max_iter == 0
        || o.tol_abs.is_some_and(|t| !(t >= 0.0))
        || !(o.growth >= 1.0 && o.growth.is_finite())
        || !(o.min_fraction >= 0.0 && o.min_fraction < 1.0)
        || !(o.first_fraction > 0.0 && o.first_fraction <= 1.0)
    {
        return Err(SolveError::InvalidInput(format!("invalid Newton options {o:?}")));
    }
    if let Some(dy) = &p.dynamics {
        let ab = dy.scheme.alpha_b;
        if !(dy.density > 0.0)
            || !dy.density.is_finite()
            || !(dy.dt > 0.0)
            || !dy.dt.is_finite()
            || !(-1.0 / 3.0..=0.0).contains(&ab)
        {
            return Err(SolveError::InvalidInput(format!(
                "dynamics: density {} and time step {} must be finite and > 0, alpha_b {ab} in [-1/3, 0]",
                dy.density, dy.dt
            )));
        }
        for (what, rows) in [("velocity", Some(dy.v)), ("acceleration", dy.a)] {
            let Some(rows) = rows else { continue };
            if rows.len() != n {
                return Err(SolveError::InvalidInput(format!(
                    "dynamics: the {what} has {} rows for {n} particles",
                    rows.len()
                )));
            }
            if let Some(i) = rows.iter().position(|q| !q[0].is_finite() || !q[1].is_finite()) {
                return Err(SolveError::InvalidInput(format!(
                    "dynamics: the {what} of particle {i} is not finite"
                )));
            }
        }
    }
    if let Some(c) = p.contact {
        if !(c.eps > 0.0) || !c.eps.is_finite() || !(c.spacing > 0.0) || !(c.k_stab >= 0.0) || c.path.polygon.len() < 3
        {
            return Err(SolveError::InvalidInput(format!(
                "tool contact: penalty {} and spacing {} must be > 0, stabilisation {} >= 0, polygon needs >= 3 vertices ({} given)",
                c.eps,
                c.spacing,
                c.k_stab,
                c.path.polygon.len()
            )));
        }
    }
    Ok(())
}

/// Per-dof prescribed increments (NaN = none); conditions on free particles are ignored.
fn prescribed_per_dof(p: &StepProblem, in_mesh: &[bool]) -> Result<Vec<f64>, SolveError> {
    let mut presc = vec![f64::NAN; 2 * p.xi.len()];
    for pr in p.prescribed {
        let d = 2 * pr.node as usize + pr.comp as usize;
        if !in_mesh[pr.node as usize] {
            continue;
        }
        if !presc[d].is_nan() && presc[d] != pr.increment {
            return Err(SolveError::InvalidInput(format!(
                "particle {} component {} prescribed twice with different increments ({} and {})",
                pr.node, pr.comp, presc[d], pr.increment
            )));
        }
        presc[d] = pr.increment;
    }
    Ok(presc)
}

/// Equation numbers of the free dofs (in the mesh, not prescribed), in dof
/// order; [`NONE`] for the others. Returns the numbering and the count.
fn number_equations(in_mesh: &[bool], presc: &[f64]) -> (Vec<u32>, usize) {
    let mut eq = vec![NONE; presc.len()];
    let mut n_eq = 0usize;
    for d in 0..presc.len() {
        if in_mesh[d / 2] && presc[d].is_nan() {
            eq[d] = n_eq as u32;
            n_eq += 1;
        }
    }
    (eq, n_eq)
}

/// The body force as nodal forces `f_ext` per dof, and the total reference area.
fn external_forces(p: &StepProblem, geoms: &[RefGeometry]) -> (Vec<f64>, f64) {
    let mut f_ext = vec![0.0; 2 * p.xi.len()];
    let mut total_area = 0.0;
    for (t, tri) in p.triangles.iter().enumerate() {
        let b = element::body_force(&geoms[t], p.body_force);
        total_area += geoms[t].area;
        for a in 0..6 {
            f_ext[2 * tri[a / 2] as usize + a % 2] += b[a];
        }
    }
    (f_ext, total_area)
}

/// Where the tool reaches the body in a step.
struct ToolReach {
    /// The tool's swept box.
    bbox: [f64; 4],
    /// Particles of the held pieces in the box, which get stabilisation springs instead (sorted).
    stab_nodes: Vec<u32>,
    /// Number of those pieces.
    stabilised_pieces: usize,
}

/// Does the tool's swept box reach the body (a particle in the mesh)? Then
/// the held pieces in the box are taken out of `held` (the tool may push them).
fn tool_reach(c: &StepContact, xi: &[Point], in_mesh: &[bool], held: &mut Vec<HeldPiece>) -> Option<ToolReach> {
    let sb = c.swept_box();
    let inb = |q: &Point| q[0] >= sb[0] && q[0] <= sb[2] && q[1] >= sb[1] && q[1] <= sb[3];
    if !(0..xi.len()).any(|i| in_mesh[i] && inb(&xi[i])) {
        return None;
    }
    let (pushed, kept): (Vec<HeldPiece>, Vec<HeldPiece>) = std::mem::take(held)
        .into_iter()
        .partition(|h| h.nodes.iter().any(|&v| inb(&xi[v as usize])));
    *held = kept;
    let mut stab_nodes: Vec<u32> = pushed.iter().flat_map(|h| h.nodes.iter().copied()).collect();
    stab_nodes.sort_unstable();
    stab_nodes.dedup();
    Some(ToolReach {
        bbox: sb,
        stab_nodes,
        stabilised_pieces: pushed.len(),
    })
}

/// Velocity and acceleration per dof at the start of a dynamic step: the
/// given ones, or (no acceleration given) the one of the balance at the
/// start, `a = M^-1 (f_ext - f_int(xi))` on the free dofs
/// ([`dynamics::initial_acceleration`]).
fn start_motion(ctx: &Ctx, dy: &Dynamics) -> Result<(Vec<f64>, Vec<f64>), SolveError> {
    let v: Vec<f64> = dy.v.iter().flatten().copied().collect();
    let a = match dy.a {
        Some(a) => a.iter().flatten().copied().collect(),
        None => {
            if let Some(cc) = &ctx.contact {
                cc.place_at(0.0);
            }
            let mut r = vec![0.0; 2 * ctx.p.xi.len()];
            ctx.evaluate(ctx.p.xi, &mut r, None, None)
                .map_err(SolveError::BadElement)?;
            let free: Vec<bool> = ctx.eq.iter().map(|&e| e != NONE).collect();
            dynamics::initial_acceleration(&r, &ctx.mass, &free)
        }
    };
    Ok((v, a))
}

/// What the setup of a step fixes for its sub-increments and its finish.
struct Setup<'a> {
    ctx: Ctx<'a>,
    /// Particle is in at least one triangle.
    in_mesh: Vec<bool>,
    free_particles: usize,
    held_pieces: Vec<HeldPiece>,
    /// Held pieces in the tool's swept box, on stabilisation springs instead.
    stabilised_pieces: usize,
    /// Equal sub-increments the tool's travel requires (1 without a tool in reach).
    tool_subs: u32,
    /// Absolute residual tolerance.
    tol_abs: f64,
    n_eq: usize,
    /// The predicted start, when the step has one.
    predicted: Option<Extrapolation>,
    /// The pieces with no path to a support (held unless dynamic).
    loose_pieces: Vec<HeldPiece>,
    /// With dynamics: velocity and acceleration per dof at the step's start.
    start_motion: Option<(Vec<f64>, Vec<f64>)>,
    /// Seconds of [`Reuse::prepare`] ([`StepTimings::pattern`]).
    t_pattern: f64,
}

impl<'a> Setup<'a> {
    /// Validation, dof numbering, held pieces, the tool's reach, the pattern
    /// cache (`reuse` is rebuilt when the mesh or the numbering changed),
    /// `f_ext` and the absolute tolerance.
    fn new(p: &'a StepProblem<'a>, reuse: &mut Reuse) -> Result<Setup<'a>, SolveError> {
        validate(p)?;
        let contact = p.contact;
        let n = p.xi.len();
        let nt = p.triangles.len();
        let mut geoms = Vec::with_capacity(nt);
        for (t, tri) in p.triangles.iter().enumerate() {
            let g = RefGeometry::new(t, [p.xi[tri[0] as usize], p.xi[tri[1] as usize], p.xi[tri[2] as usize]])
                .map_err(SolveError::BadElement)?;
            geoms.push(g);
        }
        let mut in_mesh = vec![false; n];
        for tri in p.triangles {
            for &a in tri {
                in_mesh[a as usize] = true;
            }
        }
        let free_particles = in_mesh.iter().filter(|&&m| !m).count();
        let mut presc = prescribed_per_dof(p, &in_mesh)?;
        let mask: Vec<bool> = presc.iter().map(|v| !v.is_nan()).collect();
        let mut held_pieces = find_held_pieces(p.xi, p.triangles, &mask);
        let loose_pieces = held_pieces.clone();
        if p.dynamics.is_some() {
            // Dynamics: a loose piece moves under its inertia; its mass
            // makes the effective tangent positive definite.
            held_pieces.clear();
        }
        // Tool: does its swept box reach the body? Pieces it may push are not held.
        let reach = contact.and_then(|c| tool_reach(c, p.xi, &in_mesh, &mut held_pieces));
        for h in &held_pieces {
            for &v in &h.nodes {
                presc[2 * v as usize] = 0.0;
                presc[2 * v as usize + 1] = 0.0;
            }
        }
        let (eq, n_eq) = number_equations(&in_mesh, &presc);
        let t_pattern = Instant::now();
        // Contact between pieces couples particles of different triangles:
        // the pattern is built over the triangles and its pairs' groups.
        let groups = p.pieces.map(|pc| [p.triangles, &pc.pattern_groups()].concat());
        reuse.prepare(
            groups.as_deref().unwrap_or(p.triangles),
            &eq,
            n_eq,
            p.element == ElementKind::FBar,
            p.options.factor_threads,
            p.options.threads.max(p.options.factor_threads) > 1,
        );
        let t_pattern = t_pattern.elapsed().as_secs_f64();
        let (f_ext, total_area) = external_forces(p, &geoms);
        let stabilised_pieces = reach.as_ref().map_or(0, |r| r.stabilised_pieces);
        let contact_box = reach.as_ref().map(|r| r.bbox);
        let term = match (contact, reach) {
            (Some(c), Some(r)) => Some(ContactTerm::new(
                c,
                reuse.pattern(),
                &eq,
                &in_mesh,
                r.stab_nodes,
                r.bbox,
            )),
            _ => None,
        };
        let tool_subs = match &term {
            Some(cc) => cc.step().sub_increments(),
            None => 1,
        };
        let tool_subs = match p.pieces {
            Some(pc) if !pc.pairs.is_empty() => tool_subs.max(pc.sub_increments),
            _ => tool_subs,
        };
        // The predicted start: not with the tool in reach (its sub-increments
        // and active set change over the step).
        let predicted = match (&term, p.previous, &p.dynamics) {
            (None, Some(prev), None) => predicted_scale(prev, p.previous2, &presc, &in_mesh),
            _ => None,
        };
        let mut tol_abs = p
            .options
            .tol_abs
            .unwrap_or(1e-14 * (p.material.mu() + p.material.lambda()) * total_area.sqrt());
        if let (Some(dy), None) = (&p.dynamics, p.options.tol_abs) {
            // Dynamics: a loose piece's rigid modes are held by the inertia
            // stiffness `c m` alone, so the stiffness scale of the round-off
            // tolerance is the smaller of `mu + lambda` and `c rho A_X`
            // (docs/method.md §13): either way `tol_abs / stiffness` is a
            // position error of `1e-14 sqrt(area)`.
            let s = dy.scheme;
            let a_x: f64 = geoms.iter().zip(p.f_old).map(|(g, f)| g.area / det(f)).sum();
            let k_dyn = (1.0 - s.alpha_b) / (s.beta * dy.dt * dy.dt) * dy.density * a_x;
            tol_abs = 1e-14 * (p.material.mu() + p.material.lambda()).min(k_dyn) * total_area.sqrt();
        }
        if let (Some(c), None, Some(_)) = (contact, p.options.tol_abs, contact_box) {
            // Round-off floor of the penalty forces eps * g: g is a difference of
            // positions of size L = sqrt(area), so each carries ~eps * 1e-16 * L.
            tol_abs += 1e-14 * c.eps * total_area.sqrt() * (n as f64).sqrt();
        }
        if let (Some(pc), None) = (p.pieces, p.options.tol_abs) {
            // The same round-off floor for the penalty between pieces.
            if !pc.pairs.is_empty() {
                tol_abs += 1e-14 * pc.eps * total_area.sqrt() * (n as f64).sqrt();
            }
        }
        let (patches, theta0) = match p.element {
            ElementKind::Linear => (None, Vec::new()),
            ElementKind::FBar => {
                let pt =
                    Patches::new(p.xi, p.triangles, p.f_old, Volume::NodalAverage).map_err(SolveError::BadElement)?;
                let theta0 = pt
                    .kinematics(p.xi)
                    .map_err(SolveError::BadElement)?
                    .iter()
                    .map(|k| k.theta)
                    .collect();
                (Some(pt), theta0)
            }
        };
        let mass = match &p.dynamics {
            Some(dy) => {
                let areas: Vec<f64> = geoms.iter().map(|g| g.area).collect();
                let dets: Vec<f64> = p.f_old.iter().map(det).collect();
                dynamics::lumped_mass(&areas, &dets, p.triangles, n, dy.density)
            }
            None => Vec::new(),
        };
        let piece_term = p
            .pieces
            .filter(|pc| !pc.pairs.is_empty())
            .map(|pc| PieceTerm::new(pc, reuse.pattern(), &eq));
        let ctx = Ctx {
            p,
            geoms,
            eq,
            presc,
            f_ext,
            contact: term,
            pieces: piece_term,
            inertia: RefCell::new(None),
            mass,
            hist: RwLock::new(match (p.material.has_history(), p.history) {
                (true, Some(h)) => h.iter().map(GaussHistory::to_history).collect(),
                _ => Vec::new(),
            }),
            points: RwLock::new(Vec::new()),
            patches,
            theta0,
            loop_threads: std::cell::Cell::new(p.options.threads),
        };
        let start_motion = match &p.dynamics {
            Some(dy) => Some(start_motion(&ctx, dy)?),
            None => None,
        };
        Ok(Setup {
            ctx,
            in_mesh,
            free_particles,
            held_pieces,
            stabilised_pieces,
            tool_subs,
            tol_abs,
            n_eq,
            predicted,
            loose_pieces,
            start_motion,
            t_pattern,
        })
    }

    /// The sub-increment loop: Newton attempts from load factor 0 to 1, the
    /// remaining increment halved after a failed attempt (at most
    /// `max_cuts` times); with the tool in reach, equal sub-increments of
    /// `1 / tool_subs` to start with.
    fn sub_increments(&self, reuse: &mut Reuse) -> Result<Converged, SolveError> {
        let ctx = &self.ctx;
        let p = ctx.p;
        let (pattern, solver, stats) = reuse.parts();
        let mut newton = Newton {
            ctx,
            pattern,
            solver,
            stats,
            tol_abs: self.tol_abs,
            w: Work {
                x: p.xi.to_vec(),
                x_trial: p.xi.to_vec(),
                r_full: vec![0.0; 2 * p.xi.len()],
                r_trial: vec![0.0; 2 * p.xi.len()],
                kvals: vec![0.0; pattern.nnz()],
                rhs: vec![0.0; self.n_eq],
                du: vec![0.0; self.n_eq],
            },
            log: Vec::new(),
            floor: f64::NAN,
            roundoff: Vec::new(),
            worst_fact: Factorization::Cholesky,
            timings: StepTimings::default(),
            predicted_residual: f64::NAN,
            motion: self.start_motion.clone(),
            fuse: p.options.fused && ctx.contact.is_none() && ctx.pieces.is_none(),
            k_trial: None,
            k_ready: None,
        };
        newton.solver.set_threads(p.options.factor_threads);
        newton.loop_threads();
        let mut t_done = 0.0f64;
        let mut dt = 1.0f64 / self.tool_subs as f64;
        let (growth, dt_max) = (p.options.growth, dt);
        let adaptive = growth > 1.0;
        if adaptive {
            dt = dt.min(p.options.first_fraction);
        }
        let first_fraction = dt;
        let (mut grown, mut smallest) = (0u32, f64::INFINITY);
        let mut cuts = 0u32;
        let mut attempt = 0u32;
        let mut sub_increments = 0u32;
        let mut predicted = self.predicted;
        let mut prediction = None;
        loop {
            if t_done >= 1.0 {
                break;
            }
            let mut dt_now = dt.min(1.0 - t_done);
            if ctx.contact.is_some() && 1.0 - (t_done + dt_now) < 1e-9 * dt_now {
                dt_now = 1.0 - t_done; // equal tool sub-increments: no round-off sliver at the end
            }
            let target = t_done + dt_now;
            if target <= t_done {
                // After about 53 cuts the sub-increment is below half an ulp
                // of the load factor: an attempt would "converge" without
                // moving, forever.
                return Err(SolveError::NotConverged {
                    sub_increment: attempt,
                    load_factor: target,
                    load_factor_start: t_done,
                    iteration: 0,
                    worst_element: None,
                    reason: format!(
                        "the sub-increment {dt_now:e} is below the resolution of the load factor {t_done} (no progress possible)"
                    ),
                    cuts,
                    cause: FailureCause::Other,
                    predicted_fallback: prediction.is_some_and(|p: Prediction| p.fell_back),
                });
            }
            let x_start = newton.w.x.clone();
            let start = match predicted.take() {
                // The predicted start extrapolates to the whole step.
                Some(s) if dt_now == 1.0 => Start::Predicted(s),
                _ => Start::Tangent,
            };
            let result = newton.attempt(t_done, dt_now, attempt, start);
            if let Start::Predicted(extrapolation) = start {
                prediction = Some(Prediction {
                    extrapolation,
                    residual_norm: newton.predicted_residual,
                    fell_back: result.is_err(),
                });
            }
            match result {
                Ok(()) => {
                    // The history moves on only with a converged sub-increment.
                    ctx.commit(&newton.w.x).map_err(SolveError::BadElement)?;
                    t_done = if target >= 1.0 { 1.0 } else { target };
                    sub_increments += 1;
                    if let Some((v, a)) = newton.motion.as_mut() {
                        // The end of this time sub-step starts the next.
                        let inertia = ctx.inertia.borrow();
                        let inr = inertia.as_ref().expect("a dynamic attempt sets its inertia");
                        for d in 0..v.len() {
                            if inr.mass[d] > 0.0 {
                                (v[d], a[d]) = inr.update(d, newton.w.x[d / 2][d % 2]);
                            }
                        }
                    }
                    if adaptive {
                        smallest = smallest.min(dt_now);
                        let iterations = newton
                            .log
                            .iter()
                            .filter(|l| l.sub_increment == attempt && l.iteration >= 1)
                            .count() as u32;
                        if iterations <= EASY_ITERATIONS.min(p.options.max_iter / 2) {
                            let next = (dt * growth).min(dt_max);
                            if next > dt {
                                grown += 1;
                            }
                            dt = next;
                        }
                    }
                }
                Err(_) if start != Start::Tangent => {
                    // The predicted start failed: the same increment again from
                    // the tangent predictor, not a cut.
                    newton.w.x.copy_from_slice(&x_start);
                }
                Err(e) => {
                    let below_min = p.options.min_fraction > 0.0 && dt_now * 0.5 < p.options.min_fraction;
                    if cuts >= p.options.max_cuts || below_min {
                        let worst_element = e.worst_element.or_else(|| ctx.worst_element(&newton.w.x_trial));
                        let cause = match e.element_error {
                            Some(el) => FailureCause::Element(el),
                            None if e.no_convergence => {
                                let r: Vec<f64> = newton
                                    .log
                                    .iter()
                                    .filter(|l| l.sub_increment == attempt)
                                    .map(|l| l.residual_norm)
                                    .collect();
                                FailureCause::NoConvergence {
                                    first: r.first().copied().unwrap_or(f64::NAN),
                                    last: r.last().copied().unwrap_or(f64::NAN),
                                }
                            }
                            None => FailureCause::Other,
                        };
                        return Err(SolveError::NotConverged {
                            sub_increment: attempt,
                            load_factor: target,
                            load_factor_start: t_done,
                            iteration: e.iteration,
                            worst_element,
                            reason: if below_min {
                                format!(
                                    "{} (a cut would make the sub-increment {:e} < solver.min_fraction = {:e})",
                                    e.reason,
                                    dt_now * 0.5,
                                    p.options.min_fraction
                                )
                            } else {
                                e.reason
                            },
                            cuts,
                            cause,
                            predicted_fallback: prediction.is_some_and(|p: Prediction| p.fell_back),
                        });
                    }
                    cuts += 1;
                    dt = dt_now * 0.5;
                    newton.w.x.copy_from_slice(&x_start);
                }
            }
            attempt += 1;
        }
        Ok(Converged {
            w: newton.w,
            log: newton.log,
            roundoff: newton.roundoff,
            sub_increments,
            cuts,
            factorization: newton.worst_fact,
            timings: newton.timings,
            prediction,
            motion: newton.motion,
            growth: adaptive.then_some(Growth {
                first_fraction,
                next_fraction: dt.min(1.0),
                grown,
                smallest,
            }),
        })
    }

    /// The solution at the converged end state: `F` and stresses per
    /// triangle, reactions, displacements, energy and the contact report.
    fn finish(self, converged: Converged) -> Result<StepSolution, SolveError> {
        let Converged {
            mut w,
            log,
            roundoff,
            sub_increments,
            cuts,
            factorization,
            timings,
            prediction,
            motion,
            growth,
        } = converged;
        let ctx = &self.ctx;
        let p = ctx.p;
        let n = p.xi.len();
        let nt = p.triangles.len();
        if let Some(cc) = &ctx.contact {
            cc.place_at(1.0);
        }
        let eval = ctx
            .evaluate(&w.x, &mut w.r_full, None, None)
            .map_err(SolveError::BadElement)?;
        let x = &w.x;
        let mut gauss_f = Vec::with_capacity(nt);
        let mut cauchy = Vec::with_capacity(nt);
        let mut cauchy_33 = Vec::with_capacity(nt);
        let mut history = Vec::new();
        let mut elastic_energy = 0.0;
        // With F-bar the stress is that of Fbar, the Cauchy stress tau / Jbar.
        let kin = match &ctx.patches {
            Some(pt) => Some(pt.kinematics(x).map_err(SolveError::BadElement)?),
            None => None,
        };
        match &p.material {
            Material::NeoHooke(m) if kin.is_some() => {
                for k in kin.as_deref().unwrap_or_default() {
                    let s = m
                        .evaluate(&k.fbar)
                        .map_err(|_| SolveError::BadElement(ElementError::NonFinite { element: gauss_f.len() }))?;
                    gauss_f.push(k.f);
                    cauchy.push(s.sigma);
                    cauchy_33.push(s.sigma33);
                }
            }
            Material::NeoHooke(m) => {
                for (t, tri) in p.triangles.iter().enumerate() {
                    let xe = [x[tri[0] as usize], x[tri[1] as usize], x[tri[2] as usize]];
                    let st = element::evaluate(t, &ctx.geoms[t], xe, &p.f_old[t], m).map_err(SolveError::BadElement)?;
                    gauss_f.push(st.f);
                    cauchy.push(st.sigma);
                    cauchy_33.push(st.sigma33);
                }
            }
            Material::J2(_) => {
                // The material points of the last converged sub-increment (a
                // step with no sub-increment to solve keeps the step start's).
                if ctx.points.read().expect("history lock").len() != nt {
                    ctx.commit(x).map_err(SolveError::BadElement)?;
                }
                let pts = ctx.points.read().expect("history lock");
                history.reserve(nt);
                for (t, tri) in p.triangles.iter().enumerate() {
                    let xe = [x[tri[0] as usize], x[tri[1] as usize], x[tri[2] as usize]];
                    let s = &pts[t];
                    let f = element::deformation_gradient(t, &ctx.geoms[t], xe, &p.f_old[t])
                        .map_err(SolveError::BadElement)?;
                    let j = match &kin {
                        Some(kin) => kin[t].jbar,
                        None => det(&f),
                    };
                    gauss_f.push(f);
                    cauchy.push(s.tau / j);
                    cauchy_33.push(s.tau33 / j);
                    history.push(GaussHistory::new(&s.be, s.be33, s.history.eqps));
                    elastic_energy += ctx.geoms[t].area / det(&p.f_old[t]) * s.elastic_energy;
                }
            }
        }
        let mut reactions = vec![[0.0; 2]; n];
        for d in 0..2 * n {
            if !ctx.presc[d].is_nan() && self.in_mesh[d / 2] {
                reactions[d / 2][d % 2] = w.r_full[d];
            }
        }
        let mut u: Vec<Point> = (0..n).map(|i| [x[i][0] - p.xi[i][0], x[i][1] - p.xi[i][1]]).collect();
        let contact = p.contact.map(|c| self.contact_report(c, x));
        let motion = match (&p.dynamics, motion) {
            (Some(dy), Some((v, a))) => Some(self.motion(dy, v, a, &mut u)),
            _ => None,
        };
        let energy = match &p.material {
            Material::NeoHooke(_) => {
                eval.energy - eval.contact_energy - eval.inertia_energy
                    + ctx
                        .f_ext
                        .iter()
                        .enumerate()
                        .map(|(d, f)| f * x[d / 2][d % 2])
                        .sum::<f64>()
            }
            Material::J2(_) => elastic_energy,
        };
        Ok(StepSolution {
            u,
            gauss_f,
            cauchy,
            cauchy_33,
            reactions,
            log,
            roundoff,
            sub_increments,
            cuts,
            factorization,
            held_pieces: self.held_pieces,
            free_particles: self.free_particles,
            energy,
            history,
            n_equations: self.n_eq,
            timings,
            contact,
            prediction,
            loose_pieces: self.loose_pieces,
            motion,
            growth,
        })
    }

    /// The end of a dynamic step's motion from the converged `(v, a)` per
    /// dof: the mesh's particles as solved; the free particles (in no
    /// triangle, no dofs) fly over the whole step `h` under the body force
    /// per unit mass `g = b / rho` alone: `u = h v + h^2/2 g`, `v += h g`,
    /// `a = g` (their `u` is set here).
    fn motion(&self, dy: &Dynamics, v: Vec<f64>, a: Vec<f64>, u: &mut [Point]) -> Motion {
        let n = u.len();
        let g = [
            self.ctx.p.body_force[0] / dy.density,
            self.ctx.p.body_force[1] / dy.density,
        ];
        let h = dy.dt;
        let mut vp: Vec<Point> = (0..n).map(|i| [v[2 * i], v[2 * i + 1]]).collect();
        let mut ap: Vec<Point> = (0..n).map(|i| [a[2 * i], a[2 * i + 1]]).collect();
        for i in (0..n).filter(|&i| !self.in_mesh[i]) {
            for c in 0..2 {
                u[i][c] = h * vp[i][c] + 0.5 * h * h * g[c];
                vp[i][c] += h * g[c];
                ap[i][c] = g[c];
            }
        }
        let mass = &self.ctx.mass;
        Motion {
            kinetic_energy: dynamics::kinetic_energy(mass, &v),
            mass: 0.5 * mass.iter().sum::<f64>(),
            v: vp,
            a: ap,
        }
    }

    /// What tool `c` did: the contact state of the end positions `x`
    /// against the tool at the end of the step, the penetration at its start.
    fn contact_report(&self, c: &StepContact, x: &[Point]) -> ContactReport {
        let xi = self.ctx.p.xi;
        let poly = c.polygon(1.0);
        let (force_on_tool, n_active, max_penetration, gap, force) =
            crate::mechanics::contact::report(&poly, x, &self.in_mesh, c.eps);
        let stabilisation_force = match &self.ctx.contact {
            Some(cc) => cc.stabilisation_force(xi, x),
            None => [0.0; 2],
        };
        let (_, _, start_penetration, _, _) =
            crate::mechanics::contact::report(&c.polygon(0.0), xi, &self.in_mesh, c.eps);
        ContactReport {
            force_on_tool,
            n_active,
            max_penetration,
            start_penetration,
            eps: c.eps,
            kappa: c.kappa(),
            gap,
            force,
            polygon: poly,
            tool_sub_increments: self.tool_subs,
            stabilised_pieces: self.stabilised_pieces,
            stabilisation_force,
        }
    }
}

/// The end of the sub-increment loop: the converged state (`w.x`, load factor 1) and the log.
struct Converged {
    w: Work,
    log: Vec<NewtonIter>,
    roundoff: Vec<RoundoffExit>,
    sub_increments: u32,
    cuts: u32,
    /// The most robust factorisation used.
    factorization: Factorization,
    timings: StepTimings,
    prediction: Option<Prediction>,
    /// With dynamics: velocity and acceleration per dof at the end.
    motion: Option<(Vec<f64>, Vec<f64>)>,
    growth: Option<Growth>,
}

/// Why a Newton attempt failed.
struct AttemptError {
    /// Iteration (0 = predictor).
    iteration: u32,
    reason: String,
    /// The element that failed, if one did.
    worst_element: Option<usize>,
    /// How it failed, if an element did.
    element_error: Option<ElementError>,
    /// `max_iter` iterations were done without convergence.
    no_convergence: bool,
}

impl AttemptError {
    fn new(iteration: u32, reason: String) -> AttemptError {
        AttemptError {
            iteration,
            reason,
            worst_element: None,
            element_error: None,
            no_convergence: false,
        }
    }

    /// An element failed (inverted, degenerate, non-finite) in `iteration`.
    fn element(iteration: u32, e: ElementError) -> AttemptError {
        let el = e.element();
        AttemptError {
            iteration,
            reason: e.to_string(),
            worst_element: Some(el),
            element_error: Some(e),
            no_convergence: false,
        }
    }
}

/// What the Newton attempts of a step share: the system, the linear solver
/// on the step's pattern, the work arrays and what is logged.
struct Newton<'s, 'a> {
    ctx: &'s Ctx<'a>,
    pattern: &'s Pattern,
    solver: &'s mut LinearSolver,
    stats: &'s mut ReuseStats,
    tol_abs: f64,
    w: Work,
    log: Vec<NewtonIter>,
    /// The residual's round-off floor at the last tangent evaluation.
    floor: f64,
    /// The attempts that ended at the round-off floor above the tolerance.
    roundoff: Vec<RoundoffExit>,
    /// The most robust factorisation used so far.
    worst_fact: Factorization,
    timings: StepTimings,
    /// `||R_f||` at the last predicted start (NaN: none, or it inverted an element).
    predicted_residual: f64,
    /// With dynamics: velocity and acceleration per dof at the start of the
    /// current time sub-step (the last converged one).
    motion: Option<(Vec<f64>, Vec<f64>)>,
    /// Whether an evaluation of a state that may start the next Newton
    /// iteration (the predicted start, the state after the predictor, a
    /// line-search trial) assembles the tangent in the same element loop,
    /// so that the iteration from it does not evaluate every element again
    /// (docs/method.md §4.4, "One element loop per iteration"). The residual,
    /// energy and norms of that evaluation are those of a residual-only one
    /// bit for bit (the element loop computes them the same way with or
    /// without the tangent), and the tangent and its round-off floor those
    /// of a separate assembly at the same state, so the iterations are the
    /// same. Not with the tool's or the pieces' contact in the step: their
    /// terms re-evaluate an active set in every evaluation, and the order
    /// of their evaluations stays as it was. The price is one tangent
    /// assembled for nothing where a trial ends the iteration (converged)
    /// or is rejected by the line search.
    fuse: bool,
    /// `Some(floor)`: `w.kvals` holds the tangent at the last trial state
    /// evaluated into `w.x_trial` / `w.r_trial` (its round-off floor
    /// `floor`).
    k_trial: Option<f64>,
    /// `Some(floor)`: `w.kvals` holds the tangent at `w.x` (whose residual
    /// is `w.r_full`), assembled with its evaluation; the next iteration
    /// factors it instead of assembling it again.
    k_ready: Option<f64>,
}

impl Newton<'_, '_> {
    /// The element loops' threads ([`Ctx::loop_threads`]): one while the
    /// symbolic factorisation of a new pattern is still running on its own
    /// thread (AMD and faer's analysis, about 0.2 s at 2e5 equations, the
    /// longest chain before the first solve: the work before that solve
    /// leaves it a core of its own; on the 2-core machine the element loops
    /// on two threads took half a core from it), else `options.threads`.
    fn loop_threads(&self) {
        let pending = self.solver.symbolic_running();
        let t = if pending { 1 } else { self.ctx.p.options.threads };
        self.ctx.loop_threads.set(t);
    }

    /// Newton iterations from the converged state `w.x` at load factor `t0`
    /// to `t0 + dt` (attempt number `attempt`), starting with `start`. On
    /// success `w.x` is the new converged state.
    fn attempt(&mut self, t0: f64, dt: f64, attempt: u32, start: Start) -> Result<(), AttemptError> {
        let opts = self.ctx.p.options;
        let target = t0 + dt;
        if let Some(cc) = &self.ctx.contact {
            cc.place_at(target);
        }
        if let (Some(dy), Some((v, a))) = (&self.ctx.p.dynamics, &self.motion) {
            // This sub-increment is a time step of `dt` times the step's.
            let x_n: Vec<f64> = self.w.x.iter().flatten().copied().collect();
            *self.ctx.inertia.borrow_mut() = Some(Inertia::new(
                dy.scheme,
                dt * dy.dt,
                self.ctx.mass.clone(),
                x_n,
                v.clone(),
                a.clone(),
            ));
        }
        self.k_trial = None;
        self.k_ready = None;
        let (mut ev, mut rnorm) = match start {
            Start::Tangent => self.predictor(dt, target, attempt)?,
            Start::Predicted(s) => self.predicted(s, target)?,
        };
        let mut it = 0u32;
        let mut before = f64::INFINITY; // ||R_f|| before the last iteration
        loop {
            let tol = opts.tol_rel
                * ev.fint_norm
                    .max(self.ctx.f_ext.iter().map(|v| v * v).sum::<f64>().sqrt())
                + self.tol_abs;
            if rnorm <= tol {
                return Ok(());
            }
            if at_roundoff(rnorm, before, self.floor) {
                self.roundoff.push(RoundoffExit {
                    sub_increment: attempt,
                    residual_norm: rnorm,
                    floor: self.floor,
                    tolerance: tol,
                });
                return Ok(());
            }
            before = rnorm;
            if !rnorm.is_finite() {
                return Err(AttemptError::new(it, "residual is not finite".into()));
            }
            it += 1;
            if it > opts.max_iter {
                return Err(AttemptError {
                    no_convergence: true,
                    ..AttemptError::new(
                        it - 1,
                        format!(
                            "no convergence in {} iterations (residual {rnorm:e}, tolerance {tol:e})",
                            opts.max_iter
                        ),
                    )
                });
            }
            (ev, rnorm) = self.iteration(it, &ev, rnorm, attempt, target)?;
        }
    }

    /// The predicted start `ex` ([`predicted_scale`]) becomes
    /// `w.x`: the free dofs at `xi + du`, the prescribed ones at load
    /// factor `target`. No linear solve, nothing logged. Returns the
    /// evaluation there and `||R_f||`.
    fn predicted(&mut self, ex: Extrapolation, target: f64) -> Result<(Eval, f64), AttemptError> {
        let ctx = self.ctx;
        let prev = ctx.p.previous.expect("a predicted start has the previous increment");
        let prev2 = ctx.p.previous2.unwrap_or(prev);
        let w = &mut self.w;
        self.predicted_residual = f64::NAN;
        for (d, &e) in ctx.eq.iter().enumerate() {
            let (i, c) = (d / 2, d % 2);
            w.x[i][c] = if e != NONE {
                ctx.p.xi[i][c] + ex.increment(prev[i][c], prev2[i][c])
            } else if !ctx.presc[d].is_nan() {
                ctx.p.xi[i][c] + target * ctx.presc[d]
            } else {
                ctx.p.xi[i][c]
            };
        }
        let ev = self.evaluate_state(false).map_err(|e| AttemptError::element(0, e))?;
        if self.fuse {
            self.k_ready = Some(ev.floor);
        }
        let rnorm = ctx.residual_norm(&self.w.r_full);
        self.predicted_residual = rnorm;
        Ok((ev, rnorm))
    }

    /// The predictor `K(x_conv) du_f = -(R_f(x_conv) + K_fp du_p)` with the
    /// prescribed dofs at load factor `target`; its state becomes `w.x`.
    /// Returns the evaluation there and `||R_f||`.
    fn predictor(&mut self, dt: f64, target: f64, attempt: u32) -> Result<(Eval, f64), AttemptError> {
        let ctx = self.ctx;
        self.w.rhs.iter_mut().for_each(|v| *v = 0.0);
        let t_asm = Instant::now();
        self.floor = ctx
            .evaluate(
                &self.w.x,
                &mut self.w.r_full,
                Some((self.pattern, &mut self.w.kvals)),
                Some((&mut self.w.rhs, dt)),
            )
            .map_err(|e| AttemptError::element(0, e))?
            .floor;
        self.timings.assembly += t_asm.elapsed().as_secs_f64();
        self.timings.assemblies += 1;
        for (d, &e) in ctx.eq.iter().enumerate() {
            if e != NONE {
                self.w.rhs[e as usize] += self.w.r_full[d];
            }
        }
        self.w.rhs.iter_mut().for_each(|v| *v = -*v);
        self.w.du.copy_from_slice(&self.w.rhs);
        let fact = self.solve(0)?;
        let w = &mut self.w;
        let energy_norm = w.du.iter().zip(&w.rhs).map(|(a, b)| a * b).sum::<f64>().abs();
        w.du.copy_from_slice(&w.rhs);
        // x = xi + (t0 + dt) * increment on the prescribed dofs, exactly.
        ctx.trial(w, 1.0, Some(target));
        let ev = self.evaluate_state(true).map_err(|e| AttemptError::element(0, e))?;
        if self.fuse {
            self.k_ready = Some(ev.floor);
        }
        let w = &mut self.w;
        std::mem::swap(&mut w.x, &mut w.x_trial);
        std::mem::swap(&mut w.r_full, &mut w.r_trial);
        let rnorm = ctx.residual_norm(&w.r_full);
        self.log.push(NewtonIter {
            sub_increment: attempt,
            load_factor: target,
            iteration: 0,
            residual_norm: rnorm,
            energy_norm,
            step_length: 1.0,
            factorization: fact,
        });
        Ok((ev, rnorm))
    }

    /// Newton iteration `it` from the state `w.x` (evaluation `ev`, residual
    /// norm `rnorm`): tangent, solve, line search; the accepted trial becomes
    /// `w.x`. Returns its evaluation and `||R_f||`.
    fn iteration(
        &mut self,
        it: u32,
        ev: &Eval,
        rnorm: f64,
        attempt: u32,
        target: f64,
    ) -> Result<(Eval, f64), AttemptError> {
        let ctx = self.ctx;
        // Tangent at the current state: assembled with its evaluation
        // (`k_ready`, the residual there is `w.r_full`), or here.
        if let Some(floor) = self.k_ready.take() {
            self.floor = floor;
        } else {
            let t_asm = Instant::now();
            self.floor = ctx
                .evaluate(
                    &self.w.x,
                    &mut self.w.r_full,
                    Some((self.pattern, &mut self.w.kvals)),
                    None,
                )
                .map_err(|e| AttemptError::element(it, e))?
                .floor;
            self.timings.assembly += t_asm.elapsed().as_secs_f64();
            self.timings.assemblies += 1;
        }
        for (d, &e) in ctx.eq.iter().enumerate() {
            if e != NONE {
                self.w.rhs[e as usize] = -self.w.r_full[d];
            }
        }
        let fact = self.solve(it)?;
        self.w.du.copy_from_slice(&self.w.rhs);
        let mut energy_norm = 0.0;
        for (d, &e) in ctx.eq.iter().enumerate() {
            if e != NONE {
                energy_norm += self.w.du[e as usize] * self.w.r_full[d];
            }
        }
        let energy_norm = energy_norm.abs();
        let (evt, rt, s) = self.line_search(it, ev, rnorm)?;
        // The accepted trial is the last one evaluated (the line searches
        // evaluate a step length again before they return it).
        self.k_ready = self.k_trial.take();
        std::mem::swap(&mut self.w.x, &mut self.w.x_trial);
        std::mem::swap(&mut self.w.r_full, &mut self.w.r_trial);
        self.log.push(NewtonIter {
            sub_increment: attempt,
            load_factor: target,
            iteration: it,
            residual_norm: rt,
            energy_norm,
            step_length: s,
            factorization: fact,
        });
        Ok((evt, rt))
    }

    /// Backtracking line search along `w.du` from `w.x` (evaluation `ev`,
    /// residual norm `rnorm`, see the module doc). Leaves the accepted trial
    /// in `w.x_trial` / `w.r_trial`; returns its evaluation, `||R_f||` and
    /// the step length.
    fn line_search(&mut self, it: u32, ev: &Eval, rnorm: f64) -> Result<(Eval, f64, f64), AttemptError> {
        let opts = self.ctx.p.options;
        if opts.line_search && opts.merit == Merit::Energy {
            return self.energy_line_search(it);
        }
        let mut s = 1.0f64;
        let mut best: Option<(f64, f64)> = None; // (s, rnorm)
        let mut residual_cuts = 0;
        for _ in 0..40 {
            let Some((evt, rt)) = self.evaluate_trial(s) else {
                s *= 0.5;
                continue;
            };
            let energy_ok = !opts.energy_check || evt.energy <= ev.energy + 1e-12 * ev.energy.abs();
            let decreased = rt < rnorm && energy_ok;
            if !opts.line_search || decreased || residual_cuts >= 10 {
                if residual_cuts >= 10 && !decreased {
                    // Take the best admissible trial seen.
                    if let Some((sb, rb)) = best {
                        if rb < rt {
                            return Ok((self.reevaluate(it, sb)?, rb, sb));
                        }
                    }
                }
                return Ok((evt, rt, s));
            }
            if best.map_or(true, |(_, rb)| rt < rb) {
                best = Some((s, rt));
            }
            residual_cuts += 1;
            s *= 0.5;
        }
        Err(AttemptError::new(
            it,
            "no admissible trial state in the line search (every trial inverts an element)".into(),
        ))
    }

    /// The trial state `w.x + s w.du` evaluated into `w.x_trial` /
    /// `w.r_trial` (timed as a residual evaluation): its evaluation and
    /// `||R_f||`, or `None` when it inverts an element or its residual is
    /// not finite (the line searches then halve `s`).
    fn evaluate_trial(&mut self, s: f64) -> Option<(Eval, f64)> {
        let ctx = self.ctx;
        ctx.trial(&mut self.w, s, None);
        self.k_trial = None;
        let evt = self.evaluate_state(true).ok()?;
        let rt = ctx.residual_norm(&self.w.r_trial);
        if self.fuse && rt.is_finite() {
            self.k_trial = Some(evt.floor);
        }
        rt.is_finite().then_some((evt, rt))
    }

    /// The trial state `w.x + s w.du` of a step length already found
    /// admissible, evaluated again into `w.x_trial` / `w.r_trial`.
    fn reevaluate(&mut self, it: u32, s: f64) -> Result<Eval, AttemptError> {
        self.ctx.trial(&mut self.w, s, None);
        self.k_trial = None;
        let ev = self.evaluate_state(true).map_err(|e| AttemptError::element(it, e))?;
        if self.fuse {
            self.k_trial = Some(ev.floor);
        }
        Ok(ev)
    }

    /// Evaluates the current state `w.x` into `w.r_full` (`trial` false) or
    /// the trial `w.x_trial` into `w.r_trial`, and, when the element loops
    /// are fused (`NewtonOptions::fused`), its tangent into `w.kvals` in the
    /// same loop, for an iteration that may start from it. Books the loop:
    /// a tangent assembly when fused, a residual evaluation when not.
    fn evaluate_state(&mut self, trial: bool) -> Result<Eval, ElementError> {
        let (ctx, w) = (self.ctx, &mut self.w);
        let (x, r) = if trial {
            (&w.x_trial, &mut w.r_trial)
        } else {
            (&w.x, &mut w.r_full)
        };
        let t0 = Instant::now();
        let ev = ctx.evaluate(x, r, self.fuse.then_some((self.pattern, &mut w.kvals[..])), None);
        let seconds = t0.elapsed().as_secs_f64();
        let tm = &mut self.timings;
        if self.fuse {
            tm.assembly += seconds;
            tm.assemblies += 1;
            tm.fused += 1;
        } else {
            tm.residual += seconds;
            tm.residuals += 1;
        }
        ev
    }

    /// The line search of [`Merit::Energy`] along `w.du` from `w.x` (whose
    /// residual is `w.r_full`): trial states that invert an element halve
    /// `s` as always; see [`Merit::Energy`] for the test. Leaves the
    /// accepted trial in `w.x_trial` / `w.r_trial`; returns its evaluation,
    /// `||R_f||` and the step length.
    fn energy_line_search(&mut self, it: u32) -> Result<(Eval, f64, f64), AttemptError> {
        let ctx = self.ctx;
        // g(s) = du . R(x + s du) over the free dofs, from the full residual r.
        let slope = |du: &[f64], r: &[f64]| -> f64 {
            ctx.eq
                .iter()
                .enumerate()
                .filter(|(_, &e)| e != NONE)
                .map(|(d, &e)| du[e as usize] * r[d])
                .sum()
        };
        let g0 = slope(&self.w.du, &self.w.r_full);
        let mut s = 1.0f64;
        let mut best: Option<(f64, f64)> = None; // (s, |g|)
        let mut secants = 0;
        for _ in 0..40 {
            let Some((evt, rt)) = self.evaluate_trial(s) else {
                s *= 0.5;
                continue;
            };
            let gs = slope(&self.w.du, &self.w.r_trial);
            // Not a descent direction (an indefinite tangent): nothing to
            // bracket, take the step as the residual search would at its end.
            if !(g0 < 0.0) || gs < 0.0 || gs.abs() <= ENERGY_LS_ETA * g0.abs() {
                return Ok((evt, rt, s));
            }
            if best.map_or(true, |(_, gb)| gs.abs() < gb) {
                best = Some((s, gs.abs()));
            }
            if secants >= 5 {
                let (sb, _) = best.unwrap();
                if sb == s {
                    return Ok((evt, rt, s));
                }
                let evb = self.reevaluate(it, sb)?;
                let rb = ctx.residual_norm(&self.w.r_trial);
                return Ok((evb, rb, sb));
            }
            secants += 1;
            s = (s * g0 / (g0 - gs)).clamp(0.1 * s, 0.9 * s);
        }
        Err(AttemptError::new(
            it,
            "no admissible trial state in the line search (every trial inverts an element)".into(),
        ))
    }

    /// Solves `K du = rhs` in place in `w.rhs` (the factorisation is
    /// recorded and timed).
    fn solve(&mut self, it: u32) -> Result<Factorization, AttemptError> {
        // Sliding friction's consistent tangent is not symmetric.
        let symmetric = !self.ctx.contact.as_ref().is_some_and(|c| c.nonsymmetric());
        let (r, t) = self
            .solver
            .timed_solve(self.pattern, &self.w.kvals, &mut self.w.rhs, self.stats, symmetric);
        self.timings.symbolic += t.symbolic;
        self.timings.symbolic_background += t.background;
        self.timings.factor_solve += t.total - t.symbolic;
        self.timings.numeric += t.numeric;
        self.timings.triangular += t.triangular;
        self.timings.solves += 1;
        self.loop_threads();
        let fact = r.map_err(|e| AttemptError::new(it, e))?;
        self.worst_fact = self.worst_fact.max(fact);
        Ok(fact)
    }
}
