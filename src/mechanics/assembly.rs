//! Sparse assembly of the reduced (Dirichlet dofs eliminated) tangent and
//! residual.
//!
//! The pattern is built once per mesh and constraint set: global dofs are
//! `2 * particle + comp`; `eq[dof]` is the equation number of a free dof or
//! [`NONE`] for a prescribed dof or a dof of a particle in no triangle. The
//! matrix is stored in CSC with both triangles (faer Cholesky reads the lower
//! one, LU needs both), rows sorted in each column. A scatter map gives, for
//! each element and each of its 36 local entries, the index into the value
//! array (or [`NONE`]); re-assembly is a zero fill plus one add per entry,
//! without sorting or searching.
//!
//! The F-bar triangle ([`crate::mechanics::fbar`], docs/method.md §12.3)
//! couples every pair of nodes in the patch set `S_e` of a triangle `e` (the
//! nodes of the triangles that share a node with `e`): its pattern
//! ([`Pattern::with_patches`]) holds those couplings (a node with its
//! neighbours up to three edges away), on top of the element entries, and
//! its entries are added one by one through [`Pattern::slot`].

use std::sync::Arc;

use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};

/// Marker for "no equation" / "no value slot".
pub const NONE: u32 = u32::MAX;

/// Sparsity pattern of the reduced stiffness plus the element scatter map.
#[derive(Debug, Clone)]
pub struct Pattern {
    n_eq: usize,
    /// Shared, so that the symbolic factorisation can run on a thread of its
    /// own ([`crate::mechanics::linear_solver`]) without a copy.
    symbolic: Arc<SymbolicSparseColMat<usize>>,
    scatter: Vec<u32>,
    diag: Vec<u32>,
}

impl Pattern {
    /// Builds the pattern for `triangles` with equation numbering `eq`
    /// (length `2 * n_particles`, [`NONE`] for dofs without equation).
    pub fn new(triangles: &[[u32; 3]], eq: &[u32], n_eq: usize) -> Pattern {
        if numbered_in_dof_order(eq) {
            Pattern::build_ordered(triangles, eq, n_eq)
        } else {
            Pattern::build(triangles, triangles.iter().map(|t| t.to_vec()), eq, n_eq)
        }
    }

    /// [`Pattern::new`] for an equation numbering that increases with the
    /// dof (`eq[d] < eq[d']` for free dofs `d < d'`, as the Newton
    /// iteration numbers them): the same pattern and scatter map, built
    /// without sorting rows or searching them. With the rows of a column in
    /// node order, the column of `(n, c)` lists the free dofs of `n`'s
    /// neighbours in order (the same rows for `c = 0, 1`), and the slot of
    /// row `(i, c')` in it is the count of free dofs of the neighbours before
    /// `i` plus `c'`'s place among `i`'s free dofs.
    fn build_ordered(triangles: &[[u32; 3]], eq: &[u32], n_eq: usize) -> Pattern {
        let n_nodes = eq.len() / 2;
        let (nbr_ptr, nbr) = node_neighbours(triangles.iter(), n_nodes);
        let free = |n: u32| (eq[2 * n as usize] != NONE) as usize + (eq[2 * n as usize + 1] != NONE) as usize;
        // before[k]: the free dofs of the neighbours before the k-th entry of its node's list.
        let mut before = vec![0u32; nbr.len()];
        let mut rows_of = vec![0usize; n_nodes];
        for n in 0..n_nodes {
            let mut c = 0usize;
            for k in nbr_ptr[n]..nbr_ptr[n + 1] {
                before[k] = c as u32;
                c += free(nbr[k]);
            }
            rows_of[n] = c;
        }
        let mut col_ptr = Vec::with_capacity(n_eq + 1);
        col_ptr.push(0usize);
        let mut row_idx: Vec<usize> = Vec::with_capacity(n_eq * 14);
        for (dof, &e) in eq.iter().enumerate() {
            if e == NONE {
                continue;
            }
            let n = dof / 2;
            for &b in &nbr[nbr_ptr[n]..nbr_ptr[n + 1]] {
                for c in 0..2 {
                    let r = eq[2 * b as usize + c];
                    if r != NONE {
                        row_idx.push(r as usize);
                    }
                }
            }
            debug_assert_eq!(row_idx.len() - col_ptr[col_ptr.len() - 1], rows_of[n]);
            col_ptr.push(row_idx.len());
        }
        let mut scatter = vec![NONE; 36 * triangles.len()];
        for (t, tri) in triangles.iter().enumerate() {
            for (bj, &j) in tri.iter().enumerate() {
                let list = &nbr[nbr_ptr[j as usize]..nbr_ptr[j as usize + 1]];
                for (ai, &i) in tri.iter().enumerate() {
                    let k = nbr_ptr[j as usize] + list.binary_search(&i).expect("a triangle's nodes are neighbours");
                    let mut slot = before[k];
                    for ca in 0..2 {
                        if eq[2 * i as usize + ca] == NONE {
                            continue;
                        }
                        for cb in 0..2 {
                            let col = eq[2 * j as usize + cb];
                            if col != NONE {
                                scatter[36 * t + 6 * (2 * ai + ca) + 2 * bj + cb] =
                                    (col_ptr[col as usize] + slot as usize) as u32;
                            }
                        }
                        slot += 1;
                    }
                }
            }
        }
        Pattern::finish(n_eq, col_ptr, row_idx, scatter)
    }

