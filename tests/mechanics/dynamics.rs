//! Implicit dynamics (Bossak-Newmark, `pfem::mechanics::dynamics`, docs/method.md
//! §13) on fixed meshes, step after step with the exact carry of `F`
//! (`F_old` = the last step's Gauss-point `F`). Oracles: a rigid translation
//! (exact), the first longitudinal mode of a plane-strain bar against
//! `c / (4 L)` with its fitted convergence rate, the energy of a free
//! vibration (conserved to second order by the undamped scheme, exactly in
//! the linear limit; damped at high frequency by `rho_inf < 1`).

use crate::support::{grid, nodes_where, tight, Mesh, MAT};
use pfem::mechanics::dynamics::{Bossak, Dynamics};
use pfem::mechanics::newton::{solve_step, NewtonOptions, Prescribed, Reuse, StepProblem, StepSolution};
use pfem::testing::Rng;
use pfem::{Mat2, Point};

/// One history: the state after each step.
struct March {
    x: Vec<Point>,
    v: Vec<Point>,
    /// Per step: the solution.
    steps: Vec<StepSolution>,
}

/// `steps` dynamic steps of `dt` on the fixed mesh `m` from rest
/// configuration with velocity `v0`, prescribed increments `presc` every
/// step (0 for supports).
#[allow(clippy::too_many_arguments)]
fn march(
    m: &Mesh,
    presc: &[Prescribed],
    density: f64,
    dt: f64,
    scheme: Bossak,
    v0: &[Point],
    steps: usize,
    options: NewtonOptions,
    keep: bool,
) -> March {
    let mut x = m.x.clone();
    let mut f_old = vec![Mat2::identity(); m.tris.len()];
    let mut v = v0.to_vec();
    let mut a: Option<Vec<Point>> = None;
    let mut reuse = Reuse::default();
    let mut out = Vec::new();
    for s in 0..steps {
        let dynamics = Dynamics {
            density,
            dt,
            scheme,
            v: &v,
            a: a.as_deref(),
        };
        let p = StepProblem::new(&x, &m.tris, &f_old, MAT, presc)
            .with_options(options)
            .with_dynamics(Some(dynamics));
        let sol = solve_step(&p, &mut reuse).unwrap_or_else(|e| panic!("step {s}: {e}"));
        for (xi, u) in x.iter_mut().zip(&sol.u) {
            xi[0] += u[0];
            xi[1] += u[1];
        }
        f_old = sol.gauss_f.clone();
        let motion = sol.motion.clone().expect("a dynamic step reports its motion");
        v = motion.v;
        a = Some(motion.a);
        if keep {
            out.push(sol);
        }
    }
    March { x, v, steps: out }
}

/// A free body (no support at all) with a uniform velocity moves as a
/// rigid body: `x = X0 + n dt v0` at every particle, `v = v0`, `a = 0`, to
/// round-off, for the undamped and the damped scheme; the piece is loose
/// (not held, as the quasi-static solve would hold it).
#[test]
fn free_body_in_uniform_motion_moves_exactly() {
    let m = grid(5, 3, 10.0, 6.0, 0.3, 7);
    let v0 = [3.0e3, -2.0e3];
    let (dt, steps) = (1e-4, 25);
    for rho in [1.0, 0.5] {
        let r = march(
            &m,
            &[],
            7.85e-9,
            dt,
            Bossak::from_spectral_radius(rho),
            &vec![v0; m.x.len()],
            steps,
            NewtonOptions::default(),
            true,
        );
        let t = steps as f64 * dt;
        let mut worst_x: f64 = 0.0;
        let mut worst_v: f64 = 0.0;
        for (i, p) in r.x.iter().enumerate() {
            for c in 0..2 {
                let want = m.x[i][c] + t * v0[c];
                worst_x = worst_x.max((p[c] - want).abs());
                worst_v = worst_v.max((r.v[i][c] - v0[c]).abs());
            }
        }
        println!("rho_inf {rho}: worst |x - (X0 + t v0)| = {worst_x:e} mm, |v - v0| = {worst_v:e} mm/s");
        // Exact up to the Newton tolerance and round-off: the acceleration
        // a = (u - u~) / (beta h^2) differences positions of ~17 mm, so each
        // step's rounding eps |x| reaches v as ~eps |x| / h = 4e-11 mm/s.
        // Measured (2026-12-17): 3.4e-13 mm, 1.8e-9 mm/s undamped,
        // 7.2e-12 mm, 4.8e-9 mm/s with rho_inf = 0.5.
        assert!(worst_x < 2e-11, "{worst_x:e}");
        assert!(worst_v < 1e-11 * v0[0].abs(), "{worst_v:e}");
        for s in &r.steps {
            assert!(s.held_pieces.is_empty());
            assert_eq!(s.loose_pieces.len(), 1);
            let mo = s.motion.as_ref().unwrap();
            let ke = 0.5 * mo.mass * (v0[0] * v0[0] + v0[1] * v0[1]);
            assert!((mo.kinetic_energy - ke).abs() < 1e-9 * ke);
            assert!(mo.a.iter().flatten().all(|a| a.abs() < 1e-3 * v0[0].abs() / dt));
        }
        let total_mass = r.steps[0].motion.as_ref().unwrap().mass;
        assert!((total_mass - 7.85e-9 * 60.0).abs() < 1e-12 * total_mass);
    }
    // The same body quasi-static: held still (docs/method.md §3).
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let p = StepProblem::new(&m.x, &m.tris, &f_old, MAT, &[]);
    let sol = solve_step(&p, &mut Reuse::default()).unwrap();
    assert_eq!(sol.held_pieces.len(), 1);
    assert!(sol.motion.is_none());
    assert!(sol.u.iter().flatten().all(|&u| u == 0.0));
}

