//! `solve`: one load step on the mesh (docs/method.md §4).

use super::loaded::{connects_loads, set_scene, sets_of, Loaded};
use super::report::{ContactSummary, DynamicsSummary, GrowthSummary, Report, RoundoffSummary, SolveSummary, Summary};
use crate::error::{Error, Result};
use crate::mechanics::element::ElementError;
use crate::mechanics::element::ElementKind;
use crate::mechanics::newton::{FailureCause, Prescribed, SolveError, StepSolution};
use crate::mechanics::plasticity::GaussHistory;
use crate::mechanics::tensor::SymEig;
use crate::scene::sets::{self as scene_sets, Dof, Sets};
use crate::scene::BcAction;
use crate::scene::OutputField;
use crate::scene::Scene;
use crate::state::layout::Stage;
use crate::state::layout::{boundary, mesh, particles, transfer, ContactView, GaussView, SolutionView};
use crate::state::State;
use crate::{Mat2, Point};

/// Options of `pfem solve`; `None` takes the scene's `[solver]` value.
#[derive(Clone, Debug, Default)]
pub struct SolveOptions {
    pub tol: Option<f64>,
    pub max_iter: Option<u32>,
    pub max_cuts: Option<u32>,
}

/// `F_old` at the Gauss points of `tris` (eq. 19; with `solver.f_mean =
/// "polar"` the polar mean of docs/method.md §5.1), and how it was obtained.
///
/// With `solver.transfer = "carry"` every triangle that was already in the
/// mesh of the previous step (same three particles, kept in `/transfer`)
/// keeps its exact Gauss-point `F`; only the new triangles get `F_old`
/// interpolated from the projected nodal `F`. Returns the number carried and
/// `"carried"` (all), `"partly carried"` or `"interpolated"` (none).
#[allow(clippy::type_complexity)]
fn f_old_of(
    st: &State,
    scene: &crate::scene::Scene,
    tris: &[[u32; 3]],
    nodal: &[Mat2],
) -> Result<(Vec<Mat2>, &'static str, usize, Vec<Option<usize>>)> {
    let mut f_old = if scene.solver.f_mean == crate::scene::FMean::Polar {
        crate::mechanics::projection::interpolate_f_old_polar(tris, nodal)
    } else {
        crate::mechanics::projection::interpolate_f_old(tris, nodal)
    };
    let mut carried = 0;
    let mut from = vec![None; tris.len()];
    if matches!(scene.solver.transfer, crate::scene::Transfer::Carry) && st.has_key(transfer::GAUSS_F) {
        let prev = st.field(transfer::TRIANGLES, nodal.len()).map_err(Error::Input)?;
        let prev_f = st.field(transfer::GAUSS_F, 0).map_err(Error::Input)?;
        if prev_f.len() != prev.len() {
            return Err(Error::Input(format!(
                "/transfer/gauss_F has {} rows but /transfer/triangles has {}",
                prev_f.len(),
                prev.len()
            )));
        }
        let key = |t: &[u32; 3]| {
            let mut k = *t;
            k.sort_unstable();
            k
        };
        let mut by_key: Vec<([u32; 3], usize)> = prev.iter().enumerate().map(|(i, t)| (key(t), i)).collect();
        by_key.sort_unstable();
        for (e, t) in tris.iter().enumerate() {
            if let Ok(j) = by_key.binary_search_by(|(k, _)| k.cmp(&key(t))) {
                f_old[e] = prev_f[by_key[j].1];
                from[e] = Some(by_key[j].1);
                carried += 1;
            }
        }
    }
    let source = match carried {
        0 => "interpolated",
        c if c == tris.len() => "carried",
        _ => "partly carried",
    };
    Ok((f_old, source, carried, from))
}

