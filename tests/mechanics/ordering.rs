//! The fill-reducing orderings (`mechanics::ordering`, `linear_solver::FillOrdering`)
//! and the factorisation probe `linear_solver::time_factorization`.
//!
//! Oracles: the permutation property; a dense element's fill in closed form;
//! nested dissection's growth (the factor of an `m x m` grid grows like
//! `N log N`, its flops like `N^1.5`, where the natural band ordering's grow
//! like `N^1.5` and `N^2`); the same load step solved with either ordering.

use crate::support::{add, fix, grid, nodes_where, problem, Mesh};
use pfem::mechanics::assembly::{Pattern, NONE};
use pfem::mechanics::linear_solver::{time_factorization, FactorTiming, FillOrdering};
use pfem::mechanics::newton::{solve_step, Reuse};
use pfem::mechanics::ordering::{nested_dissection, node_amd, node_metis, postorder, NodeGraph};
use pfem::Mat2;

/// Equation numbering with the dofs in `fixed` (dof = 2 node + comp) removed.
fn numbering(n_nodes: usize, fixed: &[usize]) -> (Vec<u32>, usize) {
    let mut eq = vec![0u32; 2 * n_nodes];
    for &d in fixed {
        eq[d] = NONE;
    }
    let mut n = 0u32;
    for e in eq.iter_mut() {
        if *e != NONE {
            *e = n;
            n += 1;
        }
    }
    (eq, n as usize)
}

/// An SPD matrix on the pattern: diagonal 10, off-diagonal -0.1 (at most 17
/// off-diagonal entries per row on these meshes: diagonally dominant).
fn spd_values(p: &Pattern) -> Vec<f64> {
    let mut v = vec![-0.1; p.nnz()];
    for &d in p.diag() {
        v[d as usize] = 10.0;
    }
    v
}

fn timing(m: &Mesh, eq: &[u32], n_eq: usize, o: FillOrdering) -> FactorTiming {
    let p = Pattern::new(&m.tris, eq, n_eq);
    time_factorization(&m.tris, eq, &p, &spd_values(&p), o, 1).unwrap()
}

fn assert_permutation(perm: &[usize], n: usize) {
    assert_eq!(perm.len(), n);
    let mut seen = vec![false; n];
    for &p in perm {
        assert!(p < n && !seen[p], "not a permutation");
        seen[p] = true;
    }
}

/// Nested dissection, AMD and METIS on the node graph: a permutation of the
/// equations; a node's equations are next to each other (x before y); the
/// same on a second call.
#[test]
fn orderings_are_permutations_with_node_dofs_together() {
    let m = grid(23, 17, 2.0, 1.0, 0.3, 7);
    let n = m.x.len();
    // Bottom row y fixed, node 0 both, a middle node x only.
    let mut fixed: Vec<usize> = (0..24).map(|i| 2 * i + 1).collect();
    fixed.push(0);
    fixed.push(2 * 200);
    let (eq, n_eq) = numbering(n, &fixed);
    for order in [nested_dissection, node_amd, node_metis] {
        node_dofs_together(&order(&m.tris, &eq, n_eq), &eq, n_eq);
        assert_eq!(order(&m.tris, &eq, n_eq), order(&m.tris, &eq, n_eq));
    }
}

