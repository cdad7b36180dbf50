//! faer's parallel sparse Cholesky (`--threads N`, `Par::rayon(N)`) against
//! the sequential one (`Par::Seq`): not bit-identical (its dense kernels on
//! the large supernodes split the sums across threads), so these tests bound
//! the difference (docs/benchmarks-solve.md "Threads in the factorisation").
//!
//! Oracles: for an SPD `K` both solutions of `K x = b` are backward stable,
//! `||K x - b|| <= c eps ||K|| ||x||`, so they differ by at most
//! `||K^-1|| (||r_1|| + ||r_2||)`; a Newton step ends anywhere in its
//! tolerance ball, so two runs differ by at most `||K^-1|| (||R_1|| + ||R_2||)`
//! with the final residuals. `||K^-1|| = 1 / lambda_min(K)` and `||K||` come
//! from inverse and power iteration on the same matrix. One thread count run
//! twice gives the same bits.
//!
//! Size: `PFEM_THREADS_N` cells per side (default 180: about 65,000
//! equations, where the top supernodes are large enough for faer's parallel
//! kernels to split the work: measured, 2, 3 and 4 threads each give other
//! bits than 1; at 1e4 nodes the results are the same bits,
//! docs/benchmarks-solve.md). About 20 s on an idle machine.

use crate::support::{grid, nodes_where, problem, MAT};
use pfem::mechanics::assembly::{spmv, Pattern, NONE};
use pfem::mechanics::element::{self, RefGeometry};
use pfem::mechanics::linear_solver::solve_once;
use pfem::mechanics::newton::{solve_step, NewtonOptions, Prescribed, Reuse};
use pfem::testing::Rng;
use pfem::{Mat2, Point};

