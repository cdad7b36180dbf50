//! Benchmark of the mechanical core: one Newton iteration (assembly,
//! factorisation, solve) and a whole load step, at about 1e3, 1e4, 1e5 nodes.
//!
//! `cargo bench --bench solve` runs every size in one process and prints our
//! side only. `scripts/bench_solve.sh` runs each size with `--write DIR`, then
//! the scikit-fem peer `scripts/bench_solve_peer.py` on the files written
//! here (same nodes, triangles, boundary conditions, material, tolerance), and
//! prints the table of ratios peer/ours and the check `max|u_ours - u_peer| /
//! max|u|`.
//!
//! Options: `--m M --runs K [--write DIR]` (one size; `M x M` nodes).
//!
//! Matrix export for other sparse Cholesky codes (`scripts/bench_cholmod.sh`):
//! `--m M --export-matrix PATH` writes the tangent at the converged state
//! (the matrix of the timed iterations) as its lower triangle in CSC,
//! little-endian: `n`, `nnz` (u64), the column pointers (`n + 1` i64), the
//! row indices (`nnz` i64, sorted in each column), the values (`nnz` f64).
//! `--factor-threads N` (default 1, as `pfem --factor-threads`): the
//! threads of the numeric factorisation and solve; `--threads N` those of
//! the element loops (and of the faer comparison line `threads`).
//!
//! `--factor-matrix PATH --runs K [--threads N] [--perm NAME=FILE]... [--settings A,B,...]`
//! reads such a file and times faer's numeric LL^T with each setting of its
//! symbolic parameters (AMD's dense-row threshold and aggressive absorption,
//! the supernode relaxation, simplicial against supernodal; `--perm` adds a
//! fill-reducing permutation read from `FILE`, `n` i64 with `perm[new] =
//! old`, e.g. the METIS ordering CHOLMOD chose), the settings interleaved
//! run by run (`--settings` keeps only the named ones: `default`, `relax-none`,
//! `relax-half`, `relax-x2`, `relax-x4`, `amd-no-aggressive`, `amd-dense-off`,
//! `simplicial`, `perm-NAME`, `perm-NAME+relax-x2`); it prints per setting the median numeric factorisation,
//! its calling thread's CPU time (`cpu`, meaningful for 1 thread), the symbolic time, faer's `len_val` and the residual `||K x - b|| / ||b||`
//! of `b = 1`.
//!
//! The problem: the unit square, `M x M` nodes `(i h, j h)`, `h = 1/(M-1)`,
//! node `j M + i`; each cell split along its `(i,j)-(i+1,j+1)` diagonal into
//! two counter-clockwise linear triangles. Plane strain neo-Hooke of
//! docs/method.md §4 (`mu = 925`, `lambda = 2160`). Bottom row `u_y = 0`,
//! node 0 `u_x = 0`, top row clamped in x and pulled by `u_y = 0.1` (10 %
//! stretch) in one step, from the stress-free state (`F_old = I`). Newton tolerance `1e-10` relative
//! (`NewtonOptions::default()`), sequential factorisation.
//!
//! Measured (wall clock, median of `K` runs):
//! * `step`: [`pfem::mechanics::newton::solve_step`] with a fresh cache (it builds the
//!   pattern and the symbolic factorisation, runs the predictor and the Newton
//!   iterations with their line-search residuals, and the final evaluation);
//! * one Newton iteration at the converged state, timed piece by piece with
//!   the same library pieces `solve_step` uses: `asm` = element loop
//!   ([`pfem::mechanics::element::evaluate`] + [`pfem::mechanics::element::stiffness`]) scattering K
//!   through [`pfem::mechanics::assembly::Pattern`] and the residual into the reduced
//!   right-hand side; `fact` = faer's numeric sparse Cholesky LL^T (AMD
//!   ordering, symbolic part reused as in `solve_step`); `solve` = the two
//!   triangular solves. `iter = asm + fact + solve`. The symbolic
//!   factorisation and the pattern build (done once per mesh) are reported
//!   apart as `sym` and `pattern`.