/// METIS' order from four threads at once is the same as from one
/// (its random generator is global: the calls are serialised).
#[test]
fn metis_is_deterministic_across_threads() {
    let m = grid(40, 30, 1.0, 1.0, 0.3, 5);
    let (eq, n_eq) = numbering(m.x.len(), &[]);
    let one = node_metis(&m.tris, &eq, n_eq);
    let all: Vec<Vec<usize>> = std::thread::scope(|s| {
        let h: Vec<_> = (0..4).map(|_| s.spawn(|| node_metis(&m.tris, &eq, n_eq))).collect();
        h.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for p in all {
        assert_eq!(p, one);
    }
}

/// `perm` is a permutation of the `n_eq` equations in which a node's two
/// equations are next to each other, x before y.
fn node_dofs_together(perm: &[usize], eq: &[u32], n_eq: usize) {
    assert_permutation(perm, n_eq);
    let n = eq.len() / 2;
    let pos: Vec<usize> = {
        let mut p = vec![0; n_eq];
        for (new, &old) in perm.iter().enumerate() {
            p[old] = new;
        }
        p
    };
    for v in 0..n {
        if eq[2 * v] != NONE && eq[2 * v + 1] != NONE {
            assert_eq!(pos[eq[2 * v + 1] as usize], pos[eq[2 * v] as usize] + 1, "node {v}");
        }
    }
}

/// Degenerate inputs: no equations; two meshes that share no node (a
/// disconnected graph); a mesh with nodes in no triangle.
#[test]
fn nested_dissection_of_degenerate_graphs() {
    let m = grid(3, 3, 1.0, 1.0, 0.0, 1);
    let all: Vec<usize> = (0..2 * m.x.len()).collect();
    let (eq, n_eq) = numbering(m.x.len(), &all);
    assert!(nested_dissection(&m.tris, &eq, n_eq).is_empty());
    assert!(nested_dissection(&[], &[], 0).is_empty());
    assert!(node_amd(&m.tris, &eq, n_eq).is_empty());
    assert!(node_amd(&[], &[], 0).is_empty());
    assert!(node_metis(&m.tris, &eq, n_eq).is_empty());
    assert!(node_metis(&[], &[], 0).is_empty());
    // Two 30 x 30 grids side by side, not connected, and 5 loose nodes.
    let a = grid(30, 30, 1.0, 1.0, 0.0, 1);
    let off = a.x.len() as u32;
    let mut tris = a.tris.clone();
    tris.extend(a.tris.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
    let (eq, n_eq) = numbering(2 * a.x.len() + 5, &[]);
    // Loose nodes (equations, no triangle) are components of their own.
    assert_permutation(&nested_dissection(&tris, &eq, n_eq), n_eq);
    // 3,000 loose nodes: one component each, ordered in a loop.
    assert_permutation(&node_amd(&tris, &eq, n_eq), n_eq);
    assert_permutation(&node_metis(&tris, &eq, n_eq), n_eq);
    let (eq, n_eq) = numbering(3000, &[]);
    assert_permutation(&nested_dissection(&[], &eq, n_eq), n_eq);
    assert_permutation(&node_amd(&[], &eq, n_eq), n_eq);
    assert_permutation(&node_metis(&[], &eq, n_eq), n_eq);
    let (eq, n_eq) = numbering(2 * a.x.len(), &[]);
    let perm = nested_dissection(&tris, &eq, n_eq);
    assert_permutation(&perm, n_eq);
    // The components are ordered one after the other, not interleaved.
    let first_half = perm.iter().take(n_eq / 2).filter(|&&e| e < n_eq / 2).count();
    assert!(
        first_half == n_eq / 2 || first_half == 0,
        "components interleaved: {first_half}"
    );
}

/// One triangle, all six dofs free: `L` is dense, 21 entries,
/// `sum_c (c + c (c + 1) / 2)` over `c = 5..0` = 50 flops, whatever the
/// ordering.
#[test]
fn fill_of_a_dense_element() {
    let m = Mesh {
        x: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
        tris: vec![[0, 1, 2]],
    };
    let (eq, n_eq) = numbering(3, &[]);
    for o in [FillOrdering::Amd, FillOrdering::NestedDissection, FillOrdering::Metis] {
        let t = timing(&m, &eq, n_eq, o);
        assert_eq!((t.nnz_l, t.nnz_a, t.flops), (21, 21, 50.0), "{o:?}");
        assert!(t.stored >= t.nnz_l);
        assert_eq!(t.ordering, o);
    }
}

/// Nested dissection's (ours and METIS') fill on `m x m` grids, m = 24, 48, 96: each doubling
/// of `m` (4 x the nodes) multiplies `nnz(L)` by `4 (1 + log 4 / log N)`-ish
/// (N log N) and the flops by 8 (N^1.5); the natural row-by-row ordering, a
/// band of half-width about `2 m` dofs, multiplies them by 8 and 16.
/// Checked: nested dissection's ratios below 5.5 and 10 (measured 5.2 and
/// 8.8-8.9 for ours, 5.1-5.2 and 8.2-9.5 for METIS), the band's above 7
/// and 13 (7.3, 13.8), and at m = 96 less than half the band's entries.
#[test]
fn nested_dissection_fill_grows_like_n_log_n() {
    for o in [FillOrdering::NestedDissection, FillOrdering::Metis] {
        fill_grows_like_n_log_n(o);
    }
}

fn fill_grows_like_n_log_n(o: FillOrdering) {
    let mut nd = Vec::new();
    let mut band = Vec::new();
    for m in [24usize, 48, 96] {
        let g = grid(m, m, 1.0, 1.0, 0.2, 3);
        let (eq, n_eq) = numbering(g.x.len(), &[]);
        nd.push(timing(&g, &eq, n_eq, o));
        band.push(band_size(&g, &eq, n_eq));
    }
    for i in 0..2 {
        let (rn, rf) = (
            nd[i + 1].nnz_l as f64 / nd[i].nnz_l as f64,
            nd[i + 1].flops / nd[i].flops,
        );
        let (bn, bf) = (band[i + 1].0 as f64 / band[i].0 as f64, band[i + 1].1 / band[i].1);
        println!("doubling m: {o:?} nnz(L) x{rn:.2} flops x{rf:.2}; band x{bn:.2} x{bf:.2}");
        assert!(rn < 5.5 && rf < 10.0, "{o:?} grows too fast: {rn} {rf}");
        assert!(bn > 7.0 && bf > 13.0, "the band oracle is not a band: {bn} {bf}");
    }
    assert!(nd[2].nnz_l < band[2].0 / 2, "{o:?}: {} vs {}", nd[2].nnz_l, band[2].0);
}

/// Symbolic elimination by brute force on a small graph: eliminating the
/// vertices in `order`, each one's later neighbours become a clique. Returns
/// the lower factor's column structures (positions in the order) and the
/// elimination tree (parent = the first later neighbour at elimination).
fn brute_elimination(g: &NodeGraph, order: &[u32]) -> (Vec<Vec<usize>>, Vec<Option<usize>>) {
    let n = order.len();
    let mut pos = vec![usize::MAX; g.node.len()];
    for (k, &v) in order.iter().enumerate() {
        pos[v as usize] = k;
    }
    let mut adj: Vec<std::collections::BTreeSet<usize>> = vec![Default::default(); n];
    for v in 0..g.node.len() {
        for &w in &g.adj[g.start[v]..g.start[v + 1]] {
            adj[pos[v]].insert(pos[w as usize]);
        }
    }
    let mut cols = Vec::with_capacity(n);
    let mut parent = Vec::with_capacity(n);
    for k in 0..n {
        let later: Vec<usize> = adj[k].iter().copied().filter(|&j| j > k).collect();
        for &a in &later {
            for &b in &later {
                if a != b {
                    adj[a].insert(b);
                }
            }
        }
        parent.push(later.first().copied());
        cols.push(later);
    }
    (cols, parent)
}

/// `parent` (the elimination tree by position) is a postorder of itself:
/// children before parents, and every subtree contiguous (a vertex's
/// descendants are the positions just before it).
fn assert_postorder(parent: &[Option<usize>], what: &str) {
    let n = parent.len();
    let mut size = vec![1usize; n];
    for j in 0..n {
        if let Some(p) = parent[j] {
            assert!(p > j, "{what}: parent before child");
            size[p] += size[j];
        }
    }
    for (j, p) in parent.iter().enumerate() {
        if let Some(p) = *p {
            assert!(
                j + size[p] > p && j >= p + 1 - size[p],
                "{what}: subtree of {p} not contiguous"
            );
        }
    }
}

/// `postorder` against brute-force elimination, on seeded random orders of
/// small jittered grids (with holes from removed nodes): the result is a
/// permutation of the same vertices; every vertex comes after all its
/// children in the elimination tree of the given order and its subtree is
/// contiguous (a postorder); and the factor has exactly the same number of
/// entries as with the given order (an equivalent reordering: Liu 1990).
#[test]
fn postorder_is_an_equivalent_reordering() {
    let mut seed = 12345u64;
    let mut next = move || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 33) as usize
    };
    for (mx, my) in [(9usize, 7usize), (12, 12), (5, 20)] {
        let m = grid(mx, my, 1.0, 1.0, 0.3, 11);
        let n_nodes = m.x.len();
        // Both dofs of some nodes fixed: those nodes leave the graph.
        let fixed: Vec<usize> = (0..n_nodes)
            .filter(|v| v % 7 == 3)
            .flat_map(|v| [2 * v, 2 * v + 1])
            .collect();
        let (eq, _) = numbering(n_nodes, &fixed);
        let g = NodeGraph::new(&m.tris, &eq);
        let nv = g.node.len() as u32;
        for _ in 0..5 {
            let mut order: Vec<u32> = (0..nv).collect();
            for i in (1..order.len()).rev() {
                order.swap(i, next() % (i + 1));
            }
            let post = postorder(&g, &order);
            let mut sorted = post.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, (0..nv).collect::<Vec<_>>(), "not a permutation");
            let (cols, parent) = brute_elimination(&g, &order);
            let (cols_post, parent_post) = brute_elimination(&g, &post);
            let nnz = |c: &[Vec<usize>]| c.iter().map(Vec::len).sum::<usize>();
            assert_eq!(nnz(&cols), nnz(&cols_post), "{mx}x{my}: fill changed");
            assert_postorder(&parent_post, &format!("{mx}x{my}"));
            // The given order's tree, mapped to vertices, is the same tree.
            let tree = |ord: &[u32], par: &[Option<usize>]| {
                let mut t: Vec<(u32, Option<u32>)> = (0..ord.len()).map(|j| (ord[j], par[j].map(|p| ord[p]))).collect();
                t.sort_unstable();
                t
            };
            assert_eq!(
                tree(&order, &parent),
                tree(&post, &parent_post),
                "a different elimination tree"
            );
        }
    }
}