    /// The pattern of the F-bar triangle over nodal patches: every pair of
    /// nodes of each patch set `S_e` (module doc) is coupled, and the element
    /// scatter map of [`Pattern::new`] is kept (so element blocks, the
    /// contact's node and segment slots still find their entries).
    pub fn with_patches(triangles: &[[u32; 3]], eq: &[u32], n_eq: usize) -> Pattern {
        Pattern::build(triangles, patch_sets(triangles, eq.len() / 2), eq, n_eq)
    }

    /// The pattern in which the nodes of each of `groups` are coupled pairwise.
    fn build(
        triangles: &[[u32; 3]],
        groups: impl Iterator<Item = Vec<u32>> + Clone,
        eq: &[u32],
        n_eq: usize,
    ) -> Pattern {
        let n_nodes = eq.len() / 2;
        let (nbr_ptr, nbr) = node_neighbours(groups.clone(), n_nodes);
        // Columns: for each equation (node n, comp c) the rows are the
        // equations of the neighbours of n (sorted by equation number).
        let mut col_of_eq = vec![(0u32, 0u8); n_eq];
        for (dof, &e) in eq.iter().enumerate() {
            if e != NONE {
                col_of_eq[e as usize] = ((dof / 2) as u32, (dof % 2) as u8);
            }
        }
        let mut col_ptr = Vec::with_capacity(n_eq + 1);
        col_ptr.push(0usize);
        let mut row_idx: Vec<usize> = Vec::new();
        let mut rows: Vec<usize> = Vec::new();
        for &(n, _) in col_of_eq.iter() {
            rows.clear();
            for &b in &nbr[nbr_ptr[n as usize]..nbr_ptr[n as usize + 1]] {
                for c in 0..2 {
                    let e = eq[2 * b as usize + c];
                    if e != NONE {
                        rows.push(e as usize);
                    }
                }
            }
            rows.sort_unstable();
            row_idx.extend_from_slice(&rows);
            col_ptr.push(row_idx.len());
        }
        let mut scatter = vec![NONE; 36 * triangles.len()];
        for (t, tri) in triangles.iter().enumerate() {
            for a in 0..6 {
                let ra = eq[2 * tri[a / 2] as usize + a % 2];
                if ra == NONE {
                    continue;
                }
                for b in 0..6 {
                    let cb = eq[2 * tri[b / 2] as usize + b % 2];
                    if cb == NONE {
                        continue;
                    }
                    let (lo, hi) = (col_ptr[cb as usize], col_ptr[cb as usize + 1]);
                    let pos = row_idx[lo..hi]
                        .binary_search(&(ra as usize))
                        .expect("pattern holds every element entry");
                    scatter[36 * t + 6 * a + b] = (lo + pos) as u32;
                }
            }
        }
        Pattern::finish(n_eq, col_ptr, row_idx, scatter)
    }