mod common;
use common::{export_lower_csc, median};
use std::io::Write;
use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::perm::PermRef;
use faer::reborrow::Reborrow;
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, CholeskySymbolicParams, SymmetricOrdering};
use faer::{Conj, MatMut, Par, Side};
use pfem::mechanics::assembly::{Pattern, NONE};
use pfem::mechanics::element::{self, RefGeometry};
use pfem::mechanics::linear_solver::{par_of, time_factorization, FillOrdering};
use pfem::mechanics::material::NeoHooke;
use pfem::mechanics::newton::{solve_step, NewtonOptions, Prescribed, Reuse, StepProblem};
use pfem::{Mat2, Point};
use rayon::prelude::*;

const MAT: NeoHooke = NeoHooke {
    mu: 925.0,
    lambda: 2160.0,
};
const STRETCH: f64 = 0.1;

/// Nodes and counter-clockwise triangles of the `m x m` block.
fn block(m: usize) -> (Vec<Point>, Vec<[u32; 3]>) {
    let h = 1.0 / (m - 1) as f64;
    let mut pts = Vec::with_capacity(m * m);
    for j in 0..m {
        for i in 0..m {
            pts.push([i as f64 * h, j as f64 * h]);
        }
    }
    let id = |i: usize, j: usize| (j * m + i) as u32;
    let mut tris = Vec::with_capacity(2 * (m - 1) * (m - 1));
    for j in 0..m - 1 {
        for i in 0..m - 1 {
            tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (pts, tris)
}

/// Bottom `u_y = 0`, node 0 `u_x = 0`, top `u_x = 0`, `u_y = 0.1 y_top`.
fn boundary(m: usize, pts: &[Point]) -> Vec<Prescribed> {
    let mut bc = vec![Prescribed {
        node: 0,
        comp: 0,
        increment: 0.0,
    }];
    for i in 0..m {
        bc.push(Prescribed {
            node: i as u32,
            comp: 1,
            increment: 0.0,
        });
    }
    for i in 0..m {
        let n = (m - 1) * m + i;
        bc.push(Prescribed {
            node: n as u32,
            comp: 0,
            increment: 0.0,
        });
        bc.push(Prescribed {
            node: n as u32,
            comp: 1,
            increment: STRETCH * pts[n][1],
        });
    }
    bc
}

fn write_f64_pairs(path: &str, v: &[Point]) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("create file"));
    for p in v {
        f.write_all(&p[0].to_le_bytes()).unwrap();
        f.write_all(&p[1].to_le_bytes()).unwrap();
    }
}

struct IterTimes {
    asm: f64,
    fact: f64,
    solve: f64,
}

/// One Newton iteration at state `x` with the library pieces; returns the
/// times and `||du||` (a checksum).
#[allow(clippy::too_many_arguments)]
fn iteration(
    tris: &[[u32; 3]],
    geoms: &[RefGeometry],
    eq: &[u32],
    pat: &Pattern,
    sym: &faer::sparse::linalg::cholesky::SymbolicCholesky<usize>,
    l_values: &mut [f64],
    mem: &mut MemBuffer,
    x: &[Point],
    kvals: &mut [f64],
    rhs: &mut [f64],
    threads: usize,
    factor_threads: usize,
) -> (IterTimes, f64) {
    let f_old = Mat2::identity();
    let par = par_of(factor_threads);
    let t0 = Instant::now();
    kvals.iter_mut().for_each(|v| *v = 0.0);
    rhs.iter_mut().for_each(|v| *v = 0.0);
    // As pfem's Newton loop: chunks of 8,192 elements computed in parallel,
    // added in element order.
    let element_of = |t: usize| {
        let tri = tris[t];
        let xe = [x[tri[0] as usize], x[tri[1] as usize], x[tri[2] as usize]];
        let st = element::evaluate(t, &geoms[t], xe, &f_old, &MAT).expect("admissible state");
        let ke = element::stiffness(&st);
        (st.f_int, ke)
    };
    let mut chunk = Vec::new();
    for lo in (0..tris.len()).step_by(8192) {
        let hi = (lo + 8192).min(tris.len());
        if threads > 1 {
            (lo..hi).into_par_iter().map(element_of).collect_into_vec(&mut chunk);
        } else {
            chunk.clear();
            chunk.extend((lo..hi).map(element_of));
        }
        for (t, (f_int, ke)) in (lo..hi).zip(chunk.drain(..)) {
            let tri = &tris[t];
            for a in 0..6 {
                let e = eq[2 * tri[a / 2] as usize + a % 2];
                if e != NONE {
                    rhs[e as usize] -= f_int[a];
                }
            }
            pat.add_element(kvals, t, &ke);
        }
    }
    let t1 = Instant::now();
    let a = pat.matrix(kvals);
    let llt = sym
        .factorize_numeric_llt::<f64>(
            l_values,
            a,
            Side::Lower,
            Default::default(),
            par,
            MemStack::new(mem),
            Default::default(),
        )
        .expect("tangent is positive definite here");
    let t2 = Instant::now();
    let n = rhs.len();
    llt.solve_in_place_with_conj(
        Conj::No,
        MatMut::from_column_major_slice_mut(rhs, n, 1),
        par,
        MemStack::new(mem),
    );
    let t3 = Instant::now();
    let norm = rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(norm.is_finite());
    (
        IterTimes {
            asm: (t1 - t0).as_secs_f64(),
            fact: (t2 - t1).as_secs_f64(),
            solve: (t3 - t2).as_secs_f64(),
        },
        norm,
    )
}

