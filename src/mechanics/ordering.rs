//! The fill-reducing ordering of the stiffness matrix: nested dissection of
//! the mesh's node graph ([docs/method.md §4.4](../../../docs/method.md)).
//!
//! A sparse Cholesky factor `L` of `P K P^T` has nonzeros where eliminating
//! the unknowns in the order `P` creates them (fill). On a 2D mesh of `N`
//! nodes, nested dissection (George 1973) bounds the factor at
//! `O(N log N)` entries and `O(N^1.5)` flops: split the graph by a small
//! vertex separator `S` into two parts `A`, `B` with no edge between them,
//! order `A`, then `B` (recursively, the same way), then `S`. The blocks
//! `L_AB` stay zero, so the fill is confined to each part and the separators'
//! dense blocks (`|S| ~ sqrt N` on a 2D mesh).
//!
//! The separators here come from the graph alone (no coordinates: the
//! ordering is a function of the triangles and the equation numbering only,
//! so a `pfem run` that keeps its factorisation cache across steps and a
//! staged `pfem solve` that starts a fresh one order the same matrix the same
//! way, and get the same bits). For a connected part: a pseudo-peripheral
//! node `r` (George & Liu 1979: repeat a breadth-first search from a node of
//! the last level of smallest degree while the eccentricity grows), its
//! breadth-first levels `L_0, L_1, ..`; every level `L_k` separates the
//! levels before it from those after it. The separator is the smallest
//! level that leaves at least a third of the part on each side (ties: the
//! most balanced), thinned by moving each of its nodes that has no neighbour
//! in `L_{k+1}` to the near side. Parts that are not connected are ordered
//! one component after the other, without a separator; parts of at most
//! [`LEAF`] nodes are ordered by reverse Cuthill-McKee (the breadth-first
//! order from the pseudo-peripheral node, reversed).
//!
//! The graph is the one of the nodes that have at least one equation, with an
//! edge between two nodes of a triangle (a node with equations in no
//! triangle is a component of its own); a node's equations are numbered
//! together (x before y), so the matrix's 2x2 blocks stay whole and the
//! supernodes of the factor are at least that wide.
//!
//! Everything is deterministic (no hashing, no randomness, no threads).

/// Parts of at most this many nodes are not dissected further.
pub const LEAF: usize = 8;

/// The equation permutation of nested dissection: `perm[new] = old`, a
/// permutation of `0..n_eq` for the equation numbering `eq` (`eq[2 v + c]`
/// the equation of component `c` of node `v`, or
/// [`crate::mechanics::assembly::NONE`]) of the mesh `triangles`.
pub fn nested_dissection(triangles: &[[u32; 3]], eq: &[u32], n_eq: usize) -> Vec<usize> {
    let order = node_order(&NodeGraph::new(triangles, eq));
    equations_of(order.into_iter().map(|v| v as usize), eq, n_eq)
}

/// The equation permutation (`perm[new] = old`) of mesh nodes eliminated in
/// the order `nodes`: each node's equations together, x before y (`nodes`
/// lists every node with an equation once).
pub fn equations_of(nodes: impl Iterator<Item = usize>, eq: &[u32], n_eq: usize) -> Vec<usize> {
    let mut perm = Vec::with_capacity(n_eq);
    for node in nodes {
        for c in 0..2 {
            let e = eq[2 * node + c];
            if e != crate::mechanics::assembly::NONE {
                perm.push(e as usize);
            }
        }
    }
    debug_assert_eq!(perm.len(), n_eq);
    perm
}

/// The equation permutation of faer's approximate minimum degree run on the
/// node graph instead of the equation graph: `perm[new] = old`, both
/// equations of a node together (x before y), nodes in AMD's order
/// rearranged into a postorder of its elimination tree ([`postorder`]: the
/// same fill).
///
/// The equation graph of a 2D mesh is the node graph with every vertex
/// doubled into a clique of two indistinguishable vertices, so AMD finds
/// the same kind of order on either; on the node graph it works on a
/// quarter of the entries. Deterministic: a function of the triangles and
/// the numbering only (like [`nested_dissection`]).
pub fn node_amd(triangles: &[[u32; 3]], eq: &[u32], n_eq: usize) -> Vec<usize> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::sparse::linalg::amd;
    let g = NodeGraph::new(triangles, eq);
    let nv = g.node.len();
    let rows: Vec<usize> = g.adj.iter().map(|&w| w as usize).collect();
    let a = faer::sparse::SymbolicSparseColMatRef::new_checked(nv, nv, &g.start, None, &rows);
    let (mut order, mut inv) = (vec![0usize; nv], vec![0usize; nv]);
    let mut mem = MemBuffer::new(amd::order_scratch::<usize>(nv, rows.len()));
    amd::order(
        &mut order,
        &mut inv,
        a,
        amd::Control::default(),
        MemStack::new(&mut mem),
    )
    .expect("AMD of a valid symmetric pattern");
    // AMD's order is not a postorder of this graph's elimination tree; faer
    // groups only consecutive columns into supernodes (measured: the clamped
    // block's factorisation 1.25x slower without it).
    let order = postorder(&g, &order.iter().map(|&v| v as u32).collect::<Vec<_>>());
    equations_of(order.into_iter().map(|v| g.node[v as usize] as usize), eq, n_eq)
}

