//! The linear solver of the Newton iteration ([`crate::mechanics::newton`]):
//! sparse Cholesky (faer, symbolic factorisation once per pattern, reused
//! across iterations, sub-increments and — through [`Reuse`] — steps); when
//! it fails (not positive definite) LDL^T, and when that fails or its
//! solution is inaccurate (`||K x - b|| > 1e-8 ||b||`), LU with partial
//! pivoting. The one used is reported ([`Factorization`]).
//!
//! **Threads.** The numeric factorisations and triangular solves run on
//! faer's `Par::Seq` for one thread and `Par::rayon(n)` for `n > 1`
//! (`LinearSolver::set_threads`; `pfem --factor-threads N`, default 1:
//! measured faster than 2 on the 2-core machine, docs/benchmarks-step.md).
//! faer 0.24's supernodal LL^T walks the supernodes in one fixed order on
//! every thread count; only its dense kernels (the update products above
//! `32^3` multiply-adds, the diagonal blocks' Cholesky, the triangular
//! solves) split their work across the `n` threads, and how they split it
//! depends on `n`, so the sums inside those kernels are added in another
//! order. What that gives (tests/mechanics/threads.rs,
//! docs/benchmarks-solve.md "Threads in the factorisation"):
//! * one thread count run twice: the same bits (the split is fixed by `n`
//!   and the sizes, not by which thread is free first);
//! * up to about 1e4 nodes of a 2D mesh: the same bits for every count
//!   (measured at 10,000 nodes, although 76 % of the update flops there are
//!   in products faer runs in parallel: their split leaves the sums in
//!   order; which kernel reorders them at larger sizes is not traced);
//! * larger ones: each count its own bits, every one backward stable to
//!   round-off (`||K x - b|| = 1.0e-16 ||K|| ||x||` for 1-4 threads at
//!   64,978 equations), so two counts differ by at most
//!   `||K^-1|| (||r_1|| + ||r_2||)` (measured `7e-16`-`1.2e-15` of `||x||`);
//!   a Newton step then ends anywhere in its tolerance ball, and its
//!   displacements differ by at most `||K^-1|| (||R_1|| + ||R_2||)` with the
//!   final residuals (measured `1.3e-14` of an increment of 0.1).
//!
//! There is no cheap way to keep the order fixed: it would mean
//! sequential dense kernels (the parallel speed-up is all in them), or a
//! reduction order made independent of `n` inside faer.
//!
//! The fill-reducing ordering of LL^T and LDL^T ([`FillOrdering`]) is faer's
//! approximate minimum degree (the default) or the nested dissection of
//! [`crate::mechanics::ordering`]. Nested dissection has 7.5 % fewer flops
//! at 1e5 nodes of the clamped block but measured slower there and at 1e4
//! (docs/benchmarks-solve.md), so pfem keeps AMD. [`time_factorization`]
//! times one numeric factorisation of a given matrix and reports its fill.

use crate::mechanics::assembly::{spmv, Pattern};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::perm::PermRef;
use faer::reborrow::Reborrow;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuSymbolicParams, NumericLu, SymbolicLu};
use faer::{Conj, MatMut, Par, Side};
use std::time::Instant;

/// The fill-reducing ordering of the Cholesky (and LDL^T) factorisation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum FillOrdering {
    /// faer's approximate minimum degree (the default).
    #[default]
    Amd,
    /// Nested dissection of the node graph ([`crate::mechanics::ordering`]).
    NestedDissection,
    /// faer's approximate minimum degree on the node graph
    /// ([`crate::mechanics::ordering::node_amd`]): a node's two equations
    /// together.
    NodeAmd,
    /// METIS' multilevel nested dissection of the node graph
    /// ([`crate::mechanics::ordering::node_metis`]).
    Metis,
}

impl FillOrdering {
    /// The lower-case name (`amd`, `nd`).
    pub fn as_str(self) -> &'static str {
        match self {
            FillOrdering::Amd => "amd",
            FillOrdering::NestedDissection => "nd",
            FillOrdering::NodeAmd => "node-amd",
            FillOrdering::Metis => "metis",
        }
    }

    /// The permutation (`perm[new] = old`) for the mesh `triangles` with the
    /// equation numbering `eq`: `None` for AMD (faer computes it from the
    /// pattern).
    pub fn permutation(self, triangles: &[[u32; 3]], eq: &[u32], n_eq: usize) -> Option<Vec<usize>> {
        match self {
            FillOrdering::NestedDissection => Some(crate::mechanics::ordering::nested_dissection(triangles, eq, n_eq)),
            FillOrdering::NodeAmd => Some(crate::mechanics::ordering::node_amd(triangles, eq, n_eq)),
            FillOrdering::Metis => Some(crate::mechanics::ordering::node_metis(triangles, eq, n_eq)),
            FillOrdering::Amd => None,
        }
    }
}

/// Which factorisation solved the linear systems.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Factorization {
    /// Sparse LL^T.
    Cholesky,
    /// Sparse LDL^T (no pivoting), after Cholesky failed.
    Ldlt,
    /// Sparse LU with partial pivoting, after LL^T and LDL^T failed.
    Lu,
}

impl Factorization {
    /// The lower-case name written to the state file and the reports
    /// (`cholesky`, `ldlt`, `lu`).
    pub fn as_str(self) -> &'static str {
        match self {
            Factorization::Cholesky => "cholesky",
            Factorization::Ldlt => "ldlt",
            Factorization::Lu => "lu",
        }
    }
}

