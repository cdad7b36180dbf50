#!/usr/bin/python3
"""DOLFINx + PETSc + MUMPS Cholesky peer for benches/solve.rs (run by scripts/bench_solve.sh).

Runs with the system Python that Debian's python3-dolfinx is built for
(`make bench-deps` installs it with apt). The same problem as the Rust bench
and the scikit-fem peer (scripts/bench_solve_peer.py), read from the files
the bench writes with `--write DIR`:

* DIR/points.f64     little-endian f64 pairs (pfem's nodes)
* DIR/triangles.u32  little-endian u32 triples (pfem's triangles)
* DIR/u_ours.f64     pfem's converged displacement, for the check
* DIR/reaction.f64   pfem's reaction of the top row (y), for the check

The mesh is pfem's own: `dolfinx.mesh.create_mesh` on these points and
triangles (DOLFINx renumbers them; the displacement is matched back to pfem's
nodes by their coordinates). P1 vector Lagrange with one quadrature point
(degree 1), the energy of docs/method.md §4 in UFL

    W = mu/2 (tr C + 1 - 3) + lambda/4 (J^2 - 1) - lambda/2 ln J - mu ln J,

residual and tangent by `ufl.derivative`. Newton as pfem's (and the
scikit-fem peer's): the first solve is the tangent predictor (the Dirichlet
increment enters through `apply_lifting`), then full Newton steps halved
while `||R_free||` grows, stopping at `||R_free|| <= 1e-10 ||R|| + 1e-14
(mu + lambda) sqrt(area)`. Linear systems: PETSc KSP `preonly`, PC
`cholesky`, `mumps` (the matrix flagged SPD: MUMPS SYM=1, LL^T without
pivoting, as pfem's LL^T); the symbolic analysis is done at the first solve
and reused (PETSc refactors numerically when only the values change).

Prints one line `dolfinx nodes=.. iter=.. asm=.. fact=.. solve=.. step=..
its=.. check=.. reaction=.. rcheck=.. ordering=..`: `iter` = one Newton
iteration at the converged state (assembly of the tangent and the residual
with the boundary conditions + MUMPS numeric factorisation + solve), median
of the runs; `fact` the KSP setup (numeric Cholesky), `solve` the
triangular solves; `step` the whole load step from the mesh arrays.
"""
import sys
import time

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc as fpetsc
import ufl
from dolfinx import fem, mesh as dmesh

MU, LAM = 925.0, 2160.0
STRETCH = 0.1
TOL_REL = 1e-10


def build(pts, tris):
    domain = ufl.Mesh(ufl.VectorElement("Lagrange", "triangle", 1))
    msh = dmesh.create_mesh(MPI.COMM_SELF, tris.astype(np.int64), pts, domain)
    V = fem.VectorFunctionSpace(msh, ("Lagrange", 1))
    u = fem.Function(V)
    v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
    F = ufl.Identity(2) + ufl.grad(u)
    C = F.T * F
    J = ufl.det(F)
    W = MU / 2 * (ufl.tr(C) + 1 - 3) + LAM / 4 * (J**2 - 1) - LAM / 2 * ufl.ln(J) - MU * ufl.ln(J)
    dx = ufl.dx(metadata={"quadrature_degree": 1})
    Pi = W * dx
    R = ufl.derivative(Pi, u, v)
    K = ufl.derivative(R, u, du)
    # Dofs at pfem's nodes, by coordinates (exact: same doubles).
    xd = V.tabulate_dof_coordinates()[:, :2]
    key = lambda a: np.round(a * 1e12).astype(np.int64)
    order_d = np.lexsort(key(xd).T[::-1])
    order_p = np.lexsort(key(pts).T[::-1])
    assert np.array_equal(key(xd)[order_d], key(pts)[order_p]), "DOLFINx nodes are not pfem's"
    node_of_dof = np.empty(len(xd), dtype=np.int64)
    node_of_dof[order_d] = order_p  # dof block i sits at pfem node node_of_dof[i]
    ymax = pts[:, 1].max()
    # Boundary conditions on the components (sub-spaces: their dofs are the
    # parent's unrolled indices; a blocked space's own dofs would be blocks).
    verts = lambda marker: dmesh.locate_entities_boundary(msh, 0, marker)
    bottom = verts(lambda x: np.isclose(x[1], 0.0, rtol=0, atol=1e-14))
    top = verts(lambda x: np.isclose(x[1], ymax, rtol=0, atol=1e-14))
    corner = verts(lambda x: np.isclose(x[0], 0.0, rtol=0, atol=1e-14) & np.isclose(x[1], 0.0, rtol=0, atol=1e-14))
    dofs = lambda c, v: fem.locate_dofs_topological(V.sub(c), 0, v)
    sets = [(dofs(1, bottom), 1, 0.0), (dofs(0, corner), 0, 0.0), (dofs(0, top), 0, 0.0), (dofs(1, top), 1, STRETCH * ymax)]
    bcs = [fem.dirichletbc(PETSc.ScalarType(val), d, V.sub(c)) for d, c, val in sets]
    bc_dofs = np.unique(np.concatenate([d for d, _, _ in sets]))
    assert len(sets[0][0]) == len(sets[2][0]) == int(round(np.sqrt(len(pts)))) and len(sets[1][0]) == 1
    e1, e2 = pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    return dict(
        V=V, u=u, Rf=fem.form(R), Kf=fem.form(K), bcs=bcs, bc_dofs=bc_dofs, node_of_dof=node_of_dof,
        top_y=sets[3][0], tol_abs=1e-14 * (MU + LAM) * np.sqrt(area),
    )