    /// The pattern of the CSC structure `col_ptr`, `row_idx` (rows sorted in
    /// each column) with the element scatter map `scatter`.
    fn finish(n_eq: usize, col_ptr: Vec<usize>, row_idx: Vec<usize>, scatter: Vec<u32>) -> Pattern {
        let mut diag = vec![0u32; n_eq];
        for (c, d) in diag.iter_mut().enumerate() {
            let (lo, hi) = (col_ptr[c], col_ptr[c + 1]);
            *d = (lo + row_idx[lo..hi].binary_search(&c).expect("diagonal present")) as u32;
        }
        let symbolic = SymbolicSparseColMat::new_checked(n_eq, n_eq, col_ptr, None, row_idx);
        Pattern {
            n_eq,
            symbolic: Arc::new(symbolic),
            scatter,
            diag,
        }
    }

    /// Number of equations.
    pub fn n_eq(&self) -> usize {
        self.n_eq
    }

    /// Number of stored entries (both triangles).
    pub fn nnz(&self) -> usize {
        self.symbolic.row_idx().len()
    }

    /// Symbolic CSC structure.
    pub fn symbolic(&self) -> &SymbolicSparseColMat<usize> {
        &self.symbolic
    }

    /// The symbolic CSC structure, shared.
    pub fn symbolic_shared(&self) -> Arc<SymbolicSparseColMat<usize>> {
        Arc::clone(&self.symbolic)
    }

    /// Value index of each diagonal entry.
    pub fn diag(&self) -> &[u32] {
        &self.diag
    }

    /// Scatter indices of element `t` (row-major 6x6 local entries).
    #[inline]
    pub fn scatter(&self, t: usize) -> &[u32] {
        &self.scatter[36 * t..36 * t + 36]
    }

    /// Adds the 6x6 element matrix `ke` of element `t` into `values`.
    #[inline]
    pub fn add_element(&self, values: &mut [f64], t: usize, ke: &[[f64; 6]; 6]) {
        let s = self.scatter(t);
        for a in 0..6 {
            for b in 0..6 {
                let idx = s[6 * a + b];
                if idx != NONE {
                    values[idx as usize] += ke[a][b];
                }
            }
        }
    }

    /// The value index of the entry (row equation `row`, column equation
    /// `col`), or [`NONE`] when the pattern does not hold it.
    #[inline]
    pub fn slot(&self, row: u32, col: u32) -> u32 {
        let cp = self.symbolic.col_ptr();
        let (lo, hi) = (cp[col as usize], cp[col as usize + 1]);
        match self.symbolic.row_idx()[lo..hi].binary_search(&(row as usize)) {
            Ok(pos) => (lo + pos) as u32,
            Err(_) => NONE,
        }
    }

    /// View of the matrix with the given values.
    pub fn matrix<'a>(&'a self, values: &'a [f64]) -> SparseColMatRef<'a, usize, f64> {
        SparseColMatRef::new(self.symbolic.rb(), values)
    }
}

use faer::reborrow::Reborrow;

/// Whether the free dofs of `eq` are numbered in dof order (`eq[d]`
/// increasing over the dofs `d` with an equation).
fn numbered_in_dof_order(eq: &[u32]) -> bool {
    let mut last: Option<u32> = None;
    for &e in eq {
        if e != NONE {
            if last.is_some_and(|l| e <= l) {
                return false;
            }
            last = Some(e);
        }
    }
    true
}