/// Wall-clock time spent in the parts of a step (seconds). Informative
/// only: not deterministic, never part of the numerical output.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTimings {
    /// `Setup::new`: validation, reference geometry, dof numbering, held
    /// pieces, the tool's reach, `f_ext`, and the pattern cache
    /// (`pattern`, included here).
    pub setup: f64,
    /// Of `setup`: [`Reuse`]'s pattern build (and a nested-dissection
    /// ordering) when the mesh or numbering changed, its key comparison otherwise.
    pub pattern: f64,
    /// Element loops that assemble the tangent (and residual): in the
    /// iteration, or with the evaluation of the state it starts from
    /// (`fused`).
    pub assembly: f64,
    /// Element loops that only evaluate the residual (the predicted start,
    /// the line search's trials).
    pub residual: f64,
    /// Number of residual-only evaluations in `residual`.
    pub residuals: u32,
    /// Number of element loops in `assembly` (each assembled a tangent).
    pub assemblies: u32,
    /// Number of evaluations that assembled the tangent of a state that may
    /// start the next iteration together with its residual (the predicted
    /// start, the state after the predictor, line-search trials), timed in
    /// `assembly` (docs/method.md §4.4).
    pub fused: u32,
    /// Symbolic factorisations (ordering + structure) on the Newton loop's
    /// thread: with more than one factorisation thread only the wait for the
    /// one started by [`Reuse`] on its own thread.
    pub symbolic: f64,
    /// The symbolic factorisation's own seconds on its thread (overlapping
    /// the start of the iteration; not in `total`'s sum of parts).
    pub symbolic_background: f64,
    /// Numeric factorisations and triangular solves (`numeric` + `triangular`
    /// + the solver's copies and checks).
    pub factor_solve: f64,
    /// Of `factor_solve`: the numeric factorisations.
    pub numeric: f64,
    /// Of `factor_solve`: the triangular solves.
    pub triangular: f64,
    /// Number of linear solves.
    pub solves: u32,
    /// `Setup::finish`: the end state's evaluation, `F` and stresses per
    /// triangle, reactions, the contact report.
    pub finish: f64,
    /// The whole of `newton::solve_step`.
    pub total: f64,
}

/// Counters of what a [`Reuse`] cache saved.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReuseStats {
    /// Assembly patterns built.
    pub pattern_builds: u32,
    /// Symbolic Cholesky factorisations computed.
    pub symbolic_cholesky: u32,
    /// Symbolic LU factorisations computed.
    pub symbolic_lu: u32,
}

/// Cache for callers running many steps on the same mesh and constraints:
/// keeps the assembly pattern, the scatter map and the symbolic
/// factorisations. It is keyed on the triangles and the equation numbering;
/// a different mesh or constraint set rebuilds it automatically.
#[derive(Default)]
pub struct Reuse {
    key_triangles: Vec<[u32; 3]>,
    key_eq: Vec<u32>,
    key_patches: bool,
    pattern: Option<Pattern>,
    solver: LinearSolver,
    /// What was (re)computed.
    pub stats: ReuseStats,
    /// The fill-reducing ordering (default [`FillOrdering::Amd`]); a change
    /// takes effect at the next new pattern.
    pub ordering: FillOrdering,
    /// Where the last [`crate::mechanics::newton::solve_step`] with this
    /// cache spent its time (informative, for benchmarks).
    pub last_timings: StepTimings,
}

impl std::fmt::Debug for Reuse {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reuse").field("stats", &self.stats).finish()
    }
}

impl Reuse {
    /// Orders the next factorisations with `ordering`: a different one
    /// drops the pattern and the symbolic factorisation, so the next
    /// [`crate::mechanics::newton::solve_step`] builds them anew.
    pub fn set_ordering(&mut self, ordering: FillOrdering) {
        if ordering != self.ordering {
            self.ordering = ordering;
            self.pattern = None;
        }
    }

    /// An empty cache that orders the factorisation with `ordering`.
    pub fn with_ordering(ordering: FillOrdering) -> Reuse {
        Reuse {
            ordering,
            ..Reuse::default()
        }
    }

    /// Makes the cached pattern the one of `triangles` with the equation
    /// numbering `eq` (`n_eq` equations): kept when both are unchanged,
    /// otherwise rebuilt and the symbolic factorisations dropped.
    ///
    /// With `patches` the pattern is that of the F-bar triangle
    /// ([`Pattern::with_patches`]); it is part of the key.
    ///
    /// The solver's thread count is set to `threads` first. The symbolic
    /// Cholesky factorisation of a new pattern, with its fill-reducing
    /// ordering, starts at once on a thread of its own when `background`
    /// (the caller has more than one thread), so that it runs while the Newton iteration
    /// evaluates its start and assembles its first tangent; the first
    /// solve waits for it. It is the same computation as on the calling
    /// thread (same ordering, same structure), so the results do not change.
    pub(crate) fn prepare(
        &mut self,
        triangles: &[[u32; 3]],
        eq: &[u32],
        n_eq: usize,
        patches: bool,
        threads: usize,
        background: bool,
    ) {
        self.solver.set_threads(threads);
        if self.pattern.is_none() || self.key_triangles != triangles || self.key_eq != eq || self.key_patches != patches
        {
            self.pattern = Some(if patches {
                Pattern::with_patches(triangles, eq, n_eq)
            } else {
                Pattern::new(triangles, eq, n_eq)
            });
            self.key_triangles = triangles.to_vec();
            self.key_eq = eq.to_vec();
            self.key_patches = patches;
            self.solver.reset();
            self.stats.pattern_builds += 1;
            if background {
                // The ordering too runs on the symbolic factorisation's thread.
                let order = (self.ordering != FillOrdering::Amd).then(|| {
                    std::sync::Arc::new(OrderingInput {
                        ordering: self.ordering,
                        triangles: triangles.to_vec(),
                        eq: eq.to_vec(),
                        n_eq,
                    })
                });
                let p = self.pattern.as_ref().unwrap();
                self.solver.start_symbolic(p, order);
            } else {
                self.solver.perm = self.ordering.permutation(triangles, eq, n_eq);
            }
        }
    }