/// The equation permutation of METIS' multilevel nested dissection
/// (`METIS_NodeND`, Karypis & Kumar 1998) of the node graph: `perm[new] =
/// old`, both equations of a node together (x before y), nodes in METIS'
/// elimination order.
///
/// METIS coarsens the graph by heavy-edge matching, bisects the coarsest
/// graph, and refines the vertex separator on the way back up with
/// Fiduccia-Mattheyses moves, at every level of the dissection; its
/// separators are smaller and better balanced than the breadth-first
/// levels of [`nested_dissection`]. Each vertex weighs its number of
/// equations (1 or 2), so a separator is balanced by equations, not nodes.
/// METIS' options are its defaults (random seed fixed at its default), and
/// the calls are serialised (METIS' random generator is global), so the
/// order is a function of the graph only: deterministic, and the same for
/// every thread count. The order is then rearranged into a postorder of its
/// elimination tree ([`postorder`]), as CHOLMOD does with METIS' orders.
/// The vendored METIS 5.1 of `metis-sys` (32-bit indices) is compiled with
/// the crate; no system library is needed.
pub fn node_metis(triangles: &[[u32; 3]], eq: &[u32], n_eq: usize) -> Vec<usize> {
    use metis_sys::{idx_t, METIS_NodeND, METIS_SetDefaultOptions, METIS_NOPTIONS};
    let g = NodeGraph::new(triangles, eq);
    let nv = g.node.len();
    let mut order: Vec<u32> = (0..nv as u32).collect();
    // METIS needs at least one edge; a graph without any keeps the node order.
    if nv > 1 && !g.adj.is_empty() {
        let idx = |x: usize| idx_t::try_from(x).expect("node graph larger than METIS' 32-bit indices");
        let mut n = idx(nv);
        let mut xadj: Vec<idx_t> = g.start.iter().map(|&s| idx(s)).collect();
        let mut adjncy: Vec<idx_t> = g.adj.iter().map(|&w| idx(w as usize)).collect();
        let mut vwgt: Vec<idx_t> = g
            .node
            .iter()
            .map(|&v| {
                (0..2)
                    .filter(|&c| eq[2 * v as usize + c] != crate::mechanics::assembly::NONE)
                    .count() as idx_t
            })
            .collect();
        let mut options = [0 as idx_t; METIS_NOPTIONS as usize];
        let (mut perm, mut iperm) = (vec![0 as idx_t; nv], vec![0 as idx_t; nv]);
        // METIS keeps its random generator in global state (reseeded at the
        // start of every call): one call at a time, or two threads' calls
        // interleave their random numbers and the order is no longer a
        // function of the graph.
        static METIS: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _one_at_a_time = METIS.lock().unwrap_or_else(|e| e.into_inner());
        // SAFETY: the arrays have the lengths METIS_NodeND reads and writes
        // (xadj nv + 1, adjncy xadj[nv], vwgt, perm and iperm nv, options
        // METIS_NOPTIONS); the graph is symmetric without self loops
        // (NodeGraph::new), as METIS requires; METIS keeps no pointer; the
        // lock above serialises the calls.
        let rc = unsafe {
            METIS_SetDefaultOptions(options.as_mut_ptr());
            METIS_NodeND(
                &mut n,
                xadj.as_mut_ptr(),
                adjncy.as_mut_ptr(),
                vwgt.as_mut_ptr(),
                options.as_mut_ptr(),
                perm.as_mut_ptr(),
                iperm.as_mut_ptr(),
            )
        };
        assert_eq!(
            rc,
            metis_sys::rstatus_et_METIS_OK,
            "METIS_NodeND failed ({rc}) on a valid node graph"
        );
        order = postorder(&g, &perm.iter().map(|&v| v as u32).collect::<Vec<_>>());
    }
    equations_of(order.into_iter().map(|v| g.node[v as usize] as usize), eq, n_eq)
}