/// J2 (docs/method.md §12.5): the plastic history at the Gauss points of
/// `tris` at the step's start, as rows `b_e = [xx, xy, yy, zz]` and `e`.
///
/// A triangle the previous mesh had too (`carried_from`, the carry-over of
/// [`f_old_of`]) keeps its exact `b_e` and `e` (`/transfer/be`,
/// `/transfer/eps_p`): `b_e` is a spatial tensor of the configuration at the
/// previous step's end, which is this step's start, so nothing changes it
/// between the steps. A new triangle gets them from the particles' projected
/// history (eq. 19 on the logarithm, [`crate::mechanics::projection::interpolate_history`]):
/// `b_e = exp((L_1 + L_2 + L_3)/3)`, `e = (e_1 + e_2 + e_3)/3`, `L_I` =
/// `/particles/log_be`. The first step (no projected history yet: the state
/// of `init`) starts from the virgin state `b_e = I`, `e = 0`; a later step
/// without `/particles/log_be` is refused.
fn history_of(
    st: &State,
    step: i64,
    tris: &[[u32; 3]],
    n: usize,
    carried_from: &[Option<usize>],
) -> Result<(Vec<[f64; 4]>, Vec<f64>)> {
    use crate::mechanics::projection::{interpolate_history, NodalHistory};
    use crate::state::layout::particles as p;
    let nodal = match (st.has_key(p::LOG_BE), st.has_key(p::EPS_P)) {
        (true, true) => {
            let log_be = st.field(p::LOG_BE, n).map_err(Error::Input)?;
            let eps_p = st.field(p::EPS_P, n).map_err(Error::Input)?;
            for (path, rows) in [(p::LOG_BE.path, log_be.len()), (p::EPS_P.path, eps_p.len())] {
                if rows != n {
                    return Err(Error::Input(format!("{path} has {rows} rows for {n} particles")));
                }
            }
            NodalHistory { log_be, eps_p }
        }
        (false, false) if step <= 1 => NodalHistory::virgin(n),
        (false, false) => {
            return Err(Error::Input(format!(
                "load step {step} of a J2 scene (material.model = \"j2\"): the input has no {} and {} (the plastic history the previous project wrote)",
                p::LOG_BE.path,
                p::EPS_P.path
            )))
        }
        (has_log, _) => {
            return Err(Error::Input(format!(
                "{} without {}: a J2 state needs both",
                if has_log { p::LOG_BE.path } else { p::EPS_P.path },
                if has_log { p::EPS_P.path } else { p::LOG_BE.path },
            )))
        }
    };
    let (mut be, mut eps_p) = interpolate_history(tris, &nodal);
    if carried_from.iter().any(Option::is_some) {
        let prev_be = st.field(transfer::BE, 0).map_err(|e| {
            Error::Input(format!(
                "{e} (a J2 state with /transfer/triangles needs the carried history)"
            ))
        })?;
        let prev_eps = st.field(transfer::EPS_P, 0).map_err(Error::Input)?;
        let rows = st.field(transfer::TRIANGLES, n).map_err(Error::Input)?.len();
        if prev_be.len() != rows || prev_eps.len() != rows {
            return Err(Error::Input(format!(
                "{} has {} rows and {} {}, but /transfer/triangles has {rows}",
                transfer::BE.path,
                prev_be.len(),
                transfer::EPS_P.path,
                prev_eps.len()
            )));
        }
        for (e, from) in carried_from.iter().enumerate() {
            if let Some(j) = *from {
                be[e] = prev_be[j];
                eps_p[e] = prev_eps[j];
            }
        }
    }
    Ok((be, eps_p))
}