struct Opts {
    runs: usize,
    threads: usize,
    /// Threads of the numeric factorisation and solve (`--factor-threads`,
    /// default 1 as `pfem --factor-threads`).
    factor_threads: usize,
    ordering: FillOrdering,
    orderings: bool,
    export: Option<String>,
}

fn read_le_u64s(b: &[u8]) -> impl Iterator<Item = u64> + '_ {
    b.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap()))
}

/// The matrix written by `export_lower_csc`, as faer's lower triangle.
fn import_lower_csc(path: &str) -> faer::sparse::SparseColMat<usize, f64> {
    let b = std::fs::read(path).expect("read matrix file");
    let mut w = read_le_u64s(&b);
    let n = w.next().unwrap() as usize;
    let nnz = w.next().unwrap() as usize;
    let col_ptr: Vec<usize> = w.by_ref().take(n + 1).map(|v| v as usize).collect();
    let rows: Vec<usize> = w.by_ref().take(nnz).map(|v| v as usize).collect();
    let vals: Vec<f64> = w.take(nnz).map(f64::from_bits).collect();
    assert_eq!(vals.len(), nnz, "{path}: truncated");
    let sym = faer::sparse::SymbolicSparseColMat::new_checked(n, n, col_ptr, None, rows);
    faer::sparse::SparseColMat::new(sym, vals)
}

/// `||K x - b|| / ||b||` with `K` given by its lower triangle `a`.
fn residual_lower(a: faer::sparse::SparseColMatRef<'_, usize, f64>, x: &[f64], b: &[f64]) -> f64 {
    let mut r: Vec<f64> = b.iter().map(|v| -v).collect();
    for j in 0..a.ncols() {
        for (i, &v) in a.row_idx_of_col(j).zip(a.val_of_col(j)) {
            r[i] += v * x[j];
            if i != j {
                r[j] += v * x[i];
            }
        }
    }
    let nrm = |v: &[f64]| v.iter().map(|t| t * t).sum::<f64>().sqrt();
    nrm(&r) / nrm(b)
}

/// CPU time of the calling thread in seconds (`/proc/thread-self/schedstat`,
/// nanoseconds on the CPU; NaN where unavailable). For a 1-thread
/// factorisation its difference is the time the machine's load did not take.
fn thread_cpu() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|t| t.parse::<f64>().ok()))
        .map_or(f64::NAN, |ns| 1e-9 * ns)
}