class Newton:
    """pfem's Newton on DOLFINx forms, MUMPS Cholesky for the linear systems."""

    def __init__(self, pb):
        self.pb = pb
        self.A = fpetsc.create_matrix(pb["Kf"])
        self.A.setOption(PETSc.Mat.Option.SPD, True)
        self.b = fpetsc.create_vector(pb["Rf"])
        self.r = fpetsc.create_vector(pb["Rf"])
        self.dx = self.b.duplicate()
        ksp = PETSc.KSP().create(MPI.COMM_SELF)
        ksp.setOperators(self.A)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("cholesky")
        pc.setFactorSolverType("mumps")
        ksp.setFromOptions()
        self.ksp = ksp
        self.free = np.setdiff1d(np.arange(len(pb["u"].x.array)), pb["bc_dofs"])

    def residual(self):
        """Full internal force vector R(u) (no boundary conditions)."""
        self.r.zeroEntries()
        fpetsc.assemble_vector(self.r, self.pb["Rf"])
        return self.r.array.copy()

    def linear_system(self):
        """K with the Dirichlet rows/columns; b = -R lifted to the increment g - u."""
        pb = self.pb
        self.A.zeroEntries()
        fpetsc.assemble_matrix(self.A, pb["Kf"], bcs=pb["bcs"])
        self.A.assemble()
        self.b.zeroEntries()
        fpetsc.assemble_vector(self.b, pb["Rf"])
        fpetsc.apply_lifting(self.b, [pb["Kf"]], bcs=[pb["bcs"]], x0=[pb["u"].vector], scale=-1.0)
        fpetsc.set_bc(self.b, pb["bcs"], pb["u"].vector, -1.0)
        self.b.scale(-1.0)

    def solve(self, tm=None):
        t0 = time.perf_counter()
        self.linear_system()
        t1 = time.perf_counter()
        self.ksp.getPC().setUp()  # numeric Cholesky (analysis only at the first call)
        t2 = time.perf_counter()
        self.ksp.solve(self.b, self.dx)
        t3 = time.perf_counter()
        if tm is not None:
            tm["asm"].append(t1 - t0)
            tm["fact"].append(t2 - t1)
            tm["solve"].append(t3 - t2)
            tm["iter"].append(t3 - t0)
        return self.dx.array.copy()

    def step(self, max_it=30):
        u = self.pb["u"]
        u.x.array[:] = 0.0
        u.x.array[:] += self.solve()  # tangent predictor: u = g on the Dirichlet dofs
        solves = 1
        R = self.residual()
        while True:
            rn = np.linalg.norm(R[self.free])
            tol = TOL_REL * np.linalg.norm(R) + self.pb["tol_abs"]
            if rn <= tol:
                break
            if solves > max_it:
                raise RuntimeError("dolfinx peer: no convergence")
            du = self.solve()
            solves += 1
            u0 = u.x.array.copy()
            s, best = 1.0, None
            for _ in range(11):
                u.x.array[:] = u0 + s * du
                Rt = self.residual()
                rt = np.linalg.norm(Rt[self.free])
                if np.isfinite(rt) and (best is None or rt < best[0]):
                    best = (rt, u.x.array.copy(), Rt)
                if np.isfinite(rt) and rt <= rn:
                    break
                s *= 0.5
            if best is None:
                raise RuntimeError("dolfinx peer: no admissible trial state")
            _, ub, R = best
            u.x.array[:] = ub
        return solves, R