/// `solve`: one load step on the input's mesh (docs/method.md §4): neo-Hooke
/// (eqs. 9–10), `F = F_act F_old` (eq. 7), the scene's boundary conditions of
/// this step as displacement increments from the current positions, Newton
/// with line search and sub-increments ([`crate::mechanics::newton`]). Particles move:
/// `x = xi + u`.
///
/// `reuse` is the cache of the assembly pattern and symbolic factorisation
/// that a caller running many steps keeps: reused while the mesh and the
/// constrained components are unchanged, rebuilt otherwise (same results).
pub fn run(
    input: Loaded,
    opts: &SolveOptions,
    reuse: &mut crate::mechanics::newton::Reuse,
) -> Result<(Loaded, Report)> {
    let step = input.require(&[Stage::Mesh], Stage::Solve)?;
    let connects = input.connects;
    let (st, mut scene) = input.into_scene()?;
    let input = &st;
    apply_options(&mut scene, opts)?;
    let xi = input.field(particles::X, 0).map_err(Error::Input)?;
    let x0 = input.field(particles::X0, 0).map_err(Error::Input)?;
    let nodal = input.field(particles::F, 0).map_err(Error::Input)?;
    let n = xi.len();
    let tris = input.field(mesh::TRIANGLES, n).map_err(Error::Input)?;
    if step as u32 > scene.steps.count {
        return Err(Error::Input(format!(
            "step {step} is beyond the scene's steps.count = {}",
            scene.steps.count
        )));
    }
    let sets = sets_of(input, &scene, n)?;
    let incr = crate::scene::sets::prescribed_increments(&scene, &sets, &x0, &xi, step as u32)
        .map_err(|e| Error::Input(e.to_string()))?;
    // The body has come apart (no mesh piece joins a set with prescribed
    // motion to a fixed set, [`connects_loads`]): the load has no
    // path any more, so the step applies none. Every particle of the mesh is
    // held where it is (u = 0, F = F_old; the reactions are the pieces'
    // unbalanced internal forces). `pfem run` stops before such a step; the
    // stage commands go on, and each later step repeats the state.
    // Known from the mesh stage in `pfem run`; worked out here otherwise.
    let apart = !match connects {
        Some(c) => c,
        None => {
            let piece = input.field(mesh::PIECE, 0).map_err(Error::Input)?;
            connects_loads(&scene, &sets, n, &tris, &piece)
        }
    };
    let prescribed = prescribed_of(apart, &tris, &incr);
    let (f_old, f_old_source, f_old_carried, carried_from) = f_old_of(input, &scene, &tris, &nodal)?;
    let material = material_of(&scene);
    let history = match material {
        crate::mechanics::material::Material::J2(_) => {
            let (be, eps_p) = history_of(input, step, &tris, n, &carried_from)?;
            Some(
                be.iter()
                    .zip(&eps_p)
                    .map(|(&be, &eps_p)| GaussHistory { be, eps_p })
                    .collect::<Vec<_>>(),
            )
        }
        crate::mechanics::material::Material::NeoHooke(_) => None,
    };
    let options = crate::mechanics::newton::NewtonOptions {
        tol_rel: scene.solver.tol,
        max_iter: scene.solver.max_iter,
        max_cuts: scene.solver.max_cuts,
        // `pfem --threads N` sets the pool (default: all cores) of the
        // element loops, which give the same bits for every count. The
        // factorisation has its own count (`pfem --factor-threads N`,
        // default 1, [`factor_threads`]): one count gives the same bits every
        // time, two agree to round-off (mechanics::linear_solver).
        threads: rayon::current_num_threads(),
        factor_threads: factor_threads(),
        growth: scene.solver.growth,
        min_fraction: scene.solver.min_fraction,
        merit: match scene.solver.line_search {
            crate::scene::LineSearch::Residual => crate::mechanics::newton::Merit::Residual,
            crate::scene::LineSearch::Energy => crate::mechanics::newton::Merit::Energy,
        },
        // The previous step's last sub-increment (docs/method.md §4.4).
        first_fraction: match input.attr_f64(particles::GROUP, particles::NEXT_FRACTION) {
            Some(f) if scene.solver.growth > 1.0 => {
                if !(f > 0.0 && f <= 1.0) {
                    return Err(Error::Input(format!(
                        "{}@{} = {f} is not in (0, 1]",
                        particles::GROUP,
                        particles::NEXT_FRACTION
                    )));
                }
                f
            }
            _ => 1.0,
        },
        ..Default::default()
    };
    let problem = crate::mechanics::newton::StepProblem {
        xi: &xi,
        triangles: &tris,
        f_old: &f_old,
        material,
        history: history.as_deref(),
        element: match scene.solver.element {
            crate::scene::ElementChoice::Linear => ElementKind::Linear,
            crate::scene::ElementChoice::Fbar => ElementKind::FBar,
        },
        prescribed: &prescribed,
        body_force: scene.loads.body_force,
        options,
        contact: None,
        previous: None,
        previous2: None,
        dynamics: None,
        pieces: None,
    };
    // Rigid tool (docs/method.md §7, [`crate::mechanics::contact`]): from load factor (step-1)/N to step/N.
    let tool_step = scene.tool.as_ref().map(|tool| {
        let h = scene
            .particles
            .spacing
            .unwrap_or_else(|| crate::mechanics::contact::median_edge_length(&xi, &tris));
        super::tool::step_contact(
            tool,
            step as u32,
            scene.steps.count,
            material.mu(),
            material.lambda(),
            h,
        )
        .with_mesh(&xi, &tris)
    });
    // The predicted start (docs/method.md §4.6): the previous increment detect carried.
    let increment = |key: crate::state::layout::Key<Point>| -> Result<Option<Vec<Point>>> {
        if !scene.solver.predictor || !input.has_key(key) {
            return Ok(None);
        }
        let u = input.field(key, n).map_err(Error::Input)?;
        if u.len() != n {
            return Err(Error::Input(format!(
                "{} has {} rows for {n} particles",
                key.path,
                u.len()
            )));
        }
        Ok(Some(u))
    };
    let previous = increment(particles::U_PREV)?;
    let previous2 = previous
        .as_ref()
        .map(|_| increment(particles::U_PREV2))
        .transpose()?
        .flatten();
    // Implicit dynamics (docs/method.md §13): the velocity and acceleration
    // the last solve left on the particles, or the scene's initial velocity
    // (and the acceleration of the balance at the start) in the first step.
    let motion = read_motion(input, &scene, n)?;
    let dynamics = motion.as_ref().map(|(v, a)| crate::mechanics::dynamics::Dynamics {
        density: scene.material.density.unwrap_or(f64::NAN),
        dt: scene.steps.time_step().unwrap_or(f64::NAN),
        scheme: crate::mechanics::dynamics::Bossak::from_spectral_radius(
            scene
                .solver
                .spectral_radius
                .unwrap_or(crate::scene::DEFAULT_SPECTRAL_RADIUS),
        ),
        v,
        a: a.as_deref(),
    });
    // Contact between pieces (docs/method.md §7 (contact between pieces)): with `tool.contact_pieces`.
    let pieces = match (&scene.tool, &tool_step) {
        (Some(t), Some(c)) if t.contact_pieces => {
            let travel = super::tool::predicted_travel(
                n,
                scene.steps.time_step(),
                motion.as_ref().map(|(v, _)| v.as_slice()),
                previous.as_deref(),
            );
            super::tool::piece_contact(t, c, &xi, &tris, &travel, previous.as_deref())
        }
        _ => None,
    };
    let problem = problem
        .with_pieces(pieces.as_ref())
        .with_contact(tool_step.as_ref())
        .with_previous(previous.as_deref(), previous2.as_deref())
        .with_dynamics(dynamics);
    reuse.set_ordering(match scene.solver.ordering {
        crate::scene::OrderingChoice::Amd => crate::mechanics::linear_solver::FillOrdering::Amd,
        crate::scene::OrderingChoice::Nd => crate::mechanics::linear_solver::FillOrdering::NestedDissection,
        crate::scene::OrderingChoice::NodeAmd => crate::mechanics::linear_solver::FillOrdering::NodeAmd,
        crate::scene::OrderingChoice::Metis => crate::mechanics::linear_solver::FillOrdering::Metis,
    });
    let before = reuse.stats;
    let sol = crate::mechanics::newton::solve_step(&problem, reuse).map_err(|e| {
        let ids = input
            .field(particles::ID, n)
            .unwrap_or_else(|_| (0..n as i64).collect());
        let at = Where {
            step,
            scene: &scene,
            sets: &sets,
            tris: &tris,
            ids: &ids,
            xi: &xi,
        };
        match e {
            SolveError::InvalidInput(_) => Error::Numerical(format!("load step {step}: {e}")),
            SolveError::BadElement(el) => Error::Numerical(format!(
                "load step {step}: bad element at the step's start: {el}; {}",
                at.element(element_of(&el))
            )),
            SolveError::NotConverged { .. } => Error::Numerical(at.not_converged(&e)),
        }
    })?;

    let mut sol = sol;
    if let (Some(c), Some(rep)) = (&tool_step, sol.contact.as_mut()) {
        c.complete_report(rep, &xi, &sol.u); // friction and the tool's corners
    }
    let mut x: Vec<Point> = xi.iter().zip(&sol.u).map(|(p, u)| [p[0] + u[0], p[1] + u[1]]).collect();
    // Prescribed components land on their total targets bit for bit (x = X0 + u_target),
    // so no rounding accumulates over steps. Components the solver did not move as
    // prescribed (free particles, held pieces) keep the solver's value.
    let targets = crate::scene::sets::prescribed_targets(&scene, &sets, &x0, step as u32)
        .map_err(|e| Error::Input(e.to_string()))?;
    land_on_targets(&mut x, &sol.u, &x0, &incr, &targets);
    let eig = crate::mechanics::projection::eig_c(&sol.gauss_f);
    let alpha = input
        .attr_f64(boundary::GROUP, "alpha")
        .unwrap_or(scene.alpha_shape.alpha);
    let mut out = st;
    set_scene(&mut out, &scene);
    let dynamics_summary = write_motion(&mut out, &sol, &scene, step);
    write_solution(
        &mut out,
        &sol,
        &Written {
            xi: &xi,
            x: &x,
            f_old: &f_old,
            eig: &eig,
            sets: &sets,
            scene: &scene,
            f_old_source,
            f_old_carried,
            apart,
        },
    );
    let max_lc = eig.iter().map(|e| e.l1).fold(f64::NAN, f64::max);
    // What this step did not have to do (the per-step summary lists it).
    let symbolic_reused = reuse.stats.symbolic_cholesky == before.symbolic_cholesky
        && reuse.stats.symbolic_lu == before.symbolic_lu
        && reuse.stats.pattern_builds == before.pattern_builds;
    let (reused, skipped) = work_lists(&scene, symbolic_reused, f_old_carried, tris.len(), apart);
    let report = Report {
        stage: Stage::Solve,
        step,
        parameters: serde_json::json!({"tol": scene.solver.tol, "max_iter": scene.solver.max_iter, "max_cuts": scene.solver.max_cuts, "transfer": scene.solver.transfer}),
        summary: Summary::Solve(SolveSummary {
            iterations: sol.log.len(),
            sub_increments: sol.sub_increments,
            cuts: sol.cuts,
            factorization: sol.factorization.as_str().to_string(),
            held_pieces: sol.held_pieces.len(),
            free: sol.free_particles,
            max_lambda_c: max_lc,
            critical_lambda_c: 4.0 * alpha * alpha,
            final_residual: sol
                .log
                .last()
                .map(|l| l.residual_norm)
                .or(sol.prediction.map(|p| p.residual_norm)),
            symbolic_reused,
            f_old_source: f_old_source.to_string(),
            f_old_carried,
            reused,
            skipped,
            contact: sol.contact.as_ref().map(|c| ContactSummary {
                force: c.force_on_tool,
                n_active: c.n_active,
                max_penetration: c.max_penetration,
                penalty: c.kappa,
                sub_increments: c.tool_sub_increments,
                stabilised_pieces: c.stabilised_pieces,
            }),
            roundoff: sol
                .roundoff
                .iter()
                .max_by(|a, b| a.residual_norm.total_cmp(&b.residual_norm))
                .map(|w| RoundoffSummary {
                    sub_increments: sol.roundoff.len(),
                    residual: w.residual_norm,
                    floor: w.floor,
                    tolerance: w.tolerance,
                }),
            dynamics: dynamics_summary.map(Box::new),
            growth: sol.growth.map(|g| {
                Box::new(GrowthSummary {
                    first: g.first_fraction,
                    smallest: g.smallest,
                    next: g.next_fraction,
                    grown: g.grown,
                })
            }),
        }),
    };
    Ok((Loaded::output(out, scene, Stage::Solve, step), report))
}