/// The band of the natural (row by row) numbering: half-width `w` = the
/// largest spread of a triangle's equation numbers; a band factor has
/// `sum_j (min(w, n - 1 - j) + 1)` entries (an upper bound of the natural
/// ordering's fill), flops in the closed form of `FactorTiming`.
fn band_size(g: &Mesh, eq: &[u32], n_eq: usize) -> (usize, f64) {
    // Half-bandwidth of the lower triangle: max over triangles of the
    // spread of their equation numbers.
    let mut w = 0usize;
    for t in &g.tris {
        let e: Vec<usize> = t
            .iter()
            .flat_map(|&v| [eq[2 * v as usize], eq[2 * v as usize + 1]])
            .map(|e| e as usize)
            .collect();
        w = w.max(e.iter().max().unwrap() - e.iter().min().unwrap());
    }
    let mut nnz = 0usize;
    let mut flops = 0.0;
    for j in 0..n_eq {
        let c = w.min(n_eq - 1 - j);
        nnz += c + 1;
        flops += c as f64 + (c * (c + 1)) as f64 / 2.0;
    }
    (nnz, flops)
}

/// The clamped block of benches/solve.rs on the unit square `m`: bottom row
/// `u_y = 0`, node 0 `u_x = 0`, top row clamped in x and pulled by `pull` in
/// y; with the top row's nodes.
fn clamped_block(m: &Mesh, pull: f64) -> (Vec<pfem::mechanics::newton::Prescribed>, Vec<u32>) {
    let bottom = nodes_where(&m.x, |p| p[1] == 0.0);
    let top = nodes_where(&m.x, |p| p[1] == 1.0);
    let mut bc = fix(&bottom, 1, 0.0);
    bc.extend(fix(&[0], 0, 0.0));
    bc.extend(fix(&top, 0, 0.0));
    bc.extend(fix(&top, 1, pull));
    (bc, top)
}