/// The sorted neighbour lists of the nodes, two nodes being neighbours when
/// they are in one of `groups` (the triangles, or the F-bar patch sets; each
/// node its own neighbour when it is in a group, none otherwise), CSR: the
/// neighbours of `n` are `nbr[ptr[n]..ptr[n + 1]]`.
fn node_neighbours<G: AsRef<[u32]>>(groups: impl Iterator<Item = G> + Clone, n_nodes: usize) -> (Vec<usize>, Vec<u32>) {
    let mut count = vec![0usize; n_nodes + 1];
    for g in groups.clone() {
        let g = g.as_ref();
        for &a in g {
            count[a as usize + 1] += g.len();
        }
    }
    for i in 0..n_nodes {
        count[i + 1] += count[i];
    }
    let mut fill = count.clone();
    let mut adj = vec![0u32; count[n_nodes]];
    for g in groups {
        let g = g.as_ref();
        for &a in g {
            let f = &mut fill[a as usize];
            adj[*f..*f + g.len()].copy_from_slice(g);
            *f += g.len();
        }
    }
    let mut ptr = vec![0usize; n_nodes + 1];
    let mut nbr: Vec<u32> = Vec::with_capacity(adj.len() / 2);
    for n in 0..n_nodes {
        let s = &mut adj[count[n]..count[n + 1]];
        s.sort_unstable();
        let mut last = NONE;
        for &b in s.iter() {
            if b != last {
                nbr.push(b);
                last = b;
            }
        }
        ptr[n + 1] = nbr.len();
    }
    (ptr, nbr)
}

/// The patch set `S_e` of every triangle: the nodes of the triangles that
/// share a node with it (its own included), sorted.
pub fn patch_sets(triangles: &[[u32; 3]], n_nodes: usize) -> impl Iterator<Item = Vec<u32>> + Clone + '_ {
    let mut ptr = vec![0usize; n_nodes + 1];
    for t in triangles {
        for &a in t {
            ptr[a as usize + 1] += 1;
        }
    }
    for i in 0..n_nodes {
        ptr[i + 1] += ptr[i];
    }
    let mut fill = ptr.clone();
    let mut around = vec![0u32; ptr[n_nodes]];
    for (e, t) in triangles.iter().enumerate() {
        for &a in t {
            around[fill[a as usize]] = e as u32;
            fill[a as usize] += 1;
        }
    }
    let (ptr, around) = (std::rc::Rc::new(ptr), std::rc::Rc::new(around));
    triangles.iter().map(move |t| {
        let mut set = Vec::with_capacity(16);
        for &a in t {
            for &f in &around[ptr[a as usize]..ptr[a as usize + 1]] {
                set.extend_from_slice(&triangles[f as usize]);
            }
        }
        set.sort_unstable();
        set.dedup();
        set
    })
}

