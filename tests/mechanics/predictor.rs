//! The predicted start of a load step (docs/method.md §4.6): the same answer
//! as the tangent predictor to the Newton tolerance (oracle: the solve
//! without it), fewer iterations on a smooth load path, the fallback when
//! the predicted start fails, and when it is not used.

use crate::support::*;
use pfem::mechanics::element::ElementKind;
use pfem::mechanics::newton::{solve_step, NewtonOptions, Prescribed, Reuse, StepSolution};
use pfem::{Mat2, Point};

/// `steps` load steps on the fixed mesh (positions moved, `F_old` the
/// previous step's Gauss-point `F`), with or without the predicted start.
fn path(steps: usize, predictor: bool) -> Vec<StepSolution> {
    let opts = NewtonOptions {
        tol_rel: 1e-10,
        ..NewtonOptions::default()
    };
    plate_path(6, 0.05, steps, opts, ElementKind::Linear, predictor)
}

fn max_diff(a: &[Point], b: &[Point]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn same_answer_to_the_tolerance_in_fewer_iterations() {
    let with = path(6, true);
    let without = path(6, false);
    let iters = |s: &[StepSolution]| s.iter().map(|s| s.log.len()).collect::<Vec<_>>();
    println!("iterations with {:?}, without {:?}", iters(&with), iters(&without));
    // Step 1 has no previous increment: the same solve, bit for bit.
    assert!(with[0].prediction.is_none());
    assert_eq!(with[0].u, without[0].u);
    let umax = without
        .iter()
        .flat_map(|s| s.u.iter())
        .map(|u| u[0].abs().max(u[1].abs()))
        .fold(0.0, f64::max);
    for (k, (a, b)) in with.iter().zip(&without).enumerate().skip(1) {
        let p = a.prediction.expect("steps after the first have a predicted start");
        assert!(!p.fell_back);
        // Equal increments: s = 1 (the solver's u carries the rounding of x - xi).
        assert!((p.extrapolation.scale - 1.0).abs() < 1e-12, "{p:?}");
        assert_eq!(
            p.extrapolation.previous_ratio.is_some(),
            k >= 2,
            "quadratic from step 3"
        );
        // Both converged to ||R|| <= 1e-10 ||f_int||: positions agree to
        // about the tolerance times the displacement (measured: 1.2e-12 to
        // 9.7e-12, i.e. 6e-12 to 5e-11 of max |u|).
        let d = max_diff(&a.u, &b.u);
        println!("step {}: |u_pred - u_tangent|_inf = {d:e} (max |u| {umax:e})", k + 1);
        assert!(d <= 1e-9 * umax, "step {}: {d:e}", k + 1);
    }
    let sum = |s: &[StepSolution]| s[1..].iter().map(|s| s.log.len()).sum::<usize>();
    assert!(
        sum(&with) < sum(&without),
        "{:?} vs {:?}",
        iters(&with),
        iters(&without)
    );
}

/// A predicted start that inverts elements falls back to the tangent
/// predictor: the same solution as without the predictor, bit for bit, and
/// not a cut.
#[test]
fn a_failed_predicted_start_falls_back_to_the_tangent_predictor() {
    let (m, presc) = plate_problem(6, 0.05);
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let opts = NewtonOptions {
        tol_rel: 1e-10,
        ..NewtonOptions::default()
    };
    // Proportional on the prescribed dofs (so it is used), wild elsewhere.
    let mut rng = pfem::testing::Rng(7);
    let mut prev: Vec<Point> = (0..m.x.len())
        .map(|_| [50.0 * (rng.f() - 0.5), 50.0 * (rng.f() - 0.5)])
        .collect();
    for p in &presc {
        prev[p.node as usize][p.comp as usize] = p.increment;
    }
    let base = solve_step(&problem(&m.x, &m.tris, &f_old, &presc, opts), &mut Reuse::default()).unwrap();
    let sol = solve_step(
        &problem(&m.x, &m.tris, &f_old, &presc, opts).with_previous(Some(&prev), None),
        &mut Reuse::default(),
    )
    .unwrap();
    let p = sol.prediction.expect("used");
    assert!(p.fell_back, "{p:?}");
    assert_eq!(sol.cuts, 0);
    assert_eq!(sol.u, base.u);
    assert_eq!(
        sol.log.len(),
        base.log.len() + sol.log.iter().filter(|l| l.sub_increment == 0).count()
    );
}

/// Not used when the prescribed increments are not the previous ones scaled
/// (a changed set of constrained dofs); used with the ratio when they are.
#[test]
fn used_only_for_proportional_prescribed_increments() {
    let (m, presc) = plate_problem(4, 0.05);
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let opts = NewtonOptions {
        tol_rel: 1e-10,
        ..NewtonOptions::default()
    };
    let base = solve_step(&problem(&m.x, &m.tris, &f_old, &presc, opts), &mut Reuse::default()).unwrap();
    let solve = |prev: &[Point], presc: &[Prescribed]| {
        solve_step(
            &problem(&m.x, &m.tris, &f_old, presc, opts).with_previous(Some(prev), None),
            &mut Reuse::default(),
        )
        .unwrap()
    };
    // Half the previous increment: s = 2.
    let half: Vec<Point> = base.u.iter().map(|u| [0.5 * u[0], 0.5 * u[1]]).collect();
    let s = solve(&half, &presc).prediction.unwrap().extrapolation.scale;
    assert!((s - 2.0).abs() < 1e-12, "{s}");
    // One prescribed dof did not move before (newly displaced): not used.
    let mut moved = base.u.clone();
    moved[presc[0].node as usize][presc[0].comp as usize] = 0.0;
    let sol = solve(&moved, &presc);
    assert!(sol.prediction.is_none());
    assert_eq!(sol.u, base.u);
    // The load reversed: not used.
    let back: Vec<Point> = base.u.iter().map(|u| [-u[0], -u[1]]).collect();
    assert!(solve(&back, &presc).prediction.is_none());
    // No prescribed motion at all: not used.
    let zero: Vec<Prescribed> = presc.iter().map(|p| Prescribed { increment: 0.0, ..*p }).collect();
    assert!(solve(&base.u, &zero).prediction.is_none());
}