/// `--factor-matrix`: faer's symbolic parameters on one exported matrix
/// (module doc). The settings run interleaved: run `r` of every setting
/// before run `r + 1` of any, after one warm-up factorisation each.
fn factor_file(path: &str, runs: usize, threads: usize, perms: &[(String, String)], only: Option<&str>) {
    use faer::sparse::linalg::amd;
    use faer::sparse::linalg::cholesky::SymbolicCholeskyRaw;
    use faer::sparse::linalg::{SupernodalThreshold, SymbolicSupernodalParams};
    let a = import_lower_csc(path);
    let n = a.nrows();
    let par = par_of(threads);
    let perms: Vec<(String, Vec<usize>, Vec<usize>)> = perms
        .iter()
        .map(|(name, file)| {
            let b = std::fs::read(file).expect("read permutation file");
            let fwd: Vec<usize> = read_le_u64s(&b).map(|v| v as usize).collect();
            assert_eq!(fwd.len(), n, "{file}: not a permutation of {n}");
            let mut inv = vec![usize::MAX; n];
            for (new, &old) in fwd.iter().enumerate() {
                inv[old] = new;
            }
            assert!(inv.iter().all(|&v| v < n), "{file}: not a permutation");
            (name.clone(), fwd, inv)
        })
        .collect();
    // faer's default relaxation is [(4, 1.0), (16, 0.8), (48, 0.1), (MAX, 0.05)].
    const RELAX_X2: &[(usize, f64)] = &[(8, 1.0), (32, 0.8), (96, 0.2), (usize::MAX, 0.1)];
    const RELAX_X4: &[(usize, f64)] = &[(16, 1.0), (64, 0.8), (192, 0.4), (usize::MAX, 0.2)];
    const RELAX_HALF: &[(usize, f64)] = &[(4, 1.0), (16, 0.4), (48, 0.05), (usize::MAX, 0.02)];
    let base = CholeskySymbolicParams::default();
    let with_relax = |r: Option<&'static [(usize, f64)]>| CholeskySymbolicParams {
        supernodal_params: SymbolicSupernodalParams { relax: r },
        ..Default::default()
    };
    let mut settings: Vec<(String, SymmetricOrdering<'_, usize>, CholeskySymbolicParams<'_>)> = vec![
        ("default".into(), SymmetricOrdering::Amd, base),
        ("relax-none".into(), SymmetricOrdering::Amd, with_relax(None)),
        (
            "relax-half".into(),
            SymmetricOrdering::Amd,
            with_relax(Some(RELAX_HALF)),
        ),
        ("relax-x2".into(), SymmetricOrdering::Amd, with_relax(Some(RELAX_X2))),
        ("relax-x4".into(), SymmetricOrdering::Amd, with_relax(Some(RELAX_X4))),
        (
            "amd-no-aggressive".into(),
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                amd_params: amd::Control {
                    aggressive: false,
                    ..Default::default()
                },
                ..Default::default()
            },
        ),
        (
            "amd-dense-off".into(),
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                amd_params: amd::Control {
                    dense: f64::INFINITY,
                    ..Default::default()
                },
                ..Default::default()
            },
        ),
        (
            "simplicial".into(),
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SIMPLICIAL,
                ..Default::default()
            },
        ),
    ];
    for (name, fwd, inv) in &perms {
        for (tag, r) in [
            ("", Some(SymbolicSupernodalParams::default().relax.unwrap())),
            ("+relax-x2", Some(RELAX_X2)),
        ] {
            settings.push((
                format!("perm-{name}{tag}"),
                SymmetricOrdering::Custom(PermRef::new_checked(fwd, inv, n)),
                with_relax(r),
            ));
        }
    }
    if let Some(only) = only {
        let keep: Vec<&str> = only.split(',').collect();
        settings.retain(|(name, _, _)| keep.contains(&name.as_str()));
        assert!(!settings.is_empty(), "--settings {only}: no such setting");
    }
    struct Case {
        name: String,
        sym: faer::sparse::linalg::cholesky::SymbolicCholesky<usize>,
        t_sym: f64,
        mem: MemBuffer,
        l_values: Vec<f64>,
        times: Vec<f64>,
        cpu: Vec<f64>,
    }
    let mut cases: Vec<Case> = settings
        .into_iter()
        .map(|(name, ord, params)| {
            let t0 = Instant::now();
            let sym = factorize_symbolic_cholesky(a.symbolic(), Side::Lower, ord, params).expect("symbolic Cholesky");
            let t_sym = t0.elapsed().as_secs_f64();
            let mem = MemBuffer::new(StackReq::any_of(&[
                sym.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
                sym.solve_in_place_scratch::<f64>(1, par),
            ]));
            let l_values = vec![0.0; sym.len_val()];
            Case {
                name,
                sym,
                t_sym,
                mem,
                l_values,
                times: Vec::new(),
                cpu: Vec::new(),
            }
        })
        .collect();
    let b = vec![1.0; n];
    let mut resid = vec![f64::NAN; cases.len()];
    for r in 0..=runs {
        for (k, c) in cases.iter_mut().enumerate() {
            let c0 = thread_cpu();
            let t0 = Instant::now();
            let llt = c
                .sym
                .factorize_numeric_llt::<f64>(
                    &mut c.l_values,
                    a.as_ref(),
                    Side::Lower,
                    Default::default(),
                    par,
                    MemStack::new(&mut c.mem),
                    Default::default(),
                )
                .expect("positive definite");
            let t = t0.elapsed().as_secs_f64();
            let cpu = thread_cpu() - c0;
            if r == 0 {
                // Warm-up (first touch of the factor's pages); checked once.
                let mut x = b.clone();
                llt.solve_in_place_with_conj(
                    Conj::No,
                    MatMut::from_column_major_slice_mut(&mut x, n, 1),
                    par,
                    MemStack::new(&mut c.mem),
                );
                resid[k] = residual_lower(a.as_ref(), &x, &b);
            } else {
                c.times.push(t);
                c.cpu.push(cpu);
            }
        }
    }
    for (c, res) in cases.iter().zip(&resid) {
        let (kind, count) = match c.sym.raw() {
            SymbolicCholeskyRaw::Supernodal(s) => ("supernodal", s.n_supernodes()),
            SymbolicCholeskyRaw::Simplicial(_) => ("simplicial", 0),
        };
        println!(
            "faer setting={} threads={} n={} nnzA_lower={} runs={} fact={:.6} fact_min={:.6} cpu={:.6} sym={:.6} len_val={} kind={} supernodes={} resid={:.3e}",
            c.name,
            threads,
            n,
            a.compute_nnz(),
            runs,
            median(c.times.clone()),
            c.times.iter().cloned().fold(f64::INFINITY, f64::min),
            median(c.cpu.clone()),
            c.t_sym,
            c.sym.len_val(),
            kind,
            count,
            res
        );
    }
}