    /// The pattern of the last [`Reuse::prepare`] (panics before the first).
    pub(crate) fn pattern(&self) -> &Pattern {
        self.pattern.as_ref().unwrap()
    }

    /// The pattern, the solver and the counters, borrowed apart.
    pub(crate) fn parts(&mut self) -> (&Pattern, &mut LinearSolver, &mut ReuseStats) {
        (self.pattern.as_ref().unwrap(), &mut self.solver, &mut self.stats)
    }

    /// Keep (`true`) a copy of the values of every matrix the solver
    /// factors, overwritten at each solve, for
    /// [`Reuse::time_last_factorization`]; off by default (it costs a copy
    /// of the matrix per solve and its memory). For benchmarks.
    pub fn keep_matrix(&mut self, on: bool) {
        self.solver.keep = on;
        if !on {
            self.solver.last_values = Vec::new();
        }
    }

    /// The pattern and the values of the last matrix the solver factored
    /// (kept by [`Reuse::keep_matrix`]); `None` when none was kept since the
    /// last new pattern.
    pub fn last_matrix(&self) -> Option<(&Pattern, &[f64])> {
        let p = self.pattern.as_ref()?;
        let v = &self.solver.last_values;
        (!v.is_empty() && v.len() == p.nnz()).then_some((p, v.as_slice()))
    }

    /// [`time_factorization`] of the last matrix the solver factored (kept
    /// by [`Reuse::keep_matrix`]) with this cache's pattern and ordering, on
    /// `threads` threads: `None` when no matrix was kept since the last new
    /// pattern.
    pub fn time_last_factorization(&self, threads: usize) -> Option<Result<FactorTiming, String>> {
        let (p, v) = self.last_matrix()?;
        Some(time_factorization(
            &self.key_triangles,
            &self.key_eq,
            p,
            v,
            self.ordering,
            threads,
        ))
    }

    /// The node elimination order of the solver's last symbolic Cholesky
    /// factorisation: the nodes in the order of their first equation in its
    /// permutation (`None` before one, or when faer kept the identity).
    /// With [`Reuse::time_last_factorization_in`], what the step bench
    /// measures of an order carried from one step to the next
    /// (docs/benchmarks-step.md).
    pub fn last_node_order(&self) -> Option<Vec<usize>> {
        let perm = self.solver.chol.as_ref()?.perm()?;
        let (fwd, _) = perm.arrays();
        let mut node_of = vec![usize::MAX; fwd.len()];
        for (d, &e) in self.key_eq.iter().enumerate() {
            if e != crate::mechanics::assembly::NONE {
                node_of[e as usize] = d / 2;
            }
        }
        let mut seen = vec![false; self.key_eq.len() / 2];
        let mut order = Vec::with_capacity(seen.len());
        for &old in fwd {
            let v = node_of[old];
            if !seen[v] {
                seen[v] = true;
                order.push(v);
            }
        }
        Some(order)
    }

    /// [`Reuse::time_last_factorization`] with the equations ordered by the
    /// node order `nodes` ([`crate::mechanics::ordering::equations_of`]; the
    /// nodes with equations that `nodes` leaves out, or that are out of
    /// range, follow in node order) instead of this cache's ordering; the
    /// report's `ordering` is this cache's.
    pub fn time_last_factorization_in(&self, nodes: &[usize], threads: usize) -> Option<Result<FactorTiming, String>> {
        let (p, v) = self.last_matrix()?;
        let n_nodes = self.key_eq.len() / 2;
        let mut listed = vec![false; n_nodes];
        let mut order: Vec<usize> = Vec::with_capacity(n_nodes);
        let has_eq = |v: usize| (0..2).any(|c| self.key_eq[2 * v + c] != crate::mechanics::assembly::NONE);
        for &v in nodes {
            if v < n_nodes && !listed[v] && has_eq(v) {
                listed[v] = true;
                order.push(v);
            }
        }
        order.extend((0..n_nodes).filter(|&v| !listed[v] && has_eq(v)));
        let perm = crate::mechanics::ordering::equations_of(order.into_iter(), &self.key_eq, p.n_eq());
        Some(time_factorization_perm(p, v, self.ordering, Some(perm), threads))
    }
}

/// faer's parallelism for `threads` threads: `Par::Seq` for at most one,
/// `Par::rayon(threads)` otherwise (the module doc says which counts give
/// the same bits).
pub fn par_of(threads: usize) -> Par {
    if threads <= 1 {
        Par::Seq
    } else {
        Par::rayon(threads)
    }
}

/// Solves `K x = rhs` in place with the solver of the Newton iteration
/// (LL^T, then LDL^T, then LU; AMD ordering) on `threads` threads (faer's
/// `Par::Seq` for 1, `Par::rayon(threads)` otherwise: see the module doc
/// for which counts give the same bits); returns the factorisation used.
/// `values` are the entries of `K` on the pattern `p`.
pub fn solve_once(p: &Pattern, values: &[f64], rhs: &mut [f64], threads: usize) -> Result<Factorization, String> {
    let mut s = LinearSolver::default();
    s.set_threads(threads);
    s.solve(p, values, rhs, &mut ReuseStats::default(), true)
}

