//! Size/timing probe on a finite-strain patch test (correctness asserted,
//! timings printed). Default size is small for the test suite; set
//! `PFEM_PERF_N=316` (cells per side, ~1e5 nodes) and run with
//! `cargo test --release --test mechanics perf:: -- --nocapture` to measure.

use crate::support::*;
use pfem::mechanics::newton::{solve_step, NewtonOptions, Prescribed, Reuse};
use pfem::Mat2;

#[test]
fn large_patch_test_timing() {
    let n: usize = std::env::var("PFEM_PERF_N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(40);
    let m = grid(n, n, 1.0, 1.0, 0.2, 77); // 0.2: no inverted triangle possible
    let a = Mat2::new(1.2, 0.15, -0.05, 0.95);
    let mut presc = Vec::new();
    for q in nodes_where(&m.x, |p| p[0] == 0.0 || p[1] == 0.0 || p[0] == 1.0 || p[1] == 1.0) {
        let p = m.x[q as usize];
        let v = a * nalgebra::Vector2::new(p[0], p[1]);
        presc.push(Prescribed {
            node: q,
            comp: 0,
            increment: v[0] - p[0],
        });
        presc.push(Prescribed {
            node: q,
            comp: 1,
            increment: v[1] - p[1],
        });
    }
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let mut reuse = Reuse::default();
    let threads: usize = std::env::var("PFEM_PERF_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let opts = NewtonOptions {
        threads,
        factor_threads: threads,
        ..NewtonOptions::default()
    };
    let t0 = std::time::Instant::now();
    let sol = solve_step(&problem(&m.x, &m.tris, &f_old, &presc, opts), &mut reuse).unwrap();
    let total = t0.elapsed().as_secs_f64();
    for (i, p) in m.x.iter().enumerate() {
        let v = a * nalgebra::Vector2::new(p[0], p[1]);
        assert!((p[0] + sol.u[i][0] - v[0]).abs() < 1e-8 && (p[1] + sol.u[i][1] - v[1]).abs() < 1e-8);
    }
    let tm = sol.timings;
    let assemblies = sol.log.len() as f64; // one tangent assembly per logged iteration
    println!(
        "nodes {}, triangles {}, equations {}, Newton iterations {}, step total {:.3} s",
        m.x.len(),
        m.tris.len(),
        sol.n_equations,
        sol.log.len(),
        total
    );
    println!(
        "per iteration: assembly {:.4} s, factorisation+solve {:.4} s; symbolic (once) {:.4} s; residual evaluations total {:.4} s",
        tm.assembly / assemblies,
        tm.factor_solve / tm.solves as f64,
        tm.symbolic,
        tm.residual
    );
    // Second step on the same mesh with the cache: no new symbolic work.
    let x1 = add(&m.x, &sol.u);
    let zero: Vec<Prescribed> = presc.iter().map(|p| Prescribed { increment: 0.0, ..*p }).collect();
    let sol2 = solve_step(&problem(&x1, &m.tris, &sol.gauss_f, &zero, opts), &mut reuse).unwrap();
    let checksum: f64 = sol.u.iter().map(|u| u[0] * 1.3 + u[1]).sum();
    println!(
        "threads {threads}, checksum of u: {checksum:e} (bits {:x})",
        checksum.to_bits()
    );
    assert_eq!(sol2.timings.symbolic, 0.0);
    assert_eq!(reuse.stats.symbolic_cholesky, 1);
    println!(
        "cached second step: {} iterations, symbolic {:.4} s",
        sol2.log.len(),
        sol2.timings.symbolic
    );
}