/// `order` (graph vertices in elimination order) rearranged into a
/// postorder of its elimination tree: the same fill and flops, and the
/// columns of every fundamental supernode consecutive.
///
/// The elimination tree of `P A P^T` (Liu 1986): the parent of `j` is the
/// smallest `k > j` with `L_kj != 0`. Built by Liu's algorithm, for each `k`
/// in order and each neighbour `i` of `k` eliminated before it, the root of
/// `i`'s current subtree (found through path-compressed `ancestor` links)
/// becomes a child of `k`. Any topological order of the tree (children
/// before parents) gives the same factor up to a symmetric permutation
/// (Liu 1990, "The role of elimination trees in sparse factorization");
/// the depth-first postorder (children in their elimination order) also
/// puts every subtree's columns together, which is what a supernodal
/// factorisation needs: faer groups *consecutive* columns into supernodes
/// and does not reorder them itself. Deterministic.
pub fn postorder(g: &NodeGraph, order: &[u32]) -> Vec<u32> {
    const NONE: u32 = u32::MAX;
    let n = order.len();
    let mut pos = vec![NONE; g.node.len()];
    for (k, &v) in order.iter().enumerate() {
        pos[v as usize] = k as u32;
    }
    let (mut parent, mut ancestor) = (vec![NONE; n], vec![NONE; n]);
    for (k, &v) in order.iter().enumerate() {
        for &w in g.neighbours(v) {
            let mut i = pos[w as usize];
            if i == NONE || i as usize >= k {
                continue;
            }
            // Climb to the root of i's subtree, compressing the path to k.
            while ancestor[i as usize] != NONE && ancestor[i as usize] != k as u32 {
                let next = ancestor[i as usize];
                ancestor[i as usize] = k as u32;
                i = next;
            }
            if ancestor[i as usize] == NONE {
                ancestor[i as usize] = k as u32;
                parent[i as usize] = k as u32;
            }
        }
    }
    // Children lists in elimination order (head/next, filled backwards).
    let (mut head, mut next) = (vec![NONE; n], vec![NONE; n]);
    for j in (0..n).rev() {
        let p = parent[j];
        if p != NONE {
            next[j] = head[p as usize];
            head[p as usize] = j as u32;
        }
    }
    let mut out = Vec::with_capacity(n);
    let mut stack = Vec::new();
    for root in (0..n).filter(|&j| parent[j] == NONE) {
        stack.push(root as u32);
        while let Some(&j) = stack.last() {
            let c = head[j as usize];
            if c == NONE {
                stack.pop();
                out.push(order[j as usize]);
            } else {
                head[j as usize] = next[c as usize];
                stack.push(c);
            }
        }
    }
    debug_assert_eq!(out.len(), n);
    out
}

/// The node graph of the nodes with equations: compressed adjacency lists,
/// sorted, without self loops.
pub struct NodeGraph {
    /// Mesh node of each graph vertex.
    pub node: Vec<u32>,
    /// `adj[start[v]..start[v + 1]]` are the neighbours of vertex `v`.
    pub start: Vec<usize>,
    /// Neighbour lists.
    pub adj: Vec<u32>,
}