/// Seconds of one [`LinearSolver::timed_solve`]: in all, and of it the
/// symbolic factorisation, the numeric LL^T and its triangular solves (the
/// LDL^T / LU fallbacks count in `total` only).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SolveTimes {
    pub total: f64,
    pub symbolic: f64,
    pub numeric: f64,
    pub triangular: f64,
    /// The symbolic factorisation's own seconds on its thread, when it ran
    /// there (`symbolic` is then only the wait for it).
    pub background: f64,
}

/// LL^T -> LDL^T -> LU on one pattern, with the symbolic factorisations and
/// the scratch memory kept between solves.
pub(crate) struct LinearSolver {
    chol: Option<SymbolicCholesky<usize>>,
    lu: Option<SymbolicLu<usize>>,
    l_values: Vec<f64>,
    lu_numeric: Option<NumericLu<usize, f64>>,
    mem: Option<MemBuffer>,
    mem_lu: Option<MemBuffer>,
    rhs_copy: Vec<f64>,
    check: Vec<f64>,
    symbolic_time: f64,
    numeric_time: f64,
    triangular_time: f64,
    par: Par,
    /// The fill-reducing permutation (`perm[new] = old`); `None`: AMD.
    perm: Option<Vec<usize>>,
    /// Keep a copy of the last matrix solved ([`Reuse::keep_matrix`]).
    keep: bool,
    /// The values of the last matrix solved, when `keep` is on.
    last_values: Vec<f64>,
    /// The symbolic Cholesky factorisation of the current pattern, running
    /// on its own thread ([`LinearSolver::start_symbolic`]).
    pending: Option<std::thread::JoinHandle<Result<Prepared, String>>>,
    /// Seconds the pending symbolic factorisation took on its own thread.
    background_time: f64,
    /// The ordering's input handed to that thread (to compute the same
    /// permutation here if the thread is lost).
    order: Option<std::sync::Arc<OrderingInput>>,
}

/// A symbolic Cholesky factorisation made on a thread of its own, with the
/// permutation it used (`None`: AMD).
struct Prepared {
    symbolic: SymbolicCholesky<usize>,
    perm: Option<Vec<usize>>,
    seconds: f64,
}

/// What a fill-reducing ordering other than AMD is computed from
/// ([`FillOrdering::permutation`]), handed to the symbolic factorisation's
/// thread.
struct OrderingInput {
    ordering: FillOrdering,
    triangles: Vec<[u32; 3]>,
    eq: Vec<u32>,
    n_eq: usize,
}

impl OrderingInput {
    fn permutation(&self) -> Option<Vec<usize>> {
        self.ordering.permutation(&self.triangles, &self.eq, self.n_eq)
    }
}

impl Default for LinearSolver {
    fn default() -> Self {
        LinearSolver {
            chol: None,
            lu: None,
            l_values: Vec::new(),
            lu_numeric: None,
            mem: None,
            mem_lu: None,
            rhs_copy: Vec::new(),
            check: Vec::new(),
            symbolic_time: 0.0,
            numeric_time: 0.0,
            triangular_time: 0.0,
            par: Par::Seq,
            perm: None,
            keep: false,
            last_values: Vec::new(),
            pending: None,
            background_time: 0.0,
            order: None,
        }
    }
}

impl LinearSolver {
    /// Starts the symbolic Cholesky factorisation of `p` (with the
    /// permutation set, or AMD) on a thread of its own; the next
    /// [`LinearSolver::solve`] that needs it waits for it.
    fn start_symbolic(&mut self, p: &Pattern, order: Option<std::sync::Arc<OrderingInput>>) {
        let sym = p.symbolic_shared();
        self.order = order.clone();
        self.pending = Some(std::thread::spawn(move || {
            let t0 = Instant::now();
            let perm = order.map(|o| o.permutation()).unwrap_or_default();
            let symbolic = symbolic_of(&sym, perm.as_deref())?;
            Ok(Prepared {
                symbolic,
                perm,
                seconds: t0.elapsed().as_secs_f64(),
            })
        }));
    }

    /// Whether a symbolic factorisation started by
    /// [`LinearSolver::start_symbolic`] is still running on its thread.
    pub(crate) fn symbolic_running(&self) -> bool {
        self.pending.as_ref().is_some_and(|h| !h.is_finished())
    }

    /// Drops the factorisations and buffers (a symbolic factorisation still
    /// running is left to finish and dropped); keeps the thread count,
    /// whether the last matrix is kept, and the storage of the numeric
    /// factor: the next pattern's factor is about as large, and memory the
    /// process already touched costs no page faults (a fresh 177 MB factor
    /// at 1e5 particles is 43,000 of them in its first factorisation).
    fn reset(&mut self) {
        let (par, keep) = (self.par, self.keep);
        let l_values = std::mem::take(&mut self.l_values);
        *self = LinearSolver::default();
        self.par = par;
        self.keep = keep;
        self.l_values = l_values;
    }

    /// Sequential for `threads <= 1`, else faer's `Par::rayon(threads)` on
    /// the current rayon pool (the module doc says which counts give the
    /// same bits).
    pub(crate) fn set_threads(&mut self, threads: usize) {
        let par = par_of(threads);
        if par != self.par {
            // Scratch sizes depend on the parallelism: drop the buffers.
            self.par = par;
            self.chol = None;
            self.lu = None;
        }
    }

