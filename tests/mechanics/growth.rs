//! Adaptive sub-increments (`NewtonOptions::growth`, `min_fraction`,
//! `first_fraction`; docs/method.md §4.4): a hard step is cut, the
//! sub-increments grow back after easy ones, the step ends at the same
//! equilibrium (hyperelastic: path independent, to the tolerance), the
//! next step starts from where the last ended, and a cut below
//! `min_fraction` fails the step with the limit named.

use crate::support::{fix, grid, nodes_where, tight, MAT};
use pfem::mechanics::newton::{solve_step, NewtonOptions, Reuse, SolveError, StepProblem};
use pfem::Mat2;

#[allow(clippy::result_large_err)] // SolveError grew with ElementError::Plasticity (issue 16); shrinking it is open
fn compress(options: NewtonOptions, scale: f64) -> Result<pfem::mechanics::newton::StepSolution, SolveError> {
    let m = grid(6, 6, 10.0, 10.0, 0.2, 3);
    let bottom = nodes_where(&m.x, |p| p[1] == 0.0);
    let top = nodes_where(&m.x, |p| p[1] == 10.0);
    let mut presc = fix(&bottom, 0, 0.0);
    presc.extend(fix(&bottom, 1, 0.0));
    presc.extend(fix(&top, 0, 3.0 * scale));
    presc.extend(fix(&top, 1, -5.0 * scale));
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let p = StepProblem::new(&m.x, &m.tris, &f_old, MAT, &presc).with_options(options);
    solve_step(&p, &mut Reuse::default())
}

/// The step after a hard one starts with its last sub-increment (here
/// 1/16) and doubles it after each easy one: 1/16, 1/8, 1/4, 1/2 and the
/// remaining 1/16, five sub-increments instead of sixteen, ending at the
/// same equilibrium as the step taken whole.
#[test]
fn sub_increments_grow_back_after_easy_ones() {
    let whole = compress(tight(), 0.2).unwrap();
    assert_eq!((whole.sub_increments, whole.cuts), (1, 0));
    let grown = compress(
        NewtonOptions {
            growth: 2.0,
            first_fraction: 1.0 / 16.0,
            ..tight()
        },
        0.2,
    )
    .unwrap();
    let g = grown.growth.expect("growth reported");
    println!("{} sub-increments, {g:?}", grown.sub_increments);
    assert_eq!(grown.sub_increments, 5);
    assert_eq!(grown.cuts, 0);
    assert_eq!(g.grown, 4);
    assert_eq!(
        (g.first_fraction, g.smallest, g.next_fraction),
        (1.0 / 16.0, 1.0 / 16.0, 1.0)
    );
    let targets: Vec<f64> = grown
        .log
        .iter()
        .filter(|l| l.iteration == 0)
        .map(|l| l.load_factor)
        .collect();
    assert_eq!(targets, [1.0 / 16.0, 3.0 / 16.0, 7.0 / 16.0, 15.0 / 16.0, 1.0]);
    // Without growth the first fraction is not used: the step is taken whole.
    let plain = compress(
        NewtonOptions {
            first_fraction: 1.0 / 16.0,
            ..tight()
        },
        0.2,
    )
    .unwrap();
    assert_eq!(plain.u, whole.u, "growth = 1 keeps the results bit for bit");
    // The same equilibrium: neo-Hooke is path independent.
    let worst = whole
        .u
        .iter()
        .zip(&grown.u)
        .map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "{worst:e}");
}

#[test]
fn a_cut_below_min_fraction_fails_the_step() {
    let base = NewtonOptions { max_iter: 3, ..tight() };
    let fixed = compress(base, 1.0).unwrap();
    // Allow one cut less than the step needed.
    let smallest = 0.5f64.powi(fixed.cuts as i32);
    let e = compress(
        NewtonOptions {
            min_fraction: smallest * 1.5,
            ..base
        },
        1.0,
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("solver.min_fraction"), "{msg}");
    assert!(matches!(e, SolveError::NotConverged { .. }));
}