fn cells() -> usize {
    std::env::var("PFEM_THREADS_N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(180)
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

fn diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

/// `||K x - b||`.
fn residual(p: &Pattern, k: &[f64], x: &[f64], b: &[f64]) -> f64 {
    let mut y = vec![0.0; x.len()];
    spmv(p, k, x, &mut y);
    diff(&y, b)
}

/// `(lambda_min, lambda_max)` of the SPD `K`: 30 inverse iterations (each a
/// sequential solve) and 60 power iterations from seeded starts; both are
/// Rayleigh quotients, so `lambda_min` is an upper bound of the true one
/// (and `1 / lambda_min` a lower bound of `||K^-1||`): the bounds below use
/// it with a factor 2.
fn extreme_eigenvalues(p: &Pattern, k: &[f64]) -> (f64, f64) {
    let n = p.n_eq();
    let mut rng = Rng(11);
    let mut v: Vec<f64> = (0..n).map(|_| rng.s()).collect();
    let mut kv = vec![0.0; n];
    for _ in 0..60 {
        let s = norm(&v);
        v.iter_mut().for_each(|a| *a /= s);
        spmv(p, k, &v, &mut kv);
        std::mem::swap(&mut v, &mut kv);
    }
    let lmax = norm(&v) / norm(&kv);
    let mut w: Vec<f64> = (0..n).map(|_| rng.s()).collect();
    let mut lmin = f64::NAN;
    for _ in 0..30 {
        let s = norm(&w);
        w.iter_mut().for_each(|a| *a /= s);
        let mut z = w.clone();
        solve_once(p, k, &mut z, 1).unwrap();
        // Rayleigh quotient of K^-1 at w: w.z.
        let rq: f64 = w.iter().zip(&z).map(|(a, b)| a * b).sum();
        lmin = 1.0 / rq;
        w = z;
    }
    (lmin, lmax)
}

/// The plate `[0, 1]^2` of `n x n` perturbed cells, bottom held, top pulled
/// up by `stretch` (and held in x).
fn plate(n: usize, stretch: f64) -> (crate::support::Mesh, Vec<Prescribed>) {
    let m = grid(n, n, 1.0, 1.0, 0.2, 5);
    let mut presc = Vec::new();
    for q in nodes_where(&m.x, |p| p[1] == 0.0) {
        presc.push(Prescribed {
            node: q,
            comp: 1,
            increment: 0.0,
        });
    }
    presc.push(Prescribed {
        node: 0,
        comp: 0,
        increment: 0.0,
    });
    for q in nodes_where(&m.x, |p| p[1] == 1.0) {
        presc.push(Prescribed {
            node: q,
            comp: 0,
            increment: 0.0,
        });
        presc.push(Prescribed {
            node: q,
            comp: 1,
            increment: stretch,
        });
    }
    (m, presc)
}

/// The tangent of the plate at `x` (stretched positions), `F_old = I`.
fn tangent(m: &crate::support::Mesh, presc: &[Prescribed], x: &[Point]) -> (Pattern, Vec<f64>) {
    let mut eq = vec![0u32; 2 * m.x.len()];
    for p in presc {
        eq[2 * p.node as usize + p.comp as usize] = NONE;
    }
    let mut n_eq = 0u32;
    for e in eq.iter_mut() {
        if *e != NONE {
            *e = n_eq;
            n_eq += 1;
        }
    }
    let pat = Pattern::new(&m.tris, &eq, n_eq as usize);
    let mut k = vec![0.0; pat.nnz()];
    for (t, tri) in m.tris.iter().enumerate() {
        let xi = [m.x[tri[0] as usize], m.x[tri[1] as usize], m.x[tri[2] as usize]];
        let g = RefGeometry::new(t, xi).unwrap();
        let xe = [x[tri[0] as usize], x[tri[1] as usize], x[tri[2] as usize]];
        let st = element::evaluate(t, &g, xe, &Mat2::identity(), &MAT).unwrap();
        pat.add_element(&mut k, t, &element::stiffness(&st));
    }
    (pat, k)
}

/// `K x = b` (the tangent of a 20 % stretch, `x` seeded) on 1, 2, 3 and 4
/// threads: each within the backward-error bound of the sequential one, and
/// one thread count twice the same bits.
#[test]
fn parallel_factorisation_is_within_the_round_off_bound() {
    let n = cells();
    let (m, presc) = plate(n, 0.2);
    let x: Vec<Point> = m.x.iter().map(|p| [p[0], 1.2 * p[1]]).collect();
    let (pat, k) = tangent(&m, &presc, &x);
    let neq = pat.n_eq();
    let mut rng = Rng(3);
    let x_true: Vec<f64> = (0..neq).map(|_| rng.s()).collect();
    let mut b = vec![0.0; neq];
    spmv(&pat, &k, &x_true, &mut b);
    let solve = |threads: usize| {
        let mut x = b.clone();
        solve_once(&pat, &k, &mut x, threads).unwrap();
        x
    };
    let x1 = solve(1);
    let (lmin, lmax) = extreme_eigenvalues(&pat, &k);
    let eps = f64::EPSILON;
    let r1 = residual(&pat, &k, &x1, &b);
    println!(
        "{neq} equations, lambda {lmin:.3e} .. {lmax:.3e} (condition {:.2e}); 1 thread: ||r|| / (||K|| ||x||) = {:.2e}",
        lmax / lmin,
        r1 / (lmax * norm(&x1))
    );
    let mut differ = Vec::new();
    for threads in [2, 3, 4] {
        let xt = solve(threads);
        let again = solve(threads);
        assert!(
            xt.iter().zip(&again).all(|(a, b)| a.to_bits() == b.to_bits()),
            "{threads} threads twice: not the same bits"
        );
        let rt = residual(&pat, &k, &xt, &b);
        let d = diff(&xt, &x1);
        let bound = 2.0 / lmin * (r1 + rt);
        println!(
            "{threads} threads: ||x - x_seq|| / ||x_seq|| = {:.2e}, bound ||K^-1|| (||r_1|| + ||r_t||) / ||x_seq|| = {:.2e}, backward error {:.2e}, same bits as 1 thread: {}",
            d / norm(&x1),
            bound / norm(&x1),
            rt / (lmax * norm(&xt)),
            d == 0.0
        );
        // Backward stable like the sequential solve: the residual is round-off.
        assert!(
            rt <= 100.0 * eps * lmax * norm(&xt),
            "{threads} threads: residual {rt:e}"
        );
        assert!(d <= bound, "{threads} threads: {d:e} > {bound:e}");
        if d != 0.0 {
            differ.push(threads);
        }
    }
    println!("thread counts whose bits differ from 1 thread's: {differ:?}");
}

/// A load step (the plate pulled by 10 %) with the factorisation on 1 and on
/// 2 threads: the same iterations, and the displacements within
/// `||K^-1|| (||R_1|| + ||R_2||)` of each other (the final residuals, `K` the
/// converged tangent).
#[test]
fn a_load_step_on_two_factorisation_threads_stays_in_the_tolerance_ball() {
    let n = cells();
    let (m, presc) = plate(n, 0.1);
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let run = |threads: usize| {
        let mut reuse = Reuse::default();
        reuse.keep_matrix(true);
        let opts = NewtonOptions {
            factor_threads: threads,
            ..NewtonOptions::default()
        };
        let sol = solve_step(&problem(&m.x, &m.tris, &f_old, &presc, opts), &mut reuse).unwrap();
        (sol, reuse)
    };
    let (s1, reuse) = run(1);
    let (s2, _) = run(2);
    assert_eq!(s1.log.len(), s2.log.len(), "Newton iterations");
    let (pat, k) = reuse.last_matrix().expect("kept");
    let (lmin, _) = extreme_eigenvalues(pat, k);
    let (r1, r2) = (
        s1.log.last().unwrap().residual_norm,
        s2.log.last().unwrap().residual_norm,
    );
    let du: Vec<f64> =
        s1.u.iter()
            .zip(&s2.u)
            .flat_map(|(a, b)| [a[0] - b[0], a[1] - b[1]])
            .collect();
    let umax = s1.u.iter().flat_map(|u| u.iter()).fold(0.0f64, |a, v| a.max(v.abs()));
    let d = norm(&du);
    let bound = 2.0 / lmin * (r1 + r2);
    println!(
        "{} equations, {} iterations, final residuals {r1:.2e} / {r2:.2e}: ||u_2 - u_1|| = {d:.2e} (max |u| {umax:.2e}), bound {bound:.2e}",
        s1.n_equations,
        s1.log.len()
    );
    assert!(d <= bound, "{d:e} > {bound:e}");
}