    /// Solves `K x = rhs` in place; returns the factorisation used. With
    /// `symmetric` false (`values` hold a non-symmetric matrix: the
    /// consistent tangent of sliding friction, docs/method.md §7) LL^T and
    /// LDL^T, which read one triangle, are skipped for LU.
    pub(crate) fn solve(
        &mut self,
        p: &Pattern,
        values: &[f64],
        rhs: &mut [f64],
        stats: &mut ReuseStats,
        symmetric: bool,
    ) -> Result<Factorization, String> {
        let n = p.n_eq();
        if n == 0 {
            return Ok(Factorization::Cholesky);
        }
        let par = self.par;
        if self.keep {
            self.last_values.clear();
            self.last_values.extend_from_slice(values);
        }
        // The right-hand side, for a retry and the accuracy check.
        self.rhs_copy.clear();
        self.rhs_copy.extend_from_slice(rhs);
        if !symmetric {
            return self.solve_lu(p, values, rhs, stats);
        }
        let a = p.matrix(values);
        if self.chol.is_none() {
            self.symbolic_cholesky(p, stats)?;
        }
        let sym = self.chol.as_ref().unwrap();
        let stack = MemStack::new(self.mem.as_mut().unwrap());
        let t0 = Instant::now();
        let llt = sym.factorize_numeric_llt::<f64>(
            &mut self.l_values,
            a,
            Side::Lower,
            Default::default(),
            par,
            stack,
            Default::default(),
        );
        self.numeric_time += t0.elapsed().as_secs_f64();
        if let Ok(llt) = llt {
            let stack = MemStack::new(self.mem.as_mut().unwrap());
            let t0 = Instant::now();
            llt.solve_in_place_with_conj(Conj::No, MatMut::from_column_major_slice_mut(rhs, n, 1), par, stack);
            self.triangular_time += t0.elapsed().as_secs_f64();
            if rhs.iter().all(|v| v.is_finite()) {
                return Ok(Factorization::Cholesky);
            }
        }
        // LDL^T (no pivoting): accept only an accurate finite solution.
        rhs.copy_from_slice(&self.rhs_copy);
        let stack = MemStack::new(self.mem.as_mut().unwrap());
        let sym = self.chol.as_ref().unwrap();
        if let Ok(ldlt) = sym.factorize_numeric_ldlt::<f64>(
            &mut self.l_values,
            a,
            Side::Lower,
            Default::default(),
            par,
            stack,
            Default::default(),
        ) {
            let stack = MemStack::new(self.mem.as_mut().unwrap());
            ldlt.solve_in_place_with_conj(Conj::No, MatMut::from_column_major_slice_mut(rhs, n, 1), par, stack);
            if rhs.iter().all(|v| v.is_finite()) && self.accurate(p, values, rhs) {
                return Ok(Factorization::Ldlt);
            }
        }
        // LU with partial pivoting.
        rhs.copy_from_slice(&self.rhs_copy);
        self.solve_lu(p, values, rhs, stats)
    }

    /// LU with partial pivoting of `values` on `p`, solving `rhs` in place
    /// (its copy in `rhs_copy` for the accuracy check).
    fn solve_lu(
        &mut self,
        p: &Pattern,
        values: &[f64],
        rhs: &mut [f64],
        stats: &mut ReuseStats,
    ) -> Result<Factorization, String> {
        let (n, par, a) = (p.n_eq(), self.par, p.matrix(values));
        if self.lu.is_none() {
            self.symbolic_lu(p, stats)?;
        }
        let sym = self.lu.as_ref().unwrap();
        let stack = MemStack::new(self.mem_lu.as_mut().unwrap());
        let lu = sym
            .factorize_numeric_lu::<f64>(self.lu_numeric.as_mut().unwrap(), a, par, stack, Default::default())
            .map_err(|e| format!("stiffness matrix is singular (LU: {e:?})"))?;
        let stack = MemStack::new(self.mem_lu.as_mut().unwrap());
        lu.solve_in_place_with_conj(Conj::No, MatMut::from_column_major_slice_mut(rhs, n, 1), par, stack);
        if rhs.iter().all(|v| v.is_finite()) && self.accurate(p, values, rhs) {
            Ok(Factorization::Lu)
        } else {
            Err("stiffness matrix is singular or too ill-conditioned (LU solution inaccurate)".into())
        }
    }