/// Where a step failed, for the message: what maps the solver's element
/// rows to particle ids and positions, and the scene's keys to change.
struct Where<'a> {
    step: i64,
    scene: &'a Scene,
    sets: &'a Sets,
    tris: &'a [[u32; 3]],
    ids: &'a [i64],
    xi: &'a [Point],
}

fn element_of(e: &ElementError) -> usize {
    match *e {
        ElementError::BadReference { element, .. }
        | ElementError::InvertedActual { element, .. }
        | ElementError::InvertedTotal { element, .. }
        | ElementError::NonFinite { element }
        | ElementError::Plasticity { element, .. } => element,
    }
}

/// What happened to an element, in words: `element 5 inverted (J_act = ...)`.
fn element_failure(e: &ElementError) -> String {
    match *e {
        ElementError::BadReference { element, area } => {
            format!("element {element} is degenerate or clockwise (step-start area {area} <= 0)")
        }
        ElementError::InvertedActual { element, j_act } => {
            format!("element {element} inverted (J_act = det(dx/dxi) = {j_act} <= 0)")
        }
        ElementError::InvertedTotal { element, j } => {
            format!("element {element} inverted (J = det(F_act F_old) = {j} <= 0)")
        }
        ElementError::NonFinite { element } => format!("element {element} has non-finite positions or F_old"),
        ElementError::Plasticity { element, source } => format!("element {element}: {source}"),
    }
}

