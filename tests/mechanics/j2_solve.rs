//! J2 plasticity inside the Newton solve (`newton::solve_step` with
//! `Material::J2`, docs/method.md §12.4): homogeneous plane-strain states
//! against the closed forms, the history carried exactly over load steps on
//! one mesh, one step = many steps on a proportional path, the history
//! restored when a sub-increment is cut, and quadratic convergence of
//! Newton in the plastic range, for the linear and the F-bar triangle.

use crate::support::{add, grid, nodes_where, Mesh};
use pfem::mechanics::newton::{
    solve_step, ElementKind, GaussHistory, NewtonOptions, Prescribed, Reuse, StepProblem, StepSolution,
};
use pfem::mechanics::plasticity::J2;
use pfem::{Mat2, Point};

const MU: f64 = 925.0;
const LAMBDA: f64 = 2160.0;

fn perfect() -> J2 {
    J2::new(MU, LAMBDA, 20.0)
}

/// Every boundary node of the unit square prescribed to `x = F X` at the
/// end of the step, given the step-start positions `xi` and the reference
/// positions `x0`.
fn affine_boundary(m: &Mesh, xi: &[Point], f_end: &Mat2) -> Vec<Prescribed> {
    let on_b = nodes_where(&m.x, |q| q[0] == 0.0 || q[1] == 0.0 || q[0] == 1.0 || q[1] == 1.0);
    let mut p = Vec::new();
    for n in on_b {
        let x0 = m.x[n as usize];
        for c in 0..2 {
            let target = f_end[(c, 0)] * x0[0] + f_end[(c, 1)] * x0[1];
            p.push(Prescribed {
                node: n,
                comp: c as u8,
                increment: target - xi[n as usize][c],
            });
        }
    }
    p
}

/// Runs `steps` load steps of the path `f_at(t)` (t = k / steps) on mesh
/// `m`, carrying positions, `F_old` and the history exactly (same mesh).
/// Returns the last solution.
fn run_path(
    m: &Mesh,
    model: J2,
    element: ElementKind,
    steps: usize,
    f_at: impl Fn(f64) -> Mat2,
    options: NewtonOptions,
) -> (StepSolution, Vec<Vec<f64>>) {
    let mut xi = m.x.clone();
    let mut f_old = vec![Mat2::identity(); m.tris.len()];
    let mut hist = vec![GaussHistory::VIRGIN; m.tris.len()];
    let mut reuse = Reuse::default();
    let mut last = None;
    let mut logs = Vec::new();
    for k in 1..=steps {
        let presc = affine_boundary(m, &xi, &f_at(k as f64 / steps as f64));
        let p = StepProblem::new(&xi, &m.tris, &f_old, model, &presc)
            .with_history(Some(&hist))
            .with_element(element)
            .with_options(options);
        let sol = solve_step(&p, &mut reuse).unwrap_or_else(|e| panic!("step {k}: {e}"));
        logs.push(sol.log.iter().map(|l| l.residual_norm).collect());
        xi = add(&xi, &sol.u);
        f_old = sol.gauss_f.clone();
        hist = sol.history.clone();
        last = Some(sol);
    }
    (last.unwrap(), logs)
}

fn tight() -> NewtonOptions {
    NewtonOptions {
        tol_rel: 1e-13,
        ..NewtonOptions::default()
    }
}

/// Isochoric plane-strain stretch `F = diag(l, 1/l)` imposed on the whole
/// boundary of a jittered mesh: the state is homogeneous, elastic until
/// `2 sqrt 2 mu ln l = sqrt(2/3) yield_stress`, then the in-plane stress
/// difference is `2k`, `k = yield_stress / sqrt 3` (perfect plasticity),
/// with `sigma_xx + sigma_yy = 0 = sigma_33` and `e = sqrt(2/3)(2 sqrt 2 ln l - sqrt(2/3) yield_stress / mu) / 2`.
/// 1 step and 20 steps agree (proportional path) to 1e-10, for both triangles.
#[test]
fn homogeneous_isochoric_stretch_closed_form_and_one_step_equals_many() {
    let m = grid(4, 4, 1.0, 1.0, 0.2, 5);
    let model = perfect();
    let k = model.yield_stress / 3f64.sqrt();
    let lnl = 0.05;
    let f_at = |t: f64| Mat2::new((t * lnl).exp(), 0.0, 0.0, (-t * lnl).exp());
    for element in [ElementKind::Linear, ElementKind::FBar] {
        let (one, _) = run_path(&m, model, element, 1, f_at, tight());
        let (many, _) = run_path(&m, model, element, 20, f_at, tight());
        let e_expect = (2.0f64 / 3.0).sqrt() * (2.0 * 2f64.sqrt() * MU * lnl - (2.0f64 / 3.0).sqrt() * model.yield_stress)
            / (2.0 * MU);
        for s in [&one, &many] {
            for t in 0..m.tris.len() {
                let sg = s.cauchy[t];
                assert!((sg[(0, 0)] - sg[(1, 1)] - 2.0 * k).abs() < 1e-9 * k, "{element:?}: {sg}");
                assert!((sg[(0, 0)] + sg[(1, 1)]).abs() < 1e-9 * k);
                assert!(sg[(0, 1)].abs() < 1e-9 * k && s.cauchy_33[t].abs() < 1e-9 * k);
                assert!((s.history[t].eps_p - e_expect).abs() < 1e-9 * e_expect);
                let f = f_at(1.0);
                assert!((s.gauss_f[t] - f).norm() < 1e-10);
            }
        }
        for t in 0..m.tris.len() {
            assert!((one.cauchy[t] - many.cauchy[t]).norm() < 1e-10 * k);
            let (a, b) = (one.history[t], many.history[t]);
            assert!((a.eps_p - b.eps_p).abs() < 1e-10 * a.eps_p);
            for c in 0..4 {
                assert!((a.be[c] - b.be[c]).abs() < 1e-10, "{a:?} {b:?}");
            }
        }
        // Stored elastic energy: W_e = mu (eps_1^2 + eps_2^2) with the
        // elastic log strains at the yield surface, |s| = 2 mu sqrt 2 eps = sqrt(2/3) yield_stress.
        let eps_e = (2.0f64 / 3.0).sqrt() * model.yield_stress / (2.0 * MU * 2f64.sqrt());
        let w = MU * 2.0 * eps_e * eps_e;
        assert!((many.energy - w).abs() < 1e-9 * w, "{} vs {w}", many.energy);
        eprintln!(
            "{element:?}: sigma_xx - sigma_yy = {:.12} (2k = {:.12}), e = {:.6e}",
            many.cauchy[0][(0, 0)] - many.cauchy[0][(1, 1)],
            2.0 * k,
            many.history[0].eps_p
        );
    }
}