    /// The symbolic Cholesky factorisation of the pattern (AMD ordering or
    /// the permutation set by [`Reuse::prepare`], shared by LL^T and LDL^T)
    /// and its scratch memory.
    fn symbolic_cholesky(&mut self, p: &Pattern, stats: &mut ReuseStats) -> Result<(), String> {
        let par = self.par;
        let t0 = std::time::Instant::now();
        let s = match self.pending.take().map(|h| h.join()) {
            Some(Ok(made)) => {
                let made = made?;
                self.background_time += made.seconds;
                self.perm = made.perm;
                made.symbolic
            }
            // No thread started, or it panicked: here.
            _ => {
                if let Some(o) = self.order.take() {
                    self.perm = o.permutation();
                }
                symbolic(p, self.perm.as_deref())?
            }
        };
        self.order = None;
        // The factor's storage: the one kept from the last pattern when it is
        // large enough (faer zeroes it before each factorisation).
        let len = s.len_val();
        if self.l_values.capacity() >= len {
            self.l_values.resize(len, 0.0);
        } else {
            self.l_values = Vec::new(); // the old storage goes before the new comes
            self.l_values = vec![0.0; len];
        }
        let req = StackReq::any_of(&[
            s.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
            s.factorize_numeric_ldlt_scratch::<f64>(par, Default::default()),
            s.solve_in_place_scratch::<f64>(1, par),
        ]);
        self.mem = Some(MemBuffer::new(req));
        self.chol = Some(s);
        stats.symbolic_cholesky += 1;
        self.symbolic_time += t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// The symbolic LU factorisation of the pattern and its scratch memory.
    fn symbolic_lu(&mut self, p: &Pattern, stats: &mut ReuseStats) -> Result<(), String> {
        let par = self.par;
        let t0 = std::time::Instant::now();
        let s = factorize_symbolic_lu(p.symbolic().rb(), LuSymbolicParams::default())
            .map_err(|e| format!("symbolic LU: {e:?}"))?;
        let req = StackReq::any_of(&[
            s.factorize_numeric_lu_scratch::<f64>(par, Default::default()),
            s.solve_in_place_scratch::<f64>(1, par),
        ]);
        self.mem_lu = Some(MemBuffer::new(req));
        self.lu_numeric = Some(NumericLu::new());
        self.lu = Some(s);
        stats.symbolic_lu += 1;
        self.symbolic_time += t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// [`LinearSolver::solve`], timed: also returns the seconds spent in
    /// symbolic factorisations and in numeric factorisations and solves.
    pub(crate) fn timed_solve(
        &mut self,
        p: &Pattern,
        values: &[f64],
        rhs: &mut [f64],
        stats: &mut ReuseStats,
        symmetric: bool,
    ) -> (Result<Factorization, String>, SolveTimes) {
        let t0 = Instant::now();
        self.symbolic_time = 0.0;
        self.numeric_time = 0.0;
        self.triangular_time = 0.0;
        self.background_time = 0.0;
        let r = self.solve(p, values, rhs, stats, symmetric);
        let total = t0.elapsed().as_secs_f64();
        (
            r,
            SolveTimes {
                total,
                symbolic: self.symbolic_time,
                numeric: self.numeric_time,
                triangular: self.triangular_time,
                background: self.background_time,
            },
        )
    }

    /// `||K x - b|| <= 1e-8 ||b||` for the right-hand side of the last solve.
    fn accurate(&mut self, p: &Pattern, values: &[f64], x: &[f64]) -> bool {
        self.check.resize(x.len(), 0.0);
        spmv(p, values, x, &mut self.check);
        let bn = self.rhs_copy.iter().map(|v| v * v).sum::<f64>().sqrt();
        let rn = self
            .check
            .iter()
            .zip(&self.rhs_copy)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        rn <= 1e-8 * bn.max(1e-300)
    }
}

/// The symbolic Cholesky factorisation of `p`'s lower triangle with faer's
/// AMD (`perm = None`) or the permutation `perm` (`perm[new] = old`).
fn symbolic(p: &Pattern, perm: Option<&[usize]>) -> Result<SymbolicCholesky<usize>, String> {
    symbolic_of(p.symbolic(), perm)
}

/// [`symbolic`] of the CSC structure `sym`.
fn symbolic_of(
    sym: &faer::sparse::SymbolicSparseColMat<usize>,
    perm: Option<&[usize]>,
) -> Result<SymbolicCholesky<usize>, String> {
    let inv;
    let ord = match perm {
        None => SymmetricOrdering::Amd,
        Some(fwd) => {
            let mut v = vec![usize::MAX; fwd.len()];
            for (new, &old) in fwd.iter().enumerate() {
                v[old] = new;
            }
            inv = v;
            SymmetricOrdering::Custom(PermRef::new_checked(fwd, &inv, fwd.len()))
        }
    };
    factorize_symbolic_cholesky(sym.rb(), Side::Lower, ord, CholeskySymbolicParams::default())
        .map_err(|e| format!("symbolic Cholesky: {e:?}"))
}

/// What [`time_factorization`] measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FactorTiming {
    /// The ordering used.
    pub ordering: FillOrdering,
    /// Seconds of the symbolic factorisation (ordering included).
    pub symbolic: f64,
    /// Seconds of the numeric LL^T factorisation.
    pub numeric: f64,
    /// Entries of `L` (lower triangle, diagonal included), from the column
    /// counts of the elimination tree: the fill of this ordering.
    pub nnz_l: usize,
    /// Values faer's symbolic factorisation allocates for `L`
    /// (`SymbolicCholesky::len_val`: the supernodes' dense blocks, so at
    /// least `nnz_l`).
    pub stored: usize,
    /// Multiply-adds of the factorisation, `sum_j c_j (c_j + 1) / 2` over the
    /// column counts `c_j` of `L` (below the diagonal), plus one division per
    /// entry.
    pub flops: f64,
    /// Entries of the lower triangle of the matrix.
    pub nnz_a: usize,
    /// The supernodes' dense work (`None`: faer chose its simplicial
    /// factorisation).
    pub supernodes: Option<SupernodeProfile>,
}

/// Where the dense work of faer's supernodal LL^T goes
/// ([`supernode_profile`]): what its parallel kernels can split.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupernodeProfile {
    /// Supernodes.
    pub count: usize,
    /// Columns of the largest supernode.
    pub largest: usize,
    /// Columns of the supernodes at the 50th and 99th percentile by columns.
    pub median_cols: usize,
    /// 99th percentile of the supernodes' columns.
    pub p99_cols: usize,
    /// Dense update calls (`L_s -= L_d L_d'^T` of a descendant `d` into a
    /// supernode `s`), one per pair.
    pub updates: usize,
    /// Of those, the calls above faer's threshold for a parallel product
    /// (`rows x cols x depth > 32^3`, faer 0.24 `spicy_matmul`).
    pub parallel_updates: usize,
    /// Multiply-adds in all updates.
    pub update_flops: f64,
    /// Multiply-adds in the updates above the threshold.
    pub parallel_update_flops: f64,
    /// Multiply-adds of the diagonal blocks' dense Cholesky (`c^3 / 6`
    /// each) and the triangular solves below them (`r c^2 / 2`).
    pub diagonal_flops: f64,
}