/// A number in a short form for messages: up to `sig` significant digits,
/// no trailing zeros, exponent form for very large or small magnitudes.
fn short(v: f64, sig: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{}", if v == 0.0 { 0.0 } else { v });
    }
    let mag = v.abs().log10().floor() as i32;
    if !(-4..6).contains(&mag) {
        let s = format!("{:.*e}", sig.saturating_sub(1), v);
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = if m.contains('.') {
            m.trim_end_matches('0').trim_end_matches('.')
        } else {
            m
        };
        return format!("{m}e{e}");
    }
    let decimals = (sig as i32 - 1 - mag).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn comp_name(c: u8) -> &'static str {
    if c == 0 {
        "ux"
    } else {
        "uy"
    }
}

impl Where<'_> {
    /// `element E = particles ID (x, y), ...` (ids of `/particles/id`,
    /// positions `/particles/x` of the step's start, the input's).
    fn element(&self, e: usize) -> String {
        match self.tris.get(e) {
            Some(t) => {
                let p: Vec<String> = t
                    .iter()
                    .map(|&r| {
                        let x = self.xi[r as usize];
                        format!("{} ({}, {})", self.ids[r as usize], short(x[0], 6), short(x[1], 6))
                    })
                    .collect();
                format!(
                    "element {e} (row of /mesh/triangles) has particles {} (ids, positions at the step's start)",
                    p.join(", ")
                )
            }
            None => format!("element {e}"),
        }
    }

    /// The first dof constrained by two `[[bc]]` entries, preferring one of
    /// element `e`'s particles: `particle ID: ux in bc[i] (...) and in bc[j] (...)`.
    fn overlap(&self, e: Option<usize>) -> Option<String> {
        let all = scene_sets::overrides(self.scene, self.sets);
        let of_e = |r: u32| e.and_then(|e| self.tris.get(e)).is_some_and(|t| t.contains(&r));
        let &(row, comp, i, j) = all.iter().find(|o| of_e(o.0)).or(all.first())?;
        let what = |k: usize| {
            let bc = &self.scene.bc[k];
            let kind = match bc.action() {
                BcAction::Fix(_) => "fixed",
                BcAction::Displace { .. } => "displaced",
                BcAction::Affine { .. } => "affine",
            };
            format!("bc[{k}] (on = {}, {kind})", bc.on)
        };
        Some(format!(
            "particle {} has its {} in both {} and {} (the last entry wins){}",
            self.ids[row as usize],
            comp_name(comp),
            what(i),
            what(j),
            if all.len() > 1 {
                format!(", and {} more dofs are constrained twice", all.len() - 1)
            } else {
                String::new()
            }
        ))
    }

    /// The message of a step that failed after every cut: what failed where
    /// (the element and its particles), the load it was at in words, and
    /// what to change. One line; `pfem run` appends where the run stands.
    fn not_converged(&self, err: &SolveError) -> String {
        let SolveError::NotConverged {
            sub_increment,
            load_factor,
            load_factor_start,
            iteration,
            worst_element,
            reason,
            cuts,
            cause,
            predicted_fallback,
        } = err
        else {
            return format!("load step {}: {err}", self.step);
        };
        let (step, count) = (self.step, self.scene.steps.count);
        let solver = &self.scene.solver;
        let total = |t: f64| short(100.0 * ((step - 1) as f64 + t) / count as f64, 4);
        let tries = sub_increment + 1;
        let load = format!(
            "sub-increment {sub_increment} (try {tries} of this step: {} converged, {} failed) was to take the load factor from {} to {}, i.e. from {}% to {}% of the total prescribed motion (the load factor is the fraction of this step's prescribed increment applied, 1 = the step's end)",
            tries - (cuts + 1 + *predicted_fallback as u32),
            cuts + 1 + *predicted_fallback as u32,
            short(*load_factor_start, 6),
            short(*load_factor, 6),
            total(*load_factor_start),
            total(*load_factor),
        );
        let cut_note = format!("after {cuts} cuts (solver.max_cuts = {})", solver.max_cuts);
        let elem = worst_element.map(|e| self.element(e));
        let what = match cause {
            FailureCause::Element(el) if *iteration == 0 => format!(
                "{} at iteration 0 of sub-increment {sub_increment}, i.e. while the sub-increment's prescribed displacement was applied (the predictor), before any Newton iteration",
                element_failure(el)
            ),
            FailureCause::Element(el) => format!(
                "{} in Newton iteration {iteration} of sub-increment {sub_increment}",
                element_failure(el)
            ),
            _ => format!(
                "{reason} in iteration {iteration} of sub-increment {sub_increment}, worst element {}",
                worst_element.map_or_else(|| "unknown".to_string(), |e| e.to_string())
            ),
        };
        let steps_advice = format!("take smaller load steps (raise steps.count, now {count})");
        let advice = match (cause, self.overlap(*worst_element)) {
            (FailureCause::Element(_) | FailureCause::Other, Some(o)) => {
                format!("{o}: check the overlapping [[bc]] sets, or {steps_advice}")
            }
            (FailureCause::Element(_), None) if *iteration == 0 => format!(
                "{steps_advice}, or check that no particle is in both a fixed and a displaced [[bc]] set"
            ),
            (FailureCause::NoConvergence { first, last }, _) if last < first => format!(
                "the residual was still decreasing ({} -> {}): allow more iterations or cuts (raise solver.max_iter, now {}, or solver.max_cuts, now {})",
                short(*first, 3),
                short(*last, 3),
                solver.max_iter,
                solver.max_cuts
            ),
            (FailureCause::NoConvergence { first, last }, _) => format!(
                "the residual did not decrease ({} -> {}): {steps_advice}",
                short(*first, 3),
                short(*last, 3)
            ),
            _ => format!("{steps_advice} or allow more cuts (raise solver.max_cuts, now {})", solver.max_cuts),
        };
        let mut parts = vec![format!("load step {step} of {count} failed: {what}, {cut_note}")];
        parts.extend(elem);
        parts.push(load);
        parts.push(advice);
        parts.join("; ")
    }
}

