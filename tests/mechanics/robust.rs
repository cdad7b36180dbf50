//! Newton behaviour, robustness, singular-piece handling, caching.

use crate::support::*;
use pfem::mechanics::newton::{
    at_roundoff, solve_step, HoldReason, NewtonOptions, Prescribed, Reuse, SolveError, ROUNDOFF_FACTOR,
};
use pfem::Mat2;

#[test]
fn newton_converges_quadratically() {
    let (m, presc) = plate_problem(8, 0.25);
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let opts = NewtonOptions {
        tol_rel: 1e-12,
        ..NewtonOptions::default()
    };
    let sol = solve_step(&problem(&m.x, &m.tris, &f_old, &presc, opts), &mut Reuse::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let r: Vec<f64> = sol.log.iter().map(|l| l.residual_norm).collect();
    println!(
        "residuals: {r:?}, step lengths {:?}",
        sol.log.iter().map(|l| l.step_length).collect::<Vec<_>>()
    );
    assert_eq!(sol.sub_increments, 1);
    // Order estimate p = ln(r_{k+1}/r_k) / ln(r_k/r_{k-1}) on the last
    // triple whose newest residual is above the round-off level.
    let mut checked = false;
    for k in (1..r.len() - 1).rev() {
        if r[k + 1] > 1e-9 * r[0] && r[k] < 1e-2 * r[0] {
            let q = (r[k + 1] / r[k]).ln() / (r[k] / r[k - 1]).ln();
            println!("convergence order estimate at iteration {k}: {q:.3}");
            assert!((1.7..=2.6).contains(&q), "order {q} at iteration {k}");
            checked = true;
            break;
        }
    }
    assert!(checked, "not enough iterations to observe the rate: {r:?}");
    assert!(sol.log.iter().all(|l| l.step_length == 1.0));
}

/// A tolerance below what round-off allows (here zero) is met at the
/// residual's round-off floor in one pass: the iterations stop when the
/// residual stagnates within `ROUNDOFF_FACTOR` of the floor, the step reports
/// it, and no cut is tried (a cut cannot lower a floor). The same problem
/// with a reachable tolerance converges to the same positions.
#[test]
fn stagnation_at_round_off_ends_in_one_pass() {
    let (m, presc) = plate_problem(8, 0.25);
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let zero = NewtonOptions {
        tol_rel: 0.0,
        tol_abs: Some(0.0),
        max_cuts: 8,
        ..NewtonOptions::default()
    };
    let sol = solve_step(&problem(&m.x, &m.tris, &f_old, &presc, zero), &mut Reuse::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let r: Vec<f64> = sol.log.iter().map(|l| l.residual_norm).collect();
    println!("residuals {r:?}, round-off exits {:?}", sol.roundoff);
    assert_eq!((sol.sub_increments, sol.cuts), (1, 0), "one pass, no cut");
    assert_eq!(sol.roundoff.len(), 1);
    let exit = sol.roundoff[0];
    assert!(exit.floor > 0.0 && exit.floor < 1e-9 * r[0], "{exit:?}");
    assert_eq!(exit.residual_norm, *r.last().unwrap());
    assert!(exit.residual_norm <= ROUNDOFF_FACTOR * exit.floor);
    // The last iteration gained less than a factor 10: stagnation, not convergence.
    assert!(r[r.len() - 1] > 0.1 * r[r.len() - 2], "{r:?}");
    assert!(r.len() <= 8, "stopped soon after the floor: {r:?}");

    let tight = solve_step(&problem(&m.x, &m.tris, &f_old, &presc, tight()), &mut Reuse::default()).unwrap();
    assert!(
        tight.roundoff.is_empty(),
        "a reachable tolerance is met: {:?}",
        tight.roundoff
    );
    let scale = m.x.iter().map(|p| p[0].abs().max(p[1].abs())).fold(0.0, f64::max);
    for (a, b) in sol.u.iter().zip(&tight.u) {
        assert!((a[0] - b[0]).abs().max((a[1] - b[1]).abs()) <= 1e-12 * scale);
    }
}

#[test]
fn the_round_off_test_needs_both_the_floor_and_the_stagnation() {
    let floor = 1e-9;
    assert!(at_roundoff(2e-9, 3e-9, floor), "stagnating at the floor");
    assert!(!at_roundoff(2e-9, 1e-6, floor), "still converging fast near the floor");
    assert!(!at_roundoff(1e-6, 1.1e-6, floor), "stagnating far above the floor");
    assert!(at_roundoff(
        ROUNDOFF_FACTOR * floor,
        f64::INFINITY.min(2.0 * ROUNDOFF_FACTOR * floor),
        floor
    ));
    assert!(!at_roundoff(
        1.01 * ROUNDOFF_FACTOR * floor,
        1.02 * ROUNDOFF_FACTOR * floor,
        floor
    ));
    assert!(!at_roundoff(1e-9, 1e-9, f64::NAN), "no floor known: never");
}

#[test]
fn stretch_of_three_in_one_step() {
    let (w, h, s) = (1.0, 1.0, 3.0);
    let m = grid(6, 6, w, h, 0.2, 4);
    let mut p = fix(&nodes_where(&m.x, |q| q[1] == 0.0), 1, 0.0);
    p.extend(fix(&nodes_where(&m.x, |q| q[0] == 0.0), 0, 0.0));
    p.extend(fix(&nodes_where(&m.x, |q| q[1] == h), 1, (s - 1.0) * h));
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let sol = solve_step(&problem(&m.x, &m.tris, &f_old, &p, tight()), &mut Reuse::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let a = lateral_stretch(s);
    for t in 0..m.tris.len() {
        assert!(rel(&sol.gauss_f[t], &Mat2::new(a, 0.0, 0.0, s)) < 1e-9);
    }
    println!(
        "stretch 3: sub-increments {}, cuts {}, iterations {}",
        sol.sub_increments,
        sol.cuts,
        sol.log.len()
    );
    // With the line search off and few iterations allowed the step has to be cut.
    let opts = NewtonOptions {
        max_iter: 4,
        line_search: false,
        ..tight()
    };
    let sol =
        solve_step(&problem(&m.x, &m.tris, &f_old, &p, opts), &mut Reuse::default()).unwrap_or_else(|e| panic!("{e}"));
    assert!(sol.cuts > 0 && sol.sub_increments > 1);
    for t in 0..m.tris.len() {
        assert!(rel(&sol.gauss_f[t], &Mat2::new(a, 0.0, 0.0, s)) < 1e-9);
    }
    println!(
        "stretch 3, max_iter 4: sub-increments {}, cuts {}",
        sol.sub_increments, sol.cuts
    );
}

#[test]
fn compression_to_half_converges_or_fails_cleanly() {
    let (w, h) = (1.0, 1.0);
    let m = grid(6, 6, w, h, 0.2, 8);
    let mut p = fix(&nodes_where(&m.x, |q| q[1] == 0.0), 1, 0.0);
    p.extend(fix(&nodes_where(&m.x, |q| q[1] == 0.0 && q[0] == 0.0), 0, 0.0));
    p.extend(fix(&nodes_where(&m.x, |q| q[1] == h), 1, -0.5 * h));
    let f_old = vec![Mat2::identity(); m.tris.len()];
    match solve_step(
        &problem(&m.x, &m.tris, &f_old, &p, NewtonOptions::default()),
        &mut Reuse::default(),
    ) {
        Ok(sol) => {
            let a = lateral_stretch(0.5);
            println!(
                "compression 0.5: converged, sub-increments {}, cuts {}, factorization {:?}",
                sol.sub_increments, sol.cuts, sol.factorization
            );
            for t in 0..m.tris.len() {
                assert!(sol.gauss_f[t].iter().all(|v| v.is_finite()));
                assert!(pfem::mechanics::tensor::det(&sol.gauss_f[t]) > 0.0);
            }
            // Homogeneous solution (bottom rollers + one pin): F = diag(a, 0.5).
            for t in 0..m.tris.len() {
                assert!(rel(&sol.gauss_f[t], &Mat2::new(a, 0.0, 0.0, 0.5)) < 1e-6);
            }
        }
        Err(e) => {
            println!("compression 0.5: {e}");
            assert!(matches!(e, SolveError::NotConverged { .. }));
            let msg = e.to_string();
            assert!(msg.contains("sub-increment") && msg.contains("element"), "{msg}");
        }
    }
    // Forcing a failure: no cuts, 1 iteration.
    let opts = NewtonOptions {
        max_iter: 1,
        max_cuts: 0,
        ..NewtonOptions::default()
    };
    let e = solve_step(&problem(&m.x, &m.tris, &f_old, &p, opts), &mut Reuse::default()).unwrap_err();
    let msg = e.to_string();
    println!("forced failure: {msg}");
    assert!(
        matches!(
            e,
            SolveError::NotConverged {
                sub_increment: 0,
                worst_element: Some(_),
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn unsupported_and_hinged_pieces_are_held_still() {
    // Block A: unit grid, supported (uniaxial rollers, top pulled).
    let a = grid(3, 3, 1.0, 1.0, 0.0, 1);
    let mut x = a.x.clone();
    let mut tris = a.tris.clone();
    let na = x.len() as u32;
    // Block B: a separate grid at x in [2, 3], no conditions at all.
    let b = grid(2, 2, 1.0, 1.0, 0.0, 1);
    for q in &b.x {
        x.push([q[0] + 2.0, q[1]]);
    }
    for t in &b.tris {
        tris.push(t.map(|i| i + na));
    }
    // Block C: two triangles hanging on A's top-right corner (node (1,1)) only.
    let corner = nodes_where(&a.x, |q| q == [1.0, 1.0])[0];
    let nc = x.len() as u32;
    x.push([2.0, 1.0]);
    x.push([2.0, 2.0]);
    x.push([1.0, 2.0]);
    tris.push([corner, nc, nc + 1]);
    tris.push([corner, nc + 1, nc + 2]);
    // A free particle.
    x.push([10.0, 10.0]);
    let s = 1.2;
    let mut p = fix(&nodes_where(&a.x, |q| q[1] == 0.0), 1, 0.0);
    p.extend(fix(&nodes_where(&a.x, |q| q[0] == 0.0), 0, 0.0));
    let top: Vec<u32> = nodes_where(&a.x, |q| q[1] == 1.0);
    p.extend(fix(&top, 1, s - 1.0));
    // A condition on the free particle is ignored.
    p.push(Prescribed {
        node: x.len() as u32 - 1,
        comp: 0,
        increment: 1.0,
    });
    let f_old = vec![Mat2::identity(); tris.len()];
    let sol =
        solve_step(&problem(&x, &tris, &f_old, &p, tight()), &mut Reuse::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(sol.free_particles, 1);
    assert_eq!(sol.u[x.len() - 1], [0.0, 0.0]);
    assert_eq!(sol.held_pieces.len(), 2, "{:?}", sol.held_pieces);
    let hb = &sol.held_pieces[0];
    assert_eq!(hb.reason, HoldReason::Unsupported);
    assert_eq!(hb.rank, 0);
    assert_eq!(hb.nodes, (na..na + b.x.len() as u32).collect::<Vec<_>>());
    let hc = &sol.held_pieces[1];
    assert_eq!(hc.reason, HoldReason::Hinged);
    assert_eq!(
        hc.nodes,
        vec![corner, nc, nc + 1, nc + 2]
            .into_iter()
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect::<Vec<_>>()
    );
    for n in na..nc + 3 {
        assert_eq!(sol.u[n as usize], [0.0, 0.0]);
    }
    // Block A with its corner held: not homogeneous any more, but finite and
    // in equilibrium; the free dofs carry no residual and the held hinge
    // carries a reaction.
    assert!(sol.u.iter().all(|u| u[0].is_finite() && u[1].is_finite()));
    assert!(sol.reactions[corner as usize][0].abs() > 0.0);
    // Without block C, A alone gives the closed form.
    let tris_ab: Vec<[u32; 3]> = tris[..tris.len() - 2].to_vec();
    let f_old = vec![Mat2::identity(); tris_ab.len()];
    let sol = solve_step(&problem(&x, &tris_ab, &f_old, &p, tight()), &mut Reuse::default()).unwrap();
    assert_eq!(sol.free_particles, 4);
    assert_eq!(sol.held_pieces.len(), 1);
    let al = lateral_stretch(s);
    for t in 0..a.tris.len() {
        assert!(rel(&sol.gauss_f[t], &Mat2::new(al, 0.0, 0.0, s)) < 1e-9);
    }
}

#[test]
fn reuse_cache_gives_identical_results() {
    let (m, presc) = plate_problem(6, 0.05);
    let steps = 3;
    let run = |cached: bool| {
        let mut reuse = Reuse::default();
        let mut x = m.x.clone();
        let mut f_old = vec![Mat2::identity(); m.tris.len()];
        let mut out = Vec::new();
        for _ in 0..steps {
            let prob = problem(&x, &m.tris, &f_old, &presc, NewtonOptions::default());
            let sol = if cached {
                solve_step(&prob, &mut reuse)
            } else {
                solve_step(&prob, &mut Reuse::default())
            }
            .unwrap();
            x = add(&x, &sol.u);
            f_old = sol.gauss_f.clone();
            out.push(sol);
        }
        (x, out, reuse.stats)
    };
    let (x1, s1, _) = run(false);
    let (x2, s2, stats) = run(true);
    assert_eq!(x1, x2);
    for (a, b) in s1.iter().zip(&s2) {
        assert_eq!(a.gauss_f, b.gauss_f);
        assert_eq!(a.reactions, b.reactions);
        assert_eq!(a.log, b.log);
    }
    assert_eq!(stats.pattern_builds, 1);
    assert_eq!(stats.symbolic_cholesky, 1);
    assert_eq!(stats.symbolic_lu, 0);
    // A different constraint set rebuilds the pattern.
    let mut reuse = Reuse::default();
    let f_old = vec![Mat2::identity(); m.tris.len()];
    solve_step(
        &problem(&m.x, &m.tris, &f_old, &presc, NewtonOptions::default()),
        &mut reuse,
    )
    .unwrap();
    let fewer = &presc[..presc.len() - 2];
    solve_step(
        &problem(&m.x, &m.tris, &f_old, fewer, NewtonOptions::default()),
        &mut reuse,
    )
    .unwrap();
    assert_eq!(reuse.stats.pattern_builds, 2);
}

#[test]
fn bad_input_is_rejected_with_names() {
    let m = grid(2, 2, 1.0, 1.0, 0.0, 1);
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let p = fix(&[0, 1, 2], 1, 0.0);
    let mut tris = m.tris.clone();
    tris[3] = [tris[3][0], tris[3][2], tris[3][1]];
    let e = solve_step(&problem(&m.x, &tris, &f_old, &p, tight()), &mut Reuse::default()).unwrap_err();
    assert!(e.to_string().contains("element 3"), "{e}");
    let mut tris = m.tris.clone();
    tris[1][0] = 99;
    let e = solve_step(&problem(&m.x, &tris, &f_old, &p, tight()), &mut Reuse::default()).unwrap_err();
    assert!(
        e.to_string().contains("triangle 1") && e.to_string().contains("99"),
        "{e}"
    );
    let mut x = m.x.clone();
    x[4][1] = f64::NAN;
    let e = solve_step(&problem(&x, &m.tris, &f_old, &p, tight()), &mut Reuse::default()).unwrap_err();
    assert!(e.to_string().contains("particle 4"), "{e}");
    let e = solve_step(&problem(&m.x, &m.tris, &f_old[1..], &p, tight()), &mut Reuse::default()).unwrap_err();
    assert!(matches!(e, SolveError::InvalidInput(_)));
    let mut f_bad = f_old.clone();
    f_bad[2] = Mat2::new(1.0, 0.0, 0.0, -1.0);
    let e = solve_step(&problem(&m.x, &m.tris, &f_bad, &p, tight()), &mut Reuse::default()).unwrap_err();
    assert!(e.to_string().contains("triangle 2"), "{e}");
    let mut p2 = p.clone();
    p2.push(Prescribed {
        node: 0,
        comp: 1,
        increment: 0.5,
    });
    let e = solve_step(&problem(&m.x, &m.tris, &f_old, &p2, tight()), &mut Reuse::default()).unwrap_err();
    assert!(e.to_string().contains("particle 0"), "{e}");
}

/// Body force: a hanging column (top fixed) under its own weight; the total
/// reaction equals the weight, and with f per step-start volume the load is
/// dead (independent of the deformation).
#[test]
fn body_force_reaction_equals_weight() {
    let (w, h) = (1.0, 4.0);
    let m = grid(3, 8, w, h, 0.2, 3);
    let mut p = fix(&nodes_where(&m.x, |q| q[1] == h), 0, 0.0);
    p.extend(fix(&nodes_where(&m.x, |q| q[1] == h), 1, 0.0));
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let g = -50.0;
    let prob = pfem::mechanics::newton::StepProblem {
        body_force: [0.0, g],
        ..problem(&m.x, &m.tris, &f_old, &p, tight())
    };
    let sol = solve_step(&prob, &mut Reuse::default()).unwrap();
    let ry: f64 = sol.reactions.iter().map(|r| r[1]).sum();
    let rx: f64 = sol.reactions.iter().map(|r| r[0]).sum();
    assert!((ry + g * w * h).abs() < 1e-9 * (g * w * h).abs(), "{ry}");
    assert!(rx.abs() < 1e-9 * (g * w * h).abs());
    assert!(sol.u.iter().all(|u| u[1] <= 1e-15));
}