/// The dense work of the supernodal symbolic factorisation `s`
/// ([`SupernodeProfile`]): for each supernode `d` (columns `c_d`, rows
/// below its diagonal block `r_d`) and each later supernode `s` its rows
/// reach (`k` of them in `s`'s columns, `m` from there down), one update of
/// `m x k x c_d` multiply-adds (the `k x k` top triangular: `k (k+1)/2 c_d`
/// of them counted for it); and per supernode `c^3/6 + r c^2/2` for its
/// diagonal block and the triangular solve below it. `None` for a
/// simplicial factorisation.
pub fn supernode_profile(s: &SymbolicCholesky<usize>) -> Option<SupernodeProfile> {
    use faer::sparse::linalg::cholesky::SymbolicCholeskyRaw;
    let SymbolicCholeskyRaw::Supernodal(sn) = s.raw() else {
        return None;
    };
    let ns = sn.n_supernodes();
    let (begin, end) = (sn.supernode_begin(), sn.supernode_end());
    let mut of_col = vec![0usize; sn.nrows()];
    let mut cols: Vec<usize> = Vec::with_capacity(ns);
    for k in 0..ns {
        for c in &mut of_col[begin[k]..end[k]] {
            *c = k;
        }
        cols.push(end[k] - begin[k]);
    }
    let (mut updates, mut par_updates) = (0usize, 0usize);
    let (mut upd, mut par_upd, mut diag) = (0.0f64, 0.0f64, 0.0f64);
    for (d, &width) in cols.iter().enumerate() {
        let c = width as f64;
        let pat = sn.supernode(d).pattern();
        diag += c * c * c / 6.0 + pat.len() as f64 * c * c / 2.0;
        let mut i = 0;
        while i < pat.len() {
            let target = of_col[pat[i]];
            let mut j = i;
            while j < pat.len() && of_col[pat[j]] == target {
                j += 1;
            }
            let (k, m) = ((j - i) as f64, (pat.len() - i) as f64);
            let flops = (k * (k + 1.0) / 2.0 + (m - k) * k) * c;
            updates += 1;
            upd += flops;
            if (pat.len() - i) * (j - i) * width > 32 * 32 * 32 {
                par_updates += 1;
                par_upd += flops;
            }
            i = j;
        }
    }
    let mut sorted = cols.clone();
    sorted.sort_unstable();
    let pick = |q: f64| {
        sorted
            .get(((sorted.len() as f64 - 1.0) * q) as usize)
            .copied()
            .unwrap_or(0)
    };
    Some(SupernodeProfile {
        count: ns,
        largest: sorted.last().copied().unwrap_or(0),
        median_cols: pick(0.5),
        p99_cols: pick(0.99),
        updates,
        parallel_updates: par_updates,
        update_flops: upd,
        parallel_update_flops: par_upd,
        diagonal_flops: diag,
    })
}

/// Times one numeric sparse LL^T factorisation of the matrix `values` on
/// the pattern `p` of the mesh `triangles` with equation numbering `eq`
/// (the symbolic factorisation is done first and timed apart), with the
/// fill-reducing `ordering` on `threads` threads (faer `Par::Seq` for 1).
/// Errors if the matrix is not positive definite.
pub fn time_factorization(
    triangles: &[[u32; 3]],
    eq: &[u32],
    p: &Pattern,
    values: &[f64],
    ordering: FillOrdering,
    threads: usize,
) -> Result<FactorTiming, String> {
    let t0 = std::time::Instant::now();
    let perm = ordering.permutation(triangles, eq, p.n_eq());
    let t_order = t0.elapsed().as_secs_f64();
    let mut t = time_factorization_perm(p, values, ordering, perm, threads)?;
    t.symbolic += t_order;
    Ok(t)
}

/// [`time_factorization`] with the permutation `perm` (`perm[new] = old`;
/// `None`: faer's AMD) already computed; `ordering` is what the report
/// names.
fn time_factorization_perm(
    p: &Pattern,
    values: &[f64],
    ordering: FillOrdering,
    perm: Option<Vec<usize>>,
    threads: usize,
) -> Result<FactorTiming, String> {
    let n = p.n_eq();
    let t0 = std::time::Instant::now();
    let s = symbolic(p, perm.as_deref())?;
    let t_sym = t0.elapsed().as_secs_f64();
    let par = par_of(threads);
    let mut mem = MemBuffer::new(s.factorize_numeric_llt_scratch::<f64>(par, Default::default()));
    let mut l_values = vec![0.0; s.len_val()];
    // Touch the factor's pages before the clock starts: a Newton iteration
    // factors into storage it has used before (LinearSolver keeps it across
    // iterations and patterns), so the page faults of fresh memory are not
    // part of a factorisation's time.
    l_values.fill(0.0);
    std::hint::black_box(&mut l_values);
    let t0 = std::time::Instant::now();
    s.factorize_numeric_llt::<f64>(
        &mut l_values,
        p.matrix(values),
        Side::Lower,
        Default::default(),
        par,
        MemStack::new(&mut mem),
        Default::default(),
    )
    .map_err(|e| format!("not positive definite: {e:?}"))?;
    let t_num = t0.elapsed().as_secs_f64();
    let (nnz_l, flops) = fill(p, &s);
    Ok(FactorTiming {
        ordering,
        symbolic: t_sym,
        numeric: t_num,
        nnz_l,
        stored: s.len_val(),
        flops,
        nnz_a: (p.nnz() + n) / 2,
        supernodes: supernode_profile(&s),
    })
}