/// The velocity and acceleration at the step's start for a dynamic solve:
/// `/particles/v` and `/particles/a` of the input (the last solve's), or,
/// without them (the first step), `loads.initial_velocity` at every particle
/// and no acceleration (the solver takes the balance at the start). `None`
/// for a quasi-static scene.
#[allow(clippy::type_complexity)]
fn read_motion(input: &State, scene: &Scene, n: usize) -> Result<Option<(Vec<Point>, Option<Vec<Point>>)>> {
    if scene.solver.dynamics != crate::scene::DynamicsMode::Bossak {
        return Ok(None);
    }
    let rows = |key: crate::state::layout::Key<Point>| -> Result<Option<Vec<Point>>> {
        if !input.has_key(key) {
            return Ok(None);
        }
        let v = input.field(key, n).map_err(Error::Input)?;
        if v.len() != n {
            return Err(Error::Input(format!(
                "{} has {} rows for {n} particles",
                key.path,
                v.len()
            )));
        }
        if let Some(i) = v.iter().position(|q| !q[0].is_finite() || !q[1].is_finite()) {
            return Err(Error::Input(format!("{} row {i} is not finite", key.path)));
        }
        Ok(Some(v))
    };
    match (rows(particles::V)?, rows(particles::A)?) {
        (Some(v), Some(a)) => Ok(Some((v, Some(a)))),
        (None, None) => Ok(Some((vec![scene.loads.initial_velocity; n], None))),
        (v, _) => Err(Error::Input(format!(
            "{} without {}: a dynamic state needs both",
            if v.is_some() {
                particles::V.path
            } else {
                particles::A.path
            },
            if v.is_some() {
                particles::A.path
            } else {
                particles::V.path
            },
        ))),
    }
}

/// The end of a dynamic step's motion (`/particles/v`, `/particles/a`,
/// `/solution@time`, `@kinetic_energy`, `@loose_pieces`) and the next
/// step's first sub-increment (`/particles@next_sub_increment`, with
/// `solver.growth > 1`). Returns the summary of the dynamics.
fn write_motion(out: &mut State, sol: &StepSolution, scene: &Scene, step: i64) -> Option<DynamicsSummary> {
    use crate::state::layout::solution;
    use crate::state::Attr;
    if let Some(g) = &sol.growth {
        out.set_attr(particles::GROUP, particles::NEXT_FRACTION, Attr::F64(g.next_fraction));
    }
    let m = sol.motion.as_ref()?;
    let dt = scene.steps.time_step()?;
    out.set_points(particles::V.path, &m.v);
    out.set_points(particles::A.path, &m.a);
    let time = step as f64 * dt;
    out.set_attr(solution::GROUP, solution::TIME, Attr::F64(time));
    out.set_attr(solution::GROUP, solution::KINETIC_ENERGY, Attr::F64(m.kinetic_energy));
    out.set_attr(
        solution::GROUP,
        solution::LOOSE_PIECES,
        Attr::I64(sol.loose_pieces.len() as i64),
    );
    Some(DynamicsSummary {
        time,
        dt,
        kinetic_energy: m.kinetic_energy,
        loose_pieces: sol.loose_pieces.len(),
    })
}