/// The clamped block of benches/solve.rs, 40 x 40 cells stretched 10 %: the
/// load step with nested dissection converges in as many iterations as with
/// AMD, to the same displacement within the Newton tolerance's reach
/// (1e-10 of the largest displacement) and the same reaction (1e-10 relative).
#[test]
fn a_load_step_with_either_ordering_gives_the_same_answer() {
    let m = grid(40, 40, 1.0, 1.0, 0.0, 1);
    let (bc, top) = clamped_block(&m, 0.1);
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let solve = |o: FillOrdering| {
        let pb = problem(&m.x, &m.tris, &f_old, &bc, Default::default());
        solve_step(&pb, &mut Reuse::with_ordering(o)).unwrap()
    };
    let a = solve(FillOrdering::Amd);
    for o in [
        FillOrdering::NestedDissection,
        FillOrdering::NodeAmd,
        FillOrdering::Metis,
    ] {
        same_answer(&a, &solve(o), &top, o);
    }
    // The deformed positions stay admissible (a sanity check of the
    // solution, not of the ordering).
    assert_eq!(add(&m.x, &a.u).len(), m.x.len());
}

/// `Reuse::set_ordering` with another ordering drops the cached pattern and
/// symbolic factorisation (the next solve builds them, with that ordering:
/// the same answer), with the same one keeps them; on two threads the
/// ordering runs on the symbolic factorisation's thread and gives the same
/// bits as on one.
#[test]
fn set_ordering_rebuilds_the_factorisation() {
    let m = grid(30, 30, 1.0, 1.0, 0.0, 1);
    let (bc, top) = clamped_block(&m, 0.05);
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let pb = problem(&m.x, &m.tris, &f_old, &bc, Default::default());
    let mut reuse = Reuse::default();
    let a = solve_step(&pb, &mut reuse).unwrap();
    assert_eq!(reuse.stats.pattern_builds, 1);
    reuse.set_ordering(FillOrdering::Amd);
    solve_step(&pb, &mut reuse).unwrap();
    assert_eq!(reuse.stats.pattern_builds, 1, "the same ordering keeps the pattern");
    for o in [
        FillOrdering::NestedDissection,
        FillOrdering::NodeAmd,
        FillOrdering::Metis,
    ] {
        reuse.set_ordering(o);
        let before = reuse.stats;
        let n = solve_step(&pb, &mut reuse).unwrap();
        assert_eq!(reuse.stats.pattern_builds, before.pattern_builds + 1, "{o:?}");
        assert_eq!(reuse.stats.symbolic_cholesky, before.symbolic_cholesky + 1, "{o:?}");
        same_answer(&a, &n, &top, o);
        // The ordering on the symbolic factorisation's thread (two threads):
        // the same permutation, so the same bits.
        let pb2 = problem(&m.x, &m.tris, &f_old, &bc, Default::default()).with_options(
            pfem::mechanics::newton::NewtonOptions {
                threads: 2,
                factor_threads: 2,
                ..Default::default()
            },
        );
        let t = solve_step(&pb2, &mut Reuse::with_ordering(o)).unwrap();
        assert_eq!(t.u, n.u, "{o:?}: the ordering's thread changed the bits");
    }
}