/// The exact fill of the symbolic factorisation `s` of `p`: the column
/// counts of `L` of the permuted lower triangle (faer's elimination tree),
/// summed, and the flops `sum_j (c_j + c_j (c_j + 1) / 2)`, `c_j` the entries
/// below the diagonal of column `j`.
fn fill(p: &Pattern, s: &SymbolicCholesky<usize>) -> (usize, f64) {
    use faer::sparse::linalg::cholesky::simplicial::prefactorize_symbolic_cholesky;
    use faer::sparse::SymbolicSparseColMatRef;
    let n = p.n_eq();
    // inv[old] = new (identity without a permutation).
    let inv: Vec<usize> = match s.perm() {
        Some(perm) => perm.arrays().1.to_vec(),
        None => (0..n).collect(),
    };
    // The upper triangle of P A P^T, column by column (rows unsorted).
    let a = p.symbolic();
    let mut count = vec![0usize; n + 1];
    let mut entries = Vec::new();
    for j in 0..n {
        for &i in a.row_idx_of_col_raw(j) {
            let (ni, nj) = (inv[i], inv[j]);
            if ni <= nj {
                count[nj + 1] += 1;
                entries.push((ni, nj));
            }
        }
    }
    for j in 0..n {
        count[j + 1] += count[j];
    }
    let mut next = count.clone();
    let mut rows = vec![0usize; entries.len()];
    for (i, j) in entries {
        rows[next[j]] = i;
        next[j] += 1;
    }
    let upper = SymbolicSparseColMatRef::new_unsorted_checked(n, n, &count, None, &rows);
    let mut etree = vec![0isize; n];
    let mut col_counts = vec![0usize; n];
    let mut mem = MemBuffer::new(
        faer::sparse::linalg::cholesky::simplicial::prefactorize_symbolic_cholesky_scratch::<usize>(n, rows.len()),
    );
    prefactorize_symbolic_cholesky(&mut etree, &mut col_counts, upper, MemStack::new(&mut mem));
    let nnz: usize = col_counts.iter().sum();
    let flops = col_counts
        .iter()
        .map(|&c| {
            let below = (c - 1) as f64;
            below + below * (below + 1.0) / 2.0
        })
        .sum();
    (nnz, flops)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanics::assembly::NONE;

    /// The names written to the state file are the variants in lower case.
    #[test]
    fn names_are_the_lower_case_variants() {
        for f in [Factorization::Cholesky, Factorization::Ldlt, Factorization::Lu] {
            assert_eq!(f.as_str(), format!("{f:?}").to_lowercase());
        }
    }

    /// LL^T and LDL^T (no pivoting) fail on [[0, 1], [1, 0]]; LU solves it.
    #[test]
    fn factorisation_falls_back_to_lu() {
        let tris = [[0u32, 1, 2]];
        let eq = [NONE, NONE, NONE, NONE, 0, 1];
        let p = Pattern::new(&tris, &eq, 2);
        assert_eq!(p.nnz(), 4);
        let mut vals = vec![0.0; 4];
        // CSC, column 0 rows (0, 1), column 1 rows (0, 1).
        vals[1] = 1.0;
        vals[2] = 1.0;
        let mut solver = LinearSolver::default();
        let mut stats = ReuseStats::default();
        let mut rhs = vec![2.0, 3.0];
        let f = solver.solve(&p, &vals, &mut rhs, &mut stats, true).unwrap();
        assert_eq!(f, Factorization::Lu);
        assert_eq!(rhs, vec![3.0, 2.0]);
        // SPD: Cholesky.
        let vals = vec![4.0, 1.0, 1.0, 3.0];
        let mut rhs = vec![1.0, 2.0];
        assert_eq!(
            solver.solve(&p, &vals, &mut rhs, &mut stats, true).unwrap(),
            Factorization::Cholesky
        );
        assert!((4.0 * rhs[0] + rhs[1] - 1.0).abs() < 1e-15 && (rhs[0] + 3.0 * rhs[1] - 2.0).abs() < 1e-15);
        // Symmetric indefinite with nonzero pivots: LDL^T.
        let vals = vec![1.0, 2.0, 2.0, 1.0];
        let mut rhs = vec![3.0, 3.0];
        assert_eq!(
            solver.solve(&p, &vals, &mut rhs, &mut stats, true).unwrap(),
            Factorization::Ldlt
        );
        assert!((rhs[0] - 1.0).abs() < 1e-14 && (rhs[1] - 1.0).abs() < 1e-14);
        // Singular: a clean error.
        let vals = vec![1.0, 1.0, 1.0, 1.0];
        let mut rhs = vec![1.0, 2.0];
        assert!(solver.solve(&p, &vals, &mut rhs, &mut stats, true).is_err());
        assert_eq!(stats.symbolic_cholesky, 1);
        assert_eq!(stats.symbolic_lu, 1);
    }
}