/// The scene's `[material]` as the solver's material: neo-Hooke (eqs.
/// 9–10) or J2 plasticity with the defaults of its keys resolved
/// (docs/method.md §12).
fn material_of(scene: &Scene) -> crate::mechanics::material::Material {
    let (mu, lambda) = (scene.material.mu, scene.material.lambda);
    match scene.material.j2_parameters() {
        Some([yield_stress, hardening, saturation_stress, saturation_exponent]) => {
            crate::mechanics::material::Material::J2(crate::mechanics::plasticity::J2 {
                mu,
                lambda,
                yield_stress,
                hardening,
                saturation_stress,
                saturation_exponent,
            })
        }
        None => crate::mechanics::material::Material::NeoHooke(crate::mechanics::material::NeoHooke { mu, lambda }),
    }
}

/// The command-line options over the scene's `[solver]`, checked.
fn apply_options(scene: &mut Scene, opts: &SolveOptions) -> Result<()> {
    // The scene's rules of solver.tol, max_iter and max_cuts (one rule each).
    if let Some(t) = opts.tol {
        crate::scene::tol_rule(t).map_err(|m| Error::Input(format!("--tol {}: {m}", crate::scene::Num(t))))?;
        scene.solver.tol = t;
    }
    if let Some(m) = opts.max_iter {
        crate::scene::max_iter_rule(m).map_err(|e| Error::Input(format!("--max-iter {m}: {e}")))?;
        scene.solver.max_iter = m;
    }
    if let Some(c) = opts.max_cuts {
        crate::scene::max_cuts_rule(c).map_err(|e| Error::Input(format!("--max-cuts {c}: {e}")))?;
        scene.solver.max_cuts = c;
    }
    Ok(())
}

/// The prescribed dof increments of the step; when the body has come apart,
/// every particle of the mesh held where it is.
fn prescribed_of(apart: bool, tris: &[[u32; 3]], incr: &[Dof]) -> Vec<Prescribed> {
    if apart {
        let mut nodes: Vec<u32> = tris.iter().flatten().copied().collect();
        nodes.sort_unstable();
        nodes.dedup();
        nodes
            .iter()
            .flat_map(|&node| {
                (0..2u8).map(move |comp| Prescribed {
                    node,
                    comp,
                    increment: 0.0,
                })
            })
            .collect()
    } else {
        incr.iter()
            .map(|&(node, comp, increment)| Prescribed { node, comp, increment })
            .collect()
    }
}

/// Prescribed components land on their total targets bit for bit
/// (`x = X0 + u_target`), so no rounding accumulates over steps; components
/// the solver did not move as prescribed (free particles, held pieces) keep
/// the solver's value.
fn land_on_targets(x: &mut [Point], u: &[Point], x0: &[Point], incr: &[Dof], targets: &[Dof]) {
    for (&(p, c, inc), &(_, _, target)) in incr.iter().zip(targets) {
        let (p, c) = (p as usize, c as usize);
        let applied = (u[p][c] - inc).abs() <= 1e-9 * (inc.abs() + 1e-300) && (inc != 0.0 || u[p][c] == 0.0);
        if applied {
            x[p][c] = x0[p][c] + target;
        }
    }
}

/// What [`write_solution`] writes besides the solver's output.
struct Written<'a> {
    xi: &'a [Point],
    x: &'a [Point],
    f_old: &'a [Mat2],
    eig: &'a [SymEig],
    sets: &'a Sets,
    scene: &'a Scene,
    f_old_source: &'a str,
    f_old_carried: usize,
    apart: bool,
}