def mumps_sym(ksp):
    """MUMPS' SYM parameter as KSPView reports it (1: SPD, 2: symmetric indefinite)."""
    import os
    import tempfile

    with tempfile.TemporaryDirectory() as td:
        path = os.path.join(td, "ksp.txt")
        viewer = PETSc.Viewer().createASCII(path, comm=MPI.COMM_SELF)
        viewer.pushFormat(PETSc.Viewer.Format.ASCII_INFO_DETAIL)
        ksp.view(viewer)
        viewer.destroy()
        text = open(path).read()
    for line in text.splitlines():
        if "SYM (matrix type)" in line:
            return int(line.split(":")[-1])
    raise RuntimeError("KSPView shows no MUMPS SYM: is the solver MUMPS?\n" + text)


def main():
    d, runs = sys.argv[1], int(sys.argv[2])
    pts = np.fromfile(f"{d}/points.f64", dtype="<f8").reshape(-1, 2)
    tris = np.fromfile(f"{d}/triangles.u32", dtype="<u4").reshape(-1, 3)
    u_ours = np.fromfile(f"{d}/u_ours.f64", dtype="<f8").reshape(-1, 2)
    reaction_ours = float(np.fromfile(f"{d}/reaction.f64", dtype="<f8")[0])
    steps = []
    for _ in range(runs):
        t0 = time.perf_counter()
        pb = build(pts, tris)
        nw = Newton(pb)
        its, R = nw.step()
        steps.append(time.perf_counter() - t0)
    u = pb["u"].x.array.reshape(-1, 2)
    u_peer = np.empty_like(u_ours)
    u_peer[pb["node_of_dof"]] = u
    check = np.abs(u_peer - u_ours).max() / np.abs(u_ours).max()
    reaction = R[pb["top_y"]].sum()
    rcheck = abs(reaction - reaction_ours) / abs(reaction_ours)
    # One Newton iteration at the converged state (the increment is 0 on the Dirichlet dofs).
    tm = {"asm": [], "fact": [], "solve": [], "iter": []}
    for _ in range(max(runs, 3)):
        du = nw.solve(tm)
    assert np.all(np.isfinite(du))
    F = nw.ksp.getPC().getFactorMatrix()
    ordering = {0: "amd", 1: "user", 2: "amf", 3: "scotch", 4: "pord", 5: "metis", 6: "qamd"}.get(
        F.getMumpsInfog(7), str(F.getMumpsInfog(7)))
    med = lambda v: float(np.median(v))
    print(
        f"dolfinx nodes={len(pts)} eqs={len(nw.free)} runs={runs} iter={med(tm['iter']):.6f} "
        f"asm={med(tm['asm']):.6f} fact={med(tm['fact']):.6f} solve={med(tm['solve']):.6f} "
        f"step={med(steps):.6f} its={its} check={check:.3e} reaction={reaction:.17e} rcheck={rcheck:.3e} "
        f"solver={nw.ksp.getPC().getType()}/{nw.ksp.getPC().getFactorSolverType()} "
        f"mumps_sym={mumps_sym(nw.ksp)} ordering={ordering} "
        f"nnzL={F.getMumpsInfog(29)} dolfinx={dolfinx.__version__} petsc={'.'.join(map(str, PETSc.Sys.getVersion()))}"
    )


if __name__ == "__main__":
    main()