impl NodeGraph {
    /// The graph of `triangles` restricted to the nodes with an equation in
    /// `eq`.
    pub fn new(triangles: &[[u32; 3]], eq: &[u32]) -> NodeGraph {
        use crate::mechanics::assembly::NONE;
        let n_nodes = eq.len() / 2;
        let mut vertex = vec![u32::MAX; n_nodes];
        let mut node = Vec::new();
        for v in 0..n_nodes {
            if eq[2 * v] != NONE || eq[2 * v + 1] != NONE {
                vertex[v] = node.len() as u32;
                node.push(v as u32);
            }
        }
        let nv = node.len();
        let mut deg = vec![0usize; nv + 1];
        let pairs = |f: &mut dyn FnMut(u32, u32)| {
            for t in triangles {
                for (a, b) in [(0, 1), (1, 2), (2, 0)] {
                    let (va, vb) = (vertex[t[a] as usize], vertex[t[b] as usize]);
                    if va != u32::MAX && vb != u32::MAX && va != vb {
                        f(va, vb);
                        f(vb, va);
                    }
                }
            }
        };
        pairs(&mut |a, _| deg[a as usize + 1] += 1);
        for v in 0..nv {
            deg[v + 1] += deg[v];
        }
        let mut fill = deg.clone();
        let mut adj = vec![0u32; deg[nv]];
        pairs(&mut |a, b| {
            adj[fill[a as usize]] = b;
            fill[a as usize] += 1;
        });
        // Sort and deduplicate each list (an interior edge is in two triangles).
        let mut start = Vec::with_capacity(nv + 1);
        start.push(0);
        let mut out = 0;
        for v in 0..nv {
            let list = &mut adj[deg[v]..deg[v + 1]];
            list.sort_unstable();
            let mut last = u32::MAX;
            for i in deg[v]..deg[v + 1] {
                let w = adj[i];
                if w != last {
                    adj[out] = w;
                    out += 1;
                    last = w;
                }
            }
            start.push(out);
        }
        adj.truncate(out);
        NodeGraph { node, start, adj }
    }

    fn neighbours(&self, v: u32) -> &[u32] {
        &self.adj[self.start[v as usize]..self.start[v as usize + 1]]
    }
}

/// Work arrays of the dissection: `part[v]` is the label of the part vertex
/// `v` belongs to (only vertices with the current label are visited);
/// `level[v]` its breadth-first level in the last search.
struct Work<'g> {
    g: &'g NodeGraph,
    part: Vec<u32>,
    level: Vec<u32>,
    next_label: u32,
    order: Vec<u32>,
}

/// The mesh nodes in nested-dissection elimination order.
pub fn node_order(g: &NodeGraph) -> Vec<u32> {
    let nv = g.node.len();
    let mut w = Work {
        g,
        part: vec![0; nv],
        level: vec![u32::MAX; nv],
        next_label: 1,
        order: Vec::with_capacity(nv),
    };
    let all: Vec<u32> = (0..nv as u32).collect();
    w.dissect(all, 0);
    w.order.iter().map(|&v| g.node[v as usize]).collect()
}