/// Sparse matrix-vector product `y = A x` for a pattern + values.
pub fn spmv(p: &Pattern, values: &[f64], x: &[f64], y: &mut [f64]) {
    y.iter_mut().for_each(|v| *v = 0.0);
    let cp = p.symbolic.col_ptr();
    let ri = p.symbolic.row_idx();
    for c in 0..p.n_eq {
        let xc = x[c];
        for k in cp[c]..cp[c + 1] {
            y[ri[k]] += values[k] * xc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pattern of a numbering in dof order (built without sorting or
    /// searching) is the one of the general construction, entry for entry:
    /// a jittered grid's Delaunay-like triangles in shuffled order, random
    /// prescribed dofs (both, one or no component of a node), a node in no
    /// triangle.
    #[test]
    fn ordered_numbering_gives_the_general_pattern() {
        let mut seed = 7u64;
        let mut next = |m: u64| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 33) % m
        };
        for &(nx, ny) in &[(2u32, 2u32), (5, 4), (13, 9)] {
            let id = |i: u32, j: u32| j * nx + i;
            let mut tris = Vec::new();
            for j in 0..ny - 1 {
                for i in 0..nx - 1 {
                    if next(2) == 0 {
                        tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                        tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
                    } else {
                        tris.push([id(i, j), id(i + 1, j), id(i, j + 1)]);
                        tris.push([id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
                    }
                }
            }
            for k in (1..tris.len()).rev() {
                let m = next(k as u64 + 1) as usize;
                tris.swap(k, m);
            }
            let n_nodes = (nx * ny + 1) as usize; // the last node is in no triangle
            let mut eq = vec![NONE; 2 * n_nodes];
            let mut n_eq = 0;
            for (dof, e) in eq.iter_mut().enumerate().take(2 * n_nodes - 2) {
                if dof < 2 || next(4) != 0 {
                    *e = n_eq as u32;
                    n_eq += 1;
                }
            }
            assert!(numbered_in_dof_order(&eq));
            let fast = Pattern::new(&tris, &eq, n_eq);
            let general = Pattern::build(&tris, tris.iter().map(|t| t.to_vec()), &eq, n_eq);
            assert_eq!(fast.symbolic().col_ptr(), general.symbolic().col_ptr());
            assert_eq!(fast.symbolic().row_idx(), general.symbolic().row_idx());
            assert_eq!(fast.scatter, general.scatter);
            assert_eq!(fast.diag, general.diag);
            assert!(fast.scatter.contains(&NONE) && fast.scatter.iter().any(|&s| s != NONE));
        }
        // A numbering out of dof order takes the general construction.
        assert!(!numbered_in_dof_order(&[1, 0]));
        assert!(!numbered_in_dof_order(&[0, NONE, 0]));
        assert!(numbered_in_dof_order(&[NONE, 0, NONE, 3]));
    }

    /// Dense reference assembly equals the sparse one (random element matrices).
    #[test]
    #[allow(clippy::needless_range_loop)] // dense reference with the indices of the element matrices
    fn scatter_matches_dense_assembly() {
        // 3x3 grid of nodes, 8 triangles; node 0 fully fixed, node 4 x fixed,
        // node 9 (isolated) has no triangle.
        let nx = 3;
        let id = |i: u32, j: u32| j * nx + i;
        let mut tris = Vec::new();
        for j in 0..2 {
            for i in 0..2 {
                tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        let n_nodes = 10usize;
        let mut eq = vec![NONE; 2 * n_nodes];
        let mut n_eq = 0;
        for dof in 0..18 {
            if dof == 0 || dof == 1 || dof == 8 {
                continue;
            }
            eq[dof] = n_eq as u32;
            n_eq += 1;
        }
        let p = Pattern::new(&tris, &eq, n_eq);
        let mut vals = vec![0.0; p.nnz()];
        let mut dense = vec![vec![0.0; n_eq]; n_eq];
        let mut seed = 1u64;
        for (t, tri) in tris.iter().enumerate() {
            let mut ke = [[0.0; 6]; 6];
            for a in 0..6 {
                for b in 0..6 {
                    seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
                    ke[a][b] = (seed >> 40) as f64;
                }
            }
            p.add_element(&mut vals, t, &ke);
            for a in 0..6 {
                for b in 0..6 {
                    let (ra, cb) = (eq[2 * tri[a / 2] as usize + a % 2], eq[2 * tri[b / 2] as usize + b % 2]);
                    if ra != NONE && cb != NONE {
                        dense[ra as usize][cb as usize] += ke[a][b];
                    }
                }
            }
        }
        let m = p.matrix(&vals);
        let sym = m.symbolic();
        let mut seen = 0.0;
        for c in 0..n_eq {
            let rows = sym.row_idx_of_col_raw(c);
            assert!(rows.windows(2).all(|w| w[0] < w[1]));
            for (k, &r) in rows.iter().enumerate() {
                let v = m.val_of_col(c)[k];
                assert_eq!(v, dense[r][c]);
                seen += v;
            }
        }
        let total: f64 = dense.iter().flatten().sum();
        assert_eq!(seen, total);
        // Diagonal slots.
        for c in 0..n_eq {
            assert_eq!(vals[p.diag()[c] as usize], dense[c][c]);
        }
        // spmv agrees with the dense product.
        let x: Vec<f64> = (0..n_eq).map(|i| i as f64 - 3.0).collect();
        let mut y = vec![0.0; n_eq];
        spmv(&p, &vals, &x, &mut y);
        for r in 0..n_eq {
            let d: f64 = (0..n_eq).map(|c| dense[r][c] * x[c]).sum();
            assert_eq!(y[r], d);
        }
    }
}
