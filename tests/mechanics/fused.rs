//! One element loop per Newton iteration (docs/method.md §4.4): the
//! evaluation of a state that may start the next iteration assembles its
//! tangent too (`NewtonOptions::fused`, the default). Oracle: the same
//! load steps with `fused = false` (a residual-only evaluation of every
//! trial, the tangent assembled again at the start of each iteration) give
//! the same bits: displacements, Gauss-point `F` and stresses, reactions,
//! the Newton log (every residual norm, decrement and step length), the
//! round-off exits and the energy; and the fused runs do evaluate fewer
//! element loops. Covered: the tangent start, the predicted start, line
//! searches that reject trials (a step large enough to make them), the
//! linear and the F-bar triangle, one and two element-loop threads.

use crate::support::*;
use pfem::mechanics::element::ElementKind;
use pfem::mechanics::newton::{Merit, NewtonOptions, StepSolution};
use pfem::{Mat2, Point};

/// `steps` load steps of the plate with the predicted start from step 2;
/// `stretch` is the prescribed stretch per step.
fn path(fused: bool, element: ElementKind, stretch: f64, steps: usize, threads: usize) -> Vec<StepSolution> {
    path_with(fused, element, stretch, steps, threads, Merit::Residual)
}

fn path_with(
    fused: bool,
    element: ElementKind,
    stretch: f64,
    steps: usize,
    threads: usize,
    merit: Merit,
) -> Vec<StepSolution> {
    let opts = NewtonOptions {
        tol_rel: 1e-11,
        fused,
        threads,
        merit,
        ..NewtonOptions::default()
    };
    plate_path(5, stretch, steps, opts, element, true)
}

fn point_bits(v: &[Point]) -> Vec<[u64; 2]> {
    v.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect()
}

fn mat_bits(v: &[Mat2]) -> Vec<u64> {
    v.iter()
        .flat_map(|m| m.iter().map(|a| a.to_bits()).collect::<Vec<_>>())
        .collect()
}

/// Every result of the two runs bit for bit; returns the element loops
/// (tangent assemblies + residual-only evaluations) of each.
fn same_bits(a: &[StepSolution], b: &[StepSolution]) -> (u32, u32) {
    let (mut loops_a, mut loops_b) = (0, 0);
    for (k, (s, t)) in a.iter().zip(b).enumerate() {
        assert_eq!(point_bits(&s.u), point_bits(&t.u), "step {k}: displacements");
        assert_eq!(mat_bits(&s.gauss_f), mat_bits(&t.gauss_f), "step {k}: Gauss-point F");
        assert_eq!(mat_bits(&s.cauchy), mat_bits(&t.cauchy), "step {k}: stresses");
        assert_eq!(
            point_bits(&s.reactions),
            point_bits(&t.reactions),
            "step {k}: reactions"
        );
        assert_eq!(s.energy.to_bits(), t.energy.to_bits(), "step {k}: energy");
        assert_eq!(s.log.len(), t.log.len(), "step {k}: iterations");
        for (i, j) in s.log.iter().zip(&t.log) {
            assert_eq!(
                i.residual_norm.to_bits(),
                j.residual_norm.to_bits(),
                "step {k}: {i:?} / {j:?}"
            );
            assert_eq!(
                i.energy_norm.to_bits(),
                j.energy_norm.to_bits(),
                "step {k}: {i:?} / {j:?}"
            );
            assert_eq!(
                i.step_length.to_bits(),
                j.step_length.to_bits(),
                "step {k}: {i:?} / {j:?}"
            );
        }
        assert_eq!(s.roundoff, t.roundoff, "step {k}: round-off exits");
        assert_eq!((s.sub_increments, s.cuts), (t.sub_increments, t.cuts), "step {k}");
        // Without fusion no evaluation assembles the tangent early, and
        // every linear solve follows an assembly of its own.
        assert_eq!(t.timings.fused, 0, "step {k}");
        assert_eq!(t.timings.assemblies, t.timings.solves, "step {k}");
        loops_a += s.timings.assemblies + s.timings.residuals;
        loops_b += t.timings.assemblies + t.timings.residuals;
    }
    (loops_a, loops_b)
}

#[test]
fn fused_tangent_gives_the_same_bits_with_fewer_element_loops() {
    for element in [ElementKind::Linear, ElementKind::FBar] {
        for threads in [1, 2] {
            let a = path(true, element, 0.04, 4, threads);
            let b = path(false, element, 0.04, 4, threads);
            let (la, lb) = same_bits(&a, &b);
            let iterations: usize = a.iter().map(|s| s.log.len()).sum();
            println!(
                "{element:?}, {threads} threads: {iterations} Newton iterations, element loops {la} fused, {lb} not"
            );
            assert!(
                a.iter().skip(1).all(|s| s.prediction.is_some()),
                "the predicted start is used"
            );
            assert!(la < lb, "fewer element loops with the fused tangent: {la} against {lb}");
        }
    }
}

/// Single steps large enough that the line search rejects trials (with
/// the residual and the energy merit) and that sub-increments are cut: the
/// tangent assembled with a rejected trial or in a failed attempt is never
/// used, and the results stay the same bits.
#[test]
fn rejected_trials_and_cuts_change_nothing() {
    let (mut shortened, mut cuts) = (0, 0);
    for (element, stretch, merit) in [
        (ElementKind::Linear, -0.3, Merit::Residual),
        (ElementKind::Linear, -0.3, Merit::Energy),
        (ElementKind::Linear, -0.5, Merit::Residual),
        (ElementKind::FBar, 1.0, Merit::Residual),
    ] {
        let a = path_with(true, element, stretch, 1, 1, merit);
        let b = path_with(false, element, stretch, 1, 1, merit);
        same_bits(&a, &b);
        let short = a[0].log.iter().filter(|l| l.step_length < 1.0).count();
        println!(
            "{element:?}, stretch {stretch}, {merit:?}: {} iterations, {short} with a shortened step, {} cuts",
            a[0].log.len(),
            a[0].cuts
        );
        assert!(short > 0, "the line search shortens a step: {:?}", a[0].log);
        shortened += short;
        cuts += a[0].cuts;
    }
    assert!(
        shortened > 0 && cuts > 0,
        "trials rejected ({shortened}) and sub-increments cut ({cuts})"
    );
}