/// The period of the first longitudinal mode of a plane-strain bar of
/// length `L` fixed at `x = 0` (`ux = 0`) on rollers (`uy = 0` everywhere),
/// `T = 4 L / c`, `c = sqrt((lambda + 2 mu) / rho)`, started from the mode's
/// velocity `v0 sin(pi x / (2 L))`, measured on `nx` cells with `dt` a fixed
/// fraction of the period: the period's relative error and its rate.
fn bar_period(nx: usize, scheme: Bossak) -> (f64, f64) {
    let (l, rho) = (100.0, 1e-9);
    let m = grid(nx, 1, l, l / nx as f64, 0.0, 1);
    let c = ((MAT.lambda + 2.0 * MAT.mu) / rho).sqrt();
    let period = 4.0 * l / c;
    let per_period = 8 * nx;
    let dt = period / per_period as f64;
    let mut presc: Vec<Prescribed> = nodes_where(&m.x, |p| p[0] == 0.0)
        .into_iter()
        .map(|node| Prescribed {
            node,
            comp: 0,
            increment: 0.0,
        })
        .collect();
    presc.extend((0..m.x.len() as u32).map(|node| Prescribed {
        node,
        comp: 1,
        increment: 0.0,
    }));
    // Strain amplitude 1e-7: the geometric nonlinearity shifts the period by ~1e-7.
    let omega = 2.0 * std::f64::consts::PI / period;
    let v_amp = 1e-7 * 2.0 * l / std::f64::consts::PI * omega;
    let v0: Vec<Point> =
        m.x.iter()
            .map(|p| [v_amp * (std::f64::consts::PI * p[0] / (2.0 * l)).sin(), 0.0])
            .collect();
    let tip = nodes_where(&m.x, |p| p[0] == l && p[1] == 0.0)[0] as usize;
    let steps = per_period + per_period / 4;
    let options = NewtonOptions {
        tol_abs: Some(0.0),
        ..tight()
    };
    let r = march(&m, &presc, rho, dt, scheme, &v0, steps, options, true);
    let mut u_prev = 0.0;
    let mut ux = 0.0;
    let mut crossing = None;
    for (s, sol) in r.steps.iter().enumerate() {
        ux += sol.u[tip][0];
        // The upward zero crossing after the half period.
        if s > per_period / 2 && u_prev < 0.0 && ux >= 0.0 {
            let frac = -u_prev / (ux - u_prev);
            crossing = Some((s as f64 + frac) * dt);
            break;
        }
        u_prev = ux;
    }
    let t = crossing.expect("the tip came back within 1.25 periods");
    ((t - period) / period, period)
}

#[test]
fn bar_first_longitudinal_mode_converges_to_c_over_4l() {
    let mut errors = Vec::new();
    for nx in [4, 8, 16, 32] {
        let (e, period) = bar_period(nx, Bossak::new(0.0));
        println!("nx {nx}: period {period:e} s, relative error {e:e}");
        errors.push(e);
    }
    let rates: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("fitted rates {rates:?}");
    // Lumped mass and the trapezoidal rule both lengthen the period, O(h^2) each.
    assert!(errors.iter().all(|&e| e > 0.0), "{errors:?}");
    for r in &rates[1..] {
        assert!((1.8..2.2).contains(r), "rate {r} ({errors:?})");
    }
    assert!(errors[3] < 2e-3, "{errors:?}");
    // The damped scheme is second order too (Bossak), with a larger constant.
    let (d16, _) = bar_period(16, Bossak::from_spectral_radius(0.8));
    let (d32, _) = bar_period(32, Bossak::from_spectral_radius(0.8));
    let rate = (d16 / d32).abs().log2();
    println!("rho_inf 0.8: errors {d16:e} {d32:e}, rate {rate}");
    assert!((1.7..2.3).contains(&rate), "{rate}");
}