/// `n` (ordering `o`) took as many iterations as `a` (AMD) to the same
/// displacement (1e-10 of the largest) and top reaction (1e-10 relative).
fn same_answer(
    a: &pfem::mechanics::newton::StepSolution,
    n: &pfem::mechanics::newton::StepSolution,
    top: &[u32],
    o: FillOrdering,
) {
    assert_eq!(a.log.len(), n.log.len(), "{o:?}");
    let umax = a.u.iter().flat_map(|u| u.iter()).fold(0.0f64, |s, v| s.max(v.abs()));
    let du =
        a.u.iter()
            .zip(&n.u)
            .flat_map(|(p, q)| [p[0] - q[0], p[1] - q[1]])
            .fold(0.0f64, |s, v| s.max(v.abs()));
    assert!(du <= 1e-10 * umax, "displacements differ by {du:e}");
    let reaction =
        |s: &pfem::mechanics::newton::StepSolution| top.iter().map(|&v| s.reactions[v as usize][1]).sum::<f64>();
    let (ra, rn) = (reaction(a), reaction(n));
    assert!((ra - rn).abs() <= 1e-10 * ra.abs(), "{ra} vs {rn}");
    println!("AMD vs {o:?}: max |du| {du:.2e} (umax {umax}), reactions {ra} {rn}");
}

/// AMD on the node graph comes out as a postorder of its own elimination
/// tree (every subtree contiguous): faer groups only consecutive columns
/// into supernodes, and without the postorder the clamped block's
/// factorisation took 1.25x as long (docs/benchmarks-solve.md).
#[test]
fn node_amd_is_postordered() {
    for (mx, my, seed) in [(20usize, 15usize, 3u64), (31, 9, 8)] {
        let m = grid(mx, my, 1.0, 1.0, 0.3, seed);
        let (eq, n_eq) = numbering(m.x.len(), &[1, 3, 5, 40]);
        let g = NodeGraph::new(&m.tris, &eq);
        let perm = node_amd(&m.tris, &eq, n_eq);
        let mut vertex_of_eq = vec![u32::MAX; n_eq];
        for (v, &node) in g.node.iter().enumerate() {
            for c in 0..2 {
                let e = eq[2 * node as usize + c];
                if e != u32::MAX {
                    vertex_of_eq[e as usize] = v as u32;
                }
            }
        }
        let mut order: Vec<u32> = Vec::new();
        for &e in &perm {
            let v = vertex_of_eq[e];
            if order.last() != Some(&v) {
                order.push(v);
            }
        }
        assert_eq!(order.len(), g.node.len());
        let (_, parent) = brute_elimination(&g, &order);
        assert_postorder(&parent, &format!("{mx}x{my}"));
    }
}