impl Work<'_> {
    /// Breadth-first search from `root` inside the part `label`; returns the
    /// vertices in visiting order and the start of each level in it. Sets
    /// `level` of the visited vertices.
    fn bfs(&mut self, root: u32, label: u32) -> (Vec<u32>, Vec<usize>) {
        let mut seen = vec![root];
        let mut starts = vec![0usize];
        self.level[root as usize] = 0;
        // Mark visited by switching the label to a fresh one, restored below.
        let visiting = u32::MAX;
        self.part[root as usize] = visiting;
        let mut head = 0;
        let mut lev = 0u32;
        while head < seen.len() {
            let end = seen.len();
            for i in head..end {
                let v = seen[i];
                for &u in self.g.neighbours(v) {
                    if self.part[u as usize] == label {
                        self.part[u as usize] = visiting;
                        self.level[u as usize] = lev + 1;
                        seen.push(u);
                    }
                }
            }
            head = end;
            lev += 1;
            if seen.len() > end {
                starts.push(end);
            }
        }
        starts.push(seen.len());
        for &v in &seen {
            self.part[v as usize] = label;
        }
        (seen, starts)
    }

    /// Degree of `v` inside the part `label`.
    fn degree(&self, v: u32, label: u32) -> usize {
        self.g
            .neighbours(v)
            .iter()
            .filter(|&&u| self.part[u as usize] == label)
            .count()
    }

    /// A pseudo-peripheral vertex of the component of `start` and its
    /// breadth-first search.
    fn peripheral(&mut self, start: u32, label: u32) -> (Vec<u32>, Vec<usize>) {
        let mut root = start;
        let mut best = self.bfs(root, label);
        for _ in 0..8 {
            let (seen, starts) = &best;
            let last = &seen[starts[starts.len() - 2]..];
            let cand = *last
                .iter()
                .min_by_key(|&&v| (self.degree(v, label), v))
                .expect("a level is not empty");
            if cand == root {
                break;
            }
            let next = self.bfs(cand, label);
            if next.1.len() <= best.1.len() {
                // Eccentricity did not grow: keep `best` (its levels are set
                // again below, since the last search overwrote them).
                break;
            }
            root = cand;
            best = next;
        }
        // The levels of the vertices must be those of `best`.
        self.bfs(root, label)
    }

    /// Orders the vertices of `set` (all with label `label`), appending them
    /// to `order`: small sets as a leaf, else component by component.
    fn dissect(&mut self, set: Vec<u32>, label: u32) {
        if set.len() <= LEAF {
            self.leaf(set, label);
            return;
        }
        let (seen, starts) = self.peripheral(set[0], label);
        if seen.len() == set.len() {
            self.dissect_connected(seen, starts);
            return;
        }
        // Not connected: label every component apart, then order each (a
        // loop, so many small components do not nest the recursion).
        let mut components = Vec::new();
        for &s in &set {
            if self.part[s as usize] != label {
                continue;
            }
            let (comp, _) = self.bfs(s, label);
            let l = self.fresh();
            for &v in &comp {
                self.part[v as usize] = l;
            }
            components.push((comp, l));
        }
        for (comp, l) in components {
            if comp.len() <= LEAF {
                self.leaf(comp, l);
            } else {
                let (seen, starts) = self.peripheral(comp[0], l);
                self.dissect_connected(seen, starts);
            }
        }
    }

    /// Splits a connected part, given the breadth-first search `seen`,
    /// `starts` from a pseudo-peripheral vertex (its `level`s set), by a
    /// level: the part before, the part after, then the separator.
    fn dissect_connected(&mut self, seen: Vec<u32>, starts: Vec<usize>) {
        let n = seen.len();
        let n_levels = starts.len() - 1;
        if n_levels < 3 {
            let label = self.part[seen[0] as usize];
            self.leaf(seen, label);
            return;
        }
        // The separating level: smallest with a third of the part each side.
        let mut pick: Option<(usize, usize, usize)> = None; // (size, imbalance, k)
        for k in 1..n_levels - 1 {
            let size = starts[k + 1] - starts[k];
            let lo = starts[k];
            let hi = n - starts[k + 1];
            let imbalance = lo.abs_diff(hi);
            if 3 * lo.min(hi) < n - size {
                continue;
            }
            if pick.map_or(true, |p| (size, imbalance) < (p.0, p.1)) {
                pick = Some((size, imbalance, k));
            }
        }
        let k = pick.map_or_else(
            || {
                // No balanced level: the median one.
                (1..n_levels - 1)
                    .find(|&k| starts[k + 1] >= n / 2)
                    .unwrap_or(n_levels / 2)
            },
            |p| p.2,
        );
        let (lo_label, hi_label, sep_label) = (self.fresh(), self.fresh(), self.fresh());
        let mut sep = Vec::new();
        for &v in &seen {
            let l = self.level[v as usize] as usize;
            self.part[v as usize] = match l.cmp(&k) {
                std::cmp::Ordering::Less => lo_label,
                std::cmp::Ordering::Greater => hi_label,
                std::cmp::Ordering::Equal => {
                    sep.push(v);
                    sep_label
                }
            };
        }
        // Thin the separator: a node with no neighbour beyond it joins the
        // near side (it then touches only levels <= k).
        let mut kept = Vec::with_capacity(sep.len());
        for &v in &sep {
            let touches_hi = self.g.neighbours(v).iter().any(|&u| self.part[u as usize] == hi_label);
            if touches_hi {
                kept.push(v);
            } else {
                self.part[v as usize] = lo_label;
            }
        }
        let lo: Vec<u32> = seen
            .iter()
            .copied()
            .filter(|&v| self.part[v as usize] == lo_label)
            .collect();
        let hi: Vec<u32> = seen
            .iter()
            .copied()
            .filter(|&v| self.part[v as usize] == hi_label)
            .collect();
        self.dissect(lo, lo_label);
        self.dissect(hi, hi_label);
        self.order.extend_from_slice(&kept);
    }

    /// Reverse Cuthill-McKee order of a small part, component by component.
    fn leaf(&mut self, set: Vec<u32>, label: u32) {
        let mut placed = 0;
        let mut out = Vec::with_capacity(set.len());
        let done = self.fresh();
        for &s in &set {
            if self.part[s as usize] != label {
                continue;
            }
            let (seen, _) = self.peripheral(s, label);
            for &v in &seen {
                self.part[v as usize] = done;
            }
            placed += seen.len();
            out.extend(seen.iter().rev());
        }
        debug_assert_eq!(placed, set.len());
        self.order.extend_from_slice(&out);
    }

    fn fresh(&mut self) -> u32 {
        self.next_label += 1;
        assert!(self.next_label < u32::MAX - 1, "too many parts");
        self.next_label
    }
}