/// The solve's datasets and attributes: the moved particles, `/solution`,
/// `/gauss` (with what `[output]` asks for) and `/contact`.
fn write_solution(out: &mut State, sol: &StepSolution, w: &Written) {
    let Written {
        xi,
        x,
        f_old,
        eig,
        sets,
        scene,
        f_old_source,
        f_old_carried,
        apart,
    } = *w;
    out.set_points(particles::X.path, x);
    let (be, eps_p): (Vec<[f64; 4]>, Vec<f64>) = sol.history.iter().map(|h| (h.be, h.eps_p)).unzip();
    let bc_reaction: Vec<f64> = sets
        .per_bc
        .iter()
        .flat_map(|s| {
            let mut r = [0.0, 0.0];
            for &i in s {
                r[0] += sol.reactions[i as usize][0];
                r[1] += sol.reactions[i as usize][1];
            }
            r
        })
        .collect();
    let newton: Vec<f64> = sol
        .log
        .iter()
        .flat_map(|it| {
            [
                it.sub_increment as f64,
                it.iteration as f64,
                it.residual_norm,
                it.energy_norm,
                it.step_length,
            ]
        })
        .collect();
    SolutionView {
        xi,
        u: &sol.u,
        reaction: &sol.reactions,
        bc_reaction,
        newton,
        iterations: sol.log.len(),
        sub_increments: sol.sub_increments,
        cuts: sol.cuts,
        factorization: sol.factorization.as_str(),
        held_pieces: sol.held_pieces.len(),
        f_old_source,
        f_old_carried,
        came_apart: apart,
        energy: sol.energy,
    }
    .write(out);
    GaussView {
        f: &sol.gauss_f,
        f_old,
        eig_c: eig.iter().flat_map(|e| [e.l1, e.l2]).collect(),
        eig_vec: scene
            .output
            .has(OutputField::EigVec)
            .then(|| eig.iter().flat_map(|e| e.v1).collect()),
        stress: scene.output.has(OutputField::Stress).then_some(&sol.cauchy[..]),
        history: (!sol.history.is_empty()).then_some((&be[..], &eps_p[..])),
    }
    .write(out);
    if let Some(pr) = &sol.prediction {
        use crate::state::layout::solution;
        let how = if pr.fell_back { "fell back" } else { "predicted" };
        out.set_attr(
            solution::GROUP,
            solution::PREDICTOR,
            crate::state::Attr::Str(how.into()),
        );
        let ex = pr.extrapolation;
        out.set_attr(
            solution::GROUP,
            solution::PREDICTOR_SCALE,
            crate::state::Attr::F64(ex.scale),
        );
        if let Some(r) = ex.previous_ratio {
            out.set_attr(
                solution::GROUP,
                solution::PREDICTOR_PREVIOUS_RATIO,
                crate::state::Attr::F64(r),
            );
        }
        out.set_attr(
            solution::GROUP,
            solution::PREDICTED_RESIDUAL,
            crate::state::Attr::F64(pr.residual_norm),
        );
    }
    if let Some(c) = &sol.contact {
        ContactView {
            gap: &c.gap,
            force: &c.force,
            polygon: &c.polygon,
            force_on_tool: c.force_on_tool,
            n_active: c.n_active,
            max_penetration: c.max_penetration,
            start_penetration: c.start_penetration,
            stabilisation_force: c.stabilisation_force,
            penalty: c.kappa,
            penalty_nodal: c.eps,
            sub_increments: c.tool_sub_increments,
            stabilised_pieces: c.stabilised_pieces,
        }
        .write(out);
    }
}

/// The `reused` and `skipped` lists of the step's summary.
fn work_lists(
    scene: &Scene,
    symbolic_reused: bool,
    f_old_carried: usize,
    n_tris: usize,
    apart: bool,
) -> (Vec<String>, Vec<String>) {
    let mut reused: Vec<&str> = Vec::new();
    if symbolic_reused {
        reused.push("assembly pattern and symbolic factorisation");
    }
    let carried_note =
        format!("exact Gauss-point F of {f_old_carried} of {n_tris} triangles (carry-over, not interpolated)");
    if f_old_carried > 0 {
        reused.push(&carried_note);
    }
    let mut skipped: Vec<&str> = Vec::new();
    if apart {
        skipped.push("the load (the body has come apart: no mesh piece joins a set with prescribed motion to a fixed set; every particle held)");
    }
    if scene.tool.is_none() {
        skipped.push("contact search (no tool)");
    }
    if !scene.output.has(OutputField::EigVec) {
        skipped.push("eig_vec (not in [output])");
    }
    if !scene.output.has(OutputField::Stress) {
        skipped.push("stress output (not in [output])");
    }
    (
        reused.into_iter().map(String::from).collect(),
        skipped.into_iter().map(String::from).collect(),
    )
}

/// Threads of the sparse factorisation and its triangular solves, set by
/// `pfem --factor-threads N`; 0: not set, and then one thread
/// ([`factor_threads`]).
static FACTOR_THREADS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Sets the factorisation's thread count for the solves of this process
/// (`pfem --factor-threads N`); 0 restores the default, one thread.
/// The element loops keep the pool's count. One count gives the same bits
/// every time; two counts agree to round-off (`mechanics::linear_solver`).
pub fn set_factor_threads(n: usize) {
    FACTOR_THREADS.store(n, std::sync::atomic::Ordering::Relaxed);
}

/// The factorisation's thread count: [`set_factor_threads`]'s, or one.
///
/// One by default, whatever `--threads` says: on the 2-core machine pfem is
/// measured on, faer's parallel factorisation (it splits only the dense
/// kernels of the supernodes) is slower than the sequential one at every
/// size measured: the factorisation 0.70-0.76x as fast on the punched
/// strip at 100,316 particles with every ordering, 0.94x on the clamped
/// block at 1e6 nodes
/// (docs/benchmarks-step.md, "Orderings and the factorisation's threads").
/// The element loops keep the pool's threads, and the symbolic
/// factorisation its own thread.
pub fn factor_threads() -> usize {
    match FACTOR_THREADS.load(std::sync::atomic::Ordering::Relaxed) {
        0 => 1,
        n => n,
    }
}

#[cfg(test)]
mod tests {
    use super::short;

    #[test]
    fn short_numbers_for_messages() {
        for (v, sig, want) in [
            (0.0, 6, "0"),
            (-0.0, 6, "0"),
            (3.0, 6, "3"),
            (-0.5, 6, "-0.5"),
            (0.99609375, 6, "0.996094"),
            (49.609375, 4, "49.61"),
            (99.9996, 4, "100"),
            (1234567.0, 4, "1.235e6"),
            (1e-300, 6, "1e-300"),
            (f64::NAN, 6, "NaN"),
        ] {
            assert_eq!(short(v, sig), want, "{v}");
        }
    }
}