/// A cantilever block (left edge fixed) in free vibration from a velocity
/// field; total energy `sum A_X W(F) + 1/2 v^T M v` at every step.
fn energy_history(m: &Mesh, v0: &[Point], dt: f64, steps: usize, scheme: Bossak) -> Vec<f64> {
    let left = nodes_where(&m.x, |p| p[0] == 0.0);
    let mut presc = Vec::new();
    for &node in &left {
        for comp in 0..2 {
            presc.push(Prescribed {
                node,
                comp,
                increment: 0.0,
            });
        }
    }
    let options = NewtonOptions {
        tol_abs: Some(0.0),
        ..tight()
    };
    let r = march(m, &presc, 1e-9, dt, scheme, v0, steps, options, true);
    r.steps
        .iter()
        .map(|s| s.energy + s.motion.as_ref().unwrap().kinetic_energy)
        .collect()
}

/// The undamped scheme (trapezoidal rule) conserves the energy of a
/// nonlinear free vibration to second order: the largest drift over the
/// same time falls as `dt^2` (fitted rate).
#[test]
fn undamped_scheme_conserves_energy_to_second_order() {
    let m = grid(8, 2, 40.0, 10.0, 0.0, 3);
    // Bending from a transverse velocity growing along the block: strains of
    // a few percent (nonlinear).
    let v0: Vec<Point> = m.x.iter().map(|p| [0.0, 4e4 * (p[0] / 40.0).powi(2)]).collect();
    let e0 = 0.5 * {
        // kinetic energy at the start (lumped mass as the solver computes it)
        let mut mass = vec![0.0; m.x.len()];
        for t in &m.tris {
            let [a, b, c] = t.map(|i| m.x[i as usize]);
            let area = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]));
            for &i in t {
                mass[i as usize] += 1e-9 * area / 3.0;
            }
        }
        mass.iter().zip(&v0).map(|(m, v)| m * v[1] * v[1]).sum::<f64>()
    };
    let duration = 4e-4;
    let mut drifts = Vec::new();
    let levels = [40usize, 80, 160, 320];
    for k in levels {
        let dt = duration / k as f64;
        let e = energy_history(&m, &v0, dt, k, Bossak::new(0.0));
        // At the same 40 times for every dt.
        let drift = (1..=40).map(|j| (e[j * k / 40 - 1] - e0).abs()).fold(0.0, f64::max) / e0;
        println!("{k} steps: largest energy drift {drift:e} of {e0:e}");
        drifts.push(drift);
    }
    // Least-squares slope of log(drift) against log(dt).
    let xs: Vec<f64> = levels.iter().map(|&k| -(k as f64).ln()).collect();
    let ys: Vec<f64> = drifts.iter().map(|d| d.ln()).collect();
    let (mx, my) = (xs.iter().sum::<f64>() / 4.0, ys.iter().sum::<f64>() / 4.0);
    let rate = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum::<f64>()
        / xs.iter().map(|x| (x - mx) * (x - mx)).sum::<f64>();
    println!("fitted rate {rate}");
    assert!(
        drifts[0] > 1e-6,
        "the test must be nonlinear enough to drift: {drifts:?}"
    );
    assert!((1.7..2.4).contains(&rate), "rate {rate} ({drifts:?})");
}

/// In the linear limit (strains ~1e-5) the trapezoidal rule keeps the energy
/// of any velocity field, even one of mostly unresolved (high) modes at a
/// large time step; `rho_inf = 0.5` removes those modes within a few steps.
#[test]
fn damped_scheme_dissipates_the_high_modes() {
    let m = grid(8, 4, 20.0, 10.0, 0.2, 11);
    let mut rng = Rng(5);
    // Random nodal velocities: energy spread over every mode, most of it in
    // modes with h omega >> 1 at this time step. Strains ~1e-5: linear, and
    // the energy (~1e-5) well above the round-off of W near F = I (~1e-11).
    let v0: Vec<Point> = m.x.iter().map(|_| [20.0 * rng.s(), 20.0 * rng.s()]).collect();
    let dt = 2e-5; // ~ 40x the shortest period's 1/(2 pi)
    let undamped = energy_history(&m, &v0, dt, 12, Bossak::new(0.0));
    let damped = energy_history(&m, &v0, dt, 12, Bossak::from_spectral_radius(0.5));
    let spread = undamped
        .iter()
        .map(|e| (e / undamped[0] - 1.0).abs())
        .fold(0.0, f64::max);
    println!("undamped: energy {:e} .. spread {spread:e}", undamped[0]);
    println!("damped: energy per step {damped:?}");
    assert!(spread < 1e-4, "{spread:e}");
    assert!(damped[11] < 0.2 * undamped[11], "{} vs {}", damped[11], undamped[11]);
    assert!(
        damped.windows(2).all(|w| w[1] <= w[0] * (1.0 + 1e-9)),
        "the damped energy never grows"
    );
}
