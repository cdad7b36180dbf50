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
        let e_expect = (2.0f64 / 3.0).sqrt()
            * (2.0 * 2f64.sqrt() * MU * lnl - (2.0f64 / 3.0).sqrt() * model.yield_stress)
            / (2.0 * MU);
        for s in [&one, &many] {
            for t in 0..m.tris.len() {
                let sg = s.cauchy[t];
                assert!(
                    (sg[(0, 0)] - sg[(1, 1)] - 2.0 * k).abs() < 1e-9 * k,
                    "{element:?}: {sg}"
                );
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

/// The plane-strain flat punch on a block, half model by symmetry: the block
/// `[0, 5b] x [-4b, 0]` (`b = 1`, the punch's half-width), `n` cells per
/// `b`, cells split along alternating diagonals; `x = 0` symmetric
/// (`u_x = 0`), `x = 5b` on rollers (`u_x = 0`), the bottom fixed
/// vertically. The punch is rigid and smooth: its nodes (`y = 0`,
/// `x <= b`) get the vertical displacement, their horizontal one is free.
fn punch_mesh(n: usize) -> Mesh {
    let mut m = grid(5 * n, 4 * n, 5.0, 4.0, 0.0, 1);
    m.x.iter_mut().for_each(|q| q[1] -= 4.0);
    m
}

fn punch_bc(m: &Mesh, xi: &[Point], depth_inc: f64) -> (Vec<Prescribed>, Vec<u32>) {
    let eps = 1e-9;
    let mut p = Vec::new();
    let punch = nodes_where(&m.x, |q| q[1].abs() < eps && q[0] <= 1.0 + eps);
    for n in nodes_where(&m.x, |q| q[0].abs() < eps || (q[0] - 5.0).abs() < eps) {
        p.push(Prescribed {
            node: n,
            comp: 0,
            increment: 0.0,
        });
    }
    for n in nodes_where(&m.x, |q| (q[1] + 4.0).abs() < eps) {
        p.push(Prescribed {
            node: n,
            comp: 1,
            increment: 0.0,
        });
    }
    for &n in &punch {
        p.push(Prescribed {
            node: n,
            comp: 1,
            increment: -depth_inc,
        });
    }
    let _ = xi;
    (p, punch)
}

struct PunchRun {
    /// Mean punch pressure / (2 + pi) k after each step.
    ratio: Vec<f64>,
    /// Newton iterations per step.
    iterations: Vec<usize>,
    /// Residual norms of the last step's last sub-increment.
    last_log: Vec<f64>,
}

fn punch(n: usize, element: ElementKind, steps: usize, depth: f64) -> PunchRun {
    let m = punch_mesh(n);
    let model = J2::new(MU, LAMBDA, 0.2);
    let k = model.yield_stress / 3f64.sqrt();
    let limit = (2.0 + std::f64::consts::PI) * k;
    let mut xi = m.x.clone();
    let mut f_old = vec![Mat2::identity(); m.tris.len()];
    let mut hist = vec![GaussHistory::VIRGIN; m.tris.len()];
    let mut reuse = Reuse::default();
    let mut run = PunchRun {
        ratio: Vec::new(),
        iterations: Vec::new(),
        last_log: Vec::new(),
    };
    for step in 1..=steps {
        let (presc, punch) = punch_bc(&m, &xi, depth / steps as f64);
        let p = StepProblem::new(&xi, &m.tris, &f_old, model, &presc)
            .with_history(Some(&hist))
            .with_element(element);
        let sol = solve_step(&p, &mut reuse).unwrap_or_else(|e| panic!("n {n} {element:?} step {step}: {e}"));
        // The punch's force over its current (half) width.
        let force: f64 = punch.iter().map(|&i| -sol.reactions[i as usize][1]).sum();
        xi = add(&xi, &sol.u);
        let width = punch.iter().map(|&i| xi[i as usize][0]).fold(0.0, f64::max);
        run.ratio.push(force / width / limit);
        run.iterations.push(sol.log.len());
        let last_sub = sol.log.last().unwrap().sub_increment;
        run.last_log = sol
            .log
            .iter()
            .filter(|l| l.sub_increment == last_sub)
            .map(|l| l.residual_norm)
            .collect();
        f_old = sol.gauss_f.clone();
        hist = sol.history.clone();
    }
    run
}

/// Prandtl's limit pressure `(2 + pi) k` of a rigid flat punch on a
/// perfectly plastic half-space (smooth punch; the rough one has the same
/// limit), `k = yield_stress / sqrt 3`: the F-bar triangle approaches it
/// from above under refinement, the plain linear triangle overshoots more
/// on every mesh. Also: Newton ends quadratically in the plastic range (the
/// residual ratios of the last iterations).
///
/// CI runs 2 and 4 cells per `b`; `PFEM_STRESS=long` adds 8 (150 s in
/// release) and checks the rate and the extrapolated limit. Measured
/// (release, 2026-12-22), `p / (2 + pi) k` after the 8 steps: F-bar 1.2498,
/// 1.1312, 1.0690 (2, 4, 8 cells per b; error rate 0.93, 0.93: first order,
/// the punch corner is singular), plain 1.2728, 1.1461, 1.0815; the
/// first-order extrapolation `2 p_8 - p_4` of F-bar is 1.0068.
#[test]
fn prandtl_punch_limit_pressure() {
    let (steps, depth) = (8, 0.008);
    let long = std::env::var("PFEM_STRESS").map(|v| v == "long").unwrap_or(false);
    let sizes: &[usize] = if long { &[2, 4, 8] } else { &[2, 4] };
    let mut fbar_err = Vec::new();
    let mut plain_err = Vec::new();
    for &n in sizes {
        let mut line = format!("punch, {n} cells per b:");
        for element in [ElementKind::FBar, ElementKind::Linear] {
            let r = punch(n, element, steps, depth);
            let last = *r.ratio.last().unwrap();
            line += &format!(
                " {element:?} p/((2+pi)k) = {last:.4} (steps: {:?}, iterations {:?}; last residuals {:?})",
                r.ratio.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>(),
                r.iterations,
                r.last_log.iter().map(|v| format!("{v:.1e}")).collect::<Vec<_>>()
            );
            if element == ElementKind::FBar {
                fbar_err.push(last - 1.0);
                // Quadratic convergence: of the last iterations above the
                // round-off floor, e_{k+1} <= C e_k^2 (e = ||R|| / ||R_0||).
                let e: Vec<f64> = r.last_log.iter().map(|v| v / r.last_log[0]).collect();
                let orders: Vec<f64> = e
                    .windows(2)
                    .filter(|w| w[0] < 1e-2 && w[1] > 1e-14)
                    .map(|w| w[1].ln() / w[0].ln())
                    .collect();
                line += &format!(" orders {orders:?}");
                assert!(orders.iter().any(|&q| q > 1.7), "no quadratic step: {e:?}");
            } else {
                plain_err.push(last - 1.0);
            }
        }
        eprintln!("{line}");
    }
    let rates: Vec<f64> = fbar_err.windows(2).map(|w| (w[0].abs() / w[1].abs()).log2()).collect();
    let extrapolated = 1.0 + 2.0 * fbar_err[fbar_err.len() - 1] - fbar_err[fbar_err.len() - 2];
    eprintln!(
        "F-bar error p/p_limit - 1: {fbar_err:?}, observed rates {rates:?}, first-order extrapolation {extrapolated:.4}; plain: {plain_err:?}"
    );
    // From above, falling under refinement; the plain triangle above F-bar.
    assert!(fbar_err.iter().all(|&e| e > 0.0), "{fbar_err:?}");
    assert!(fbar_err.windows(2).all(|w| w[1] < 0.6 * w[0]), "{fbar_err:?}");
    assert!(
        fbar_err.iter().zip(&plain_err).all(|(f, p)| p > f),
        "{fbar_err:?} {plain_err:?}"
    );
    assert!((extrapolated - 1.0).abs() < 0.03, "{extrapolated}");
    if long {
        assert!(rates.iter().all(|&r| r > 0.8), "{rates:?}");
        assert!(fbar_err[2] < 0.08, "{fbar_err:?}");
    }
}

/// The assembled tangent of the solve (`newton::system_at`) against central
/// differences of the assembled residual, at a plastic trial state of the
/// punch (elements yielding, unloading and elastic), for the linear and the
/// F-bar triangle (whose pattern holds the patch couplings).
#[test]
fn assembled_tangent_matches_finite_differences() {
    use pfem::mechanics::newton::{system_at, NO_EQUATION};
    let m = punch_mesh(1);
    let model = J2::new(MU, LAMBDA, 0.2);
    for element in [ElementKind::Linear, ElementKind::FBar] {
        // A plastic history from a first step, then a trial state of the second.
        let (presc, _) = punch_bc(&m, &m.x, 0.004);
        let f_old = vec![Mat2::identity(); m.tris.len()];
        let hist0 = vec![GaussHistory::VIRGIN; m.tris.len()];
        let p = StepProblem::new(&m.x, &m.tris, &f_old, model, &presc)
            .with_history(Some(&hist0))
            .with_element(element);
        let sol = solve_step(&p, &mut Reuse::default()).unwrap();
        let xi = add(&m.x, &sol.u);
        let hist = sol.history.clone();
        assert!(hist.iter().filter(|h| h.eps_p > 0.0).count() >= 4);
        let (presc, _) = punch_bc(&m, &xi, 0.004);
        let p = StepProblem::new(&xi, &m.tris, &sol.gauss_f, model, &presc)
            .with_history(Some(&hist))
            .with_element(element);
        let mut rng = pfem::testing::Rng(3);
        let x: Vec<Point> = xi
            .iter()
            .zip(&sol.u)
            .map(|(q, u)| [q[0] + 0.9 * u[0] + 1e-4 * rng.s(), q[1] + 0.9 * u[1] + 1e-4 * rng.s()])
            .collect();
        let sys = system_at(&p, &x).unwrap();
        let n_eq = sys.eq.iter().filter(|&&e| e != NO_EQUATION).count();
        let mut k = vec![vec![0.0; n_eq]; n_eq];
        for &(r, c, v) in &sys.entries {
            k[r][c] += v;
        }
        let kscale = sys.entries.iter().map(|e| e.2.abs()).fold(0.0, f64::max);
        let h = 1e-7;
        let mut worst = 0.0f64;
        for (d, &ed) in sys.eq.iter().enumerate() {
            if ed == NO_EQUATION {
                continue;
            }
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[d / 2][d % 2] += h;
            xm[d / 2][d % 2] -= h;
            let (rp, rm) = (
                system_at(&p, &xp).unwrap().residual,
                system_at(&p, &xm).unwrap().residual,
            );
            for (i, &ei) in sys.eq.iter().enumerate() {
                if ei == NO_EQUATION {
                    continue;
                }
                let fd = (rp[i] - rm[i]) / (2.0 * h);
                worst = worst.max((fd - k[ei as usize][ed as usize]).abs() / kscale);
            }
        }
        eprintln!(
            "{element:?}: assembled tangent vs FD of the residual: max error / max entry {worst:.1e} ({} entries in the pattern)",
            sys.nnz
        );
        assert!(worst < 1e-6, "{element:?}: {worst}");
    }
}