fn case(m: usize, o: &Opts, write: Option<&str>) {
    let (runs, threads) = (o.runs, o.threads);
    let (pts, tris) = block(m);
    let bc = boundary(m, &pts);
    let f_old = vec![Mat2::identity(); tris.len()];
    let problem = StepProblem {
        previous: None,
        previous2: None,
        dynamics: None,
        pieces: None,
        xi: &pts,
        triangles: &tris,
        f_old: &f_old,
        material: MAT.into(),
        history: None,
        element: Default::default(),
        prescribed: &bc,
        body_force: [0.0, 0.0],
        options: NewtonOptions {
            threads,
            factor_threads: o.factor_threads,
            ..NewtonOptions::default()
        },
        contact: None,
    };
    // Whole step, fresh cache each run.
    let mut steps = Vec::new();
    let mut sol = None;
    for _ in 0..runs {
        let t0 = Instant::now();
        let mut reuse = Reuse::with_ordering(o.ordering);
        let s = solve_step(&problem, &mut reuse).expect("step converges");
        steps.push(t0.elapsed().as_secs_f64());
        sol = Some(s);
    }
    let sol = sol.unwrap();
    if std::env::var("BENCH_VERBOSE").is_ok_and(|v| !v.is_empty() && v != "0") {
        for l in &sol.log {
            eprintln!(
                "ours iteration {}: ||R_free|| {:.3e} step length {} ({:?})",
                l.iteration, l.residual_norm, l.step_length, l.factorization
            );
        }
    }
    let its = sol.timings.solves;
    let tm = sol.timings;
    if let Some(dir) = write {
        std::fs::create_dir_all(dir).expect("create output dir");
        write_f64_pairs(&format!("{dir}/points.f64"), &pts);
        let mut f = std::io::BufWriter::new(std::fs::File::create(format!("{dir}/triangles.u32")).unwrap());
        for t in &tris {
            for a in t {
                f.write_all(&a.to_le_bytes()).unwrap();
            }
        }
        write_f64_pairs(&format!("{dir}/u_ours.f64"), &sol.u);
        let reaction: f64 = ((m - 1) * m..m * m).map(|i| sol.reactions[i][1]).sum();
        std::fs::write(format!("{dir}/reaction.f64"), reaction.to_le_bytes()).unwrap();
    }
    // One iteration, piece by piece, at the converged state.
    let n = pts.len();
    let mut presc = vec![false; 2 * n];
    for p in &bc {
        presc[2 * p.node as usize + p.comp as usize] = true;
    }
    let mut eq = vec![NONE; 2 * n];
    let mut n_eq = 0usize;
    for d in 0..2 * n {
        if !presc[d] {
            eq[d] = n_eq as u32;
            n_eq += 1;
        }
    }
    assert_eq!(n_eq, sol.n_equations);
    let geoms: Vec<RefGeometry> = tris
        .iter()
        .enumerate()
        .map(|(t, tri)| {
            RefGeometry::new(t, [pts[tri[0] as usize], pts[tri[1] as usize], pts[tri[2] as usize]]).unwrap()
        })
        .collect();
    let t0 = Instant::now();
    let pat = Pattern::new(&tris, &eq, n_eq);
    let t_pattern = t0.elapsed().as_secs_f64();
    let par = par_of(o.factor_threads);
    let t0 = Instant::now();
    let fwd = o.ordering.permutation(&tris, &eq, n_eq);
    let inv = fwd.as_ref().map(|f| {
        let mut v = vec![0usize; f.len()];
        for (new, &old) in f.iter().enumerate() {
            v[old] = new;
        }
        v
    });
    let ord = match (&fwd, &inv) {
        (Some(f), Some(i)) => SymmetricOrdering::Custom(PermRef::new_checked(f, i, n_eq)),
        _ => SymmetricOrdering::Amd,
    };
    let sym = factorize_symbolic_cholesky(pat.symbolic().rb(), Side::Lower, ord, CholeskySymbolicParams::default())
        .expect("symbolic Cholesky");
    let t_sym = t0.elapsed().as_secs_f64();
    let req = StackReq::any_of(&[
        sym.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
        sym.solve_in_place_scratch::<f64>(1, par),
    ]);
    let mut mem = MemBuffer::new(req);
    let mut l_values = vec![0.0; sym.len_val()];
    let x: Vec<Point> = pts
        .iter()
        .zip(&sol.u)
        .map(|(p, u)| [p[0] + u[0], p[1] + u[1]])
        .collect();
    let mut kvals = vec![0.0; pat.nnz()];
    let mut rhs = vec![0.0; n_eq];
    let mut its_t = Vec::new();
    let mut checksum = 0.0;
    for _ in 0..runs.max(3) {
        let (t, c) = iteration(
            &tris,
            &geoms,
            &eq,
            &pat,
            &sym,
            &mut l_values,
            &mut mem,
            &x,
            &mut kvals,
            &mut rhs,
            threads,
            o.factor_threads,
        );
        its_t.push(t);
        checksum = c;
    }
    let asm = median(its_t.iter().map(|t| t.asm).collect());
    let fact = median(its_t.iter().map(|t| t.fact).collect());
    let solve = median(its_t.iter().map(|t| t.solve).collect());
    let iter = median(its_t.iter().map(|t| t.asm + t.fact + t.solve).collect());
    if let Some(path) = &o.export {
        // kvals holds the tangent of the last timed iteration: the converged state's.
        export_lower_csc(path, pat.matrix(&kvals));
    }
    let umax = sol.u.iter().flat_map(|u| u.iter()).fold(0.0f64, |a, v| a.max(v.abs()));
    // Reaction of the pulled top row (y component).
    let reaction: f64 = ((m - 1) * m..m * m).map(|i| sol.reactions[i][1]).sum();
    if o.orderings {
        // Fill and one numeric factorisation per ordering, of this matrix.
        for ord in [
            FillOrdering::Amd,
            FillOrdering::NodeAmd,
            FillOrdering::NestedDissection,
            FillOrdering::Metis,
        ] {
            let mut t = Vec::new();
            let mut last = None;
            for _ in 0..runs.max(3) {
                let ft = time_factorization(&tris, &eq, &pat, &kvals, ord, threads).expect("factorisation");
                t.push(ft.numeric);
                last = Some(ft);
            }
            let ft = last.unwrap();
            println!(
                "ordering nodes={} eqs={} threads={} ordering={} fact={:.6} sym={:.6} nnzA={} nnzL={} stored={} flops={:.4e}",
                n,
                n_eq,
                threads,
                ord.as_str(),
                median(t),
                ft.symbolic,
                ft.nnz_a,
                ft.nnz_l,
                ft.stored,
                ft.flops
            );
        }
    }
    if threads > 1 {
        // faer's parallel factorisation against the sequential one: the
        // solution of K x = 1 (K the tangent at the converged state).
        let solve_with = |par: Par| {
            let mut mem = MemBuffer::new(StackReq::any_of(&[
                sym.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
                sym.solve_in_place_scratch::<f64>(1, par),
            ]));
            let mut lv = vec![0.0; sym.len_val()];
            let llt = sym
                .factorize_numeric_llt::<f64>(
                    &mut lv,
                    pat.matrix(&kvals),
                    Side::Lower,
                    Default::default(),
                    par,
                    MemStack::new(&mut mem),
                    Default::default(),
                )
                .expect("positive definite");
            let mut x = vec![1.0; n_eq];
            llt.solve_in_place_with_conj(
                Conj::No,
                MatMut::from_column_major_slice_mut(&mut x, n_eq, 1),
                par,
                MemStack::new(&mut mem),
            );
            x
        };
        let seq = solve_with(Par::Seq);
        let p1 = solve_with(par);
        let p2 = solve_with(par);
        let xmax = seq.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let diff = seq.iter().zip(&p1).fold(0.0f64, |a, (s, p)| a.max((s - p).abs())) / xmax;
        // Where the dense work is: what faer's parallel kernels can split.
        let sp = time_factorization(&tris, &eq, &pat, &kvals, FillOrdering::Amd, 1)
            .expect("factorisation")
            .supernodes;
        let prof = sp.map_or(String::from("simplicial"), |p| {
            format!(
                "supernodes={} largest={} median_cols={} p99_cols={} updates={} parallel_updates={} update_flops={:.3e} \
                 parallel_update_flops={:.3e} diagonal_flops={:.3e}",
                p.count,
                p.largest,
                p.median_cols,
                p.p99_cols,
                p.updates,
                p.parallel_updates,
                p.update_flops,
                p.parallel_update_flops,
                p.diagonal_flops
            )
        });
        println!(
            "threads nodes={} threads={} par_vs_seq={:.3e} par_repeat_identical={} {prof}",
            n,
            threads,
            diff,
            p1 == p2
        );
    }
    println!(
        "ours nodes={} eqs={} tris={} runs={} threads={} factor_threads={} ordering={} iter={:.6} asm={:.6} fact={:.6} solve={:.6} \
         sym={:.6} pattern={:.6} step={:.6} its={} step_asm={:.6} step_res={:.6} step_sym={:.6} step_fs={:.6} \
         nnzL={} umax={:.6e} du={:.3e} reaction={:.17e}",
        n,
        n_eq,
        tris.len(),
        runs,
        threads,
        o.factor_threads,
        o.ordering.as_str(),
        iter,
        asm,
        fact,
        solve,
        t_sym,
        t_pattern,
        median(steps),
        its,
        tm.assembly,
        tm.residual,
        tm.symbolic,
        tm.factor_solve,
        sym.len_val(),
        umax,
        checksum,
        reaction
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let ordering = match get("--ordering").as_deref() {
        None | Some("amd") => FillOrdering::Amd,
        Some("nd") => FillOrdering::NestedDissection,
        Some("node-amd") => FillOrdering::NodeAmd,
        Some("metis") => FillOrdering::Metis,
        Some(o) => panic!("--ordering {o}: expected amd, node-amd, nd or metis"),
    };
    let threads: usize = get("--threads").map_or(1, |s| s.parse().expect("--threads N"));
    let factor_threads: usize = get("--factor-threads").map_or(1, |s| s.parse().expect("--factor-threads N"));
    let orderings = args.iter().any(|a| a == "--orderings");
    if let Some(path) = get("--factor-matrix") {
        let runs: usize = get("--runs").map_or(5, |s| s.parse().expect("--runs K"));
        let perms: Vec<(String, String)> = args
            .windows(2)
            .filter(|w| w[0] == "--perm")
            .map(|w| {
                let (name, file) = w[1].split_once('=').expect("--perm NAME=FILE");
                (name.to_string(), file.to_string())
            })
            .collect();
        factor_file(&path, runs, threads, &perms, get("--settings").as_deref());
        return;
    }
    if let Some(m) = get("--m") {
        let m: usize = m.parse().expect("--m M");
        assert!(m >= 2, "--m must be at least 2");
        let runs: usize = get("--runs").map_or(3, |s| s.parse().expect("--runs K"));
        let o = Opts {
            runs,
            threads,
            factor_threads,
            ordering,
            orderings,
            export: get("--export-matrix"),
        };
        case(m, &o, get("--write").as_deref());
        return;
    }
    println!(
        "# one Newton iteration and a whole step (median of runs), ours only; see scripts/bench_solve.sh for the peer"
    );
    for (m, runs) in [(32usize, 5usize), (100, 5), (316, 3)] {
        let o = Opts {
            runs,
            threads,
            factor_threads,
            ordering,
            orderings,
            export: None,
        };
        case(m, &o, None);
    }
}
