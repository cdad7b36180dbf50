//! The F-bar triangle over nodal patches (`mechanics::fbar`, docs/method.md
//! §12.3): residual = energy gradient and stiffness = residual gradient by
//! central differences on a small random mesh (neo-Hooke and J2 with a
//! plastic history), the plain mode equals `element.rs`, and the locking
//! test: a thick cylinder, inner wall displaced, against Lamé's closed form
//! (nearly incompressible neo-Hooke) and the plastic limit pressure
//! (isochoric plastic flow), plain triangle against F-bar, with a minimal
//! Newton driver (faer sparse LU).

#![allow(clippy::needless_range_loop)] // dof loops follow the equations' indices

use std::collections::HashMap;

use crate::support::{grid, polar, MAT};
use faer::linalg::solvers::SolveCore;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, MatMut};
use pfem::mechanics::element;
use pfem::mechanics::fbar::{J2Field, Patches, PointMaterial, Volume};
use pfem::mechanics::material::NeoHooke;
use pfem::mechanics::plasticity::{History, J2};
use pfem::testing::Rng;
use pfem::{Mat2, Point};

fn dense_k<M: PointMaterial>(p: &Patches, x: &[Point], m: &M) -> Vec<Vec<f64>> {
    let st = p.evaluate(x, m).unwrap();
    let n = 2 * x.len();
    let mut k = vec![vec![0.0; n]; n];
    p.stiffness(&st, |i, j, v| k[i][j] += v);
    k
}

/// The small random mesh: 4x4 cells, interior nodes jittered, random
/// displacement and random (incompatible) F_old per triangle.
fn random_setup(seed: u64) -> (Vec<Point>, Vec<[u32; 3]>, Vec<Mat2>, Vec<Point>) {
    let mut rng = Rng(seed);
    let m = grid(4, 4, 1.0, 1.0, 0.2, seed);
    let f_old: Vec<Mat2> = m
        .tris
        .iter()
        .map(|_| Mat2::identity() + Mat2::new(rng.s(), rng.s(), rng.s(), rng.s()) * 0.1)
        .collect();
    let x: Vec<Point> =
        m.x.iter()
            .map(|p| [p[0] + 0.03 * rng.s(), p[1] + 0.03 * rng.s()])
            .collect();
    (m.x, m.tris, f_old, x)
}

fn check_fd<M: PointMaterial>(p: &Patches, x: &[Point], m: &M, what: &str) -> (f64, f64) {
    let st = p.evaluate(x, m).unwrap();
    let r = p.residual(&st);
    let k = dense_k(p, x, m);
    let n = r.len();
    let rscale = r.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let kscale = k.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    let h = 1e-7;
    let (mut worst_r, mut worst_k) = (0.0f64, 0.0f64);
    for d in 0..n {
        let mut xp = x.to_vec();
        xp[d / 2][d % 2] += h;
        let mut xm = x.to_vec();
        xm[d / 2][d % 2] -= h;
        let (sp, sm) = (p.evaluate(&xp, m).unwrap(), p.evaluate(&xm, m).unwrap());
        let fd_e = (p.energy(&sp) - p.energy(&sm)) / (2.0 * h);
        worst_r = worst_r.max((fd_e - r[d]).abs() / rscale);
        let (rp, rm) = (p.residual(&sp), p.residual(&sm));
        for i in 0..n {
            let fd = (rp[i] - rm[i]) / (2.0 * h);
            worst_k = worst_k.max((fd - k[i][d]).abs() / kscale);
        }
    }
    eprintln!("{what}: max rel err residual {worst_r:.1e}, stiffness {worst_k:.1e}");
    assert!(worst_r < 1e-6 && worst_k < 1e-6, "{what}: {worst_r} {worst_k}");
    (worst_r, worst_k)
}

/// `R = dPi/dx` and `K = dR/dx` by central differences (relative 1e-6 of the
/// largest entry), F-bar and plain, neo-Hooke (compressible and nearly
/// incompressible) and J2 from a plastic history.
#[test]
fn residual_and_stiffness_match_finite_differences() {
    for seed in [1u64, 2] {
        let (xi, tris, f_old, x) = random_setup(seed);
        for vol in [Volume::NodalAverage, Volume::Element] {
            let p = Patches::new(&xi, &tris, &f_old, vol).unwrap();
            check_fd(&p, &x, &MAT, &format!("neo-Hooke {vol:?} seed {seed}"));
            let stiff = NeoHooke { mu: 1.0, lambda: 1e4 };
            check_fd(&p, &x, &stiff, &format!("neo-Hooke lambda/mu 1e4 {vol:?} seed {seed}"));
            // J2: histories from a plastic pre-strain, then a further step.
            let model = J2 {
                hardening: 30.0,
                saturation_stress: 30.0,
                saturation_exponent: 10.0,
                ..J2::new(MAT.mu, MAT.lambda, 15.0)
            };
            let mut rng = Rng(seed + 10);
            let hist: Vec<History> = (0..tris.len())
                .map(|_| {
                    let f = Mat2::identity() + Mat2::new(rng.s(), rng.s(), rng.s(), rng.s()) * 0.06;
                    model.evaluate(&f, &History::virgin()).unwrap().history
                })
                .collect();
            assert!(hist.iter().filter(|h| h.eqps > 0.0).count() > tris.len() / 2);
            let field = J2Field { model, history: &hist };
            let st = p.evaluate(&x, &field).unwrap();
            let n_plastic = (0..tris.len())
                .filter(|&e| model.evaluate(&st.points[e].kin.fbar, &hist[e]).unwrap().plastic())
                .count();
            assert!(n_plastic > 0, "no element yields in this step");
            check_fd(&p, &x, &field, &format!("J2 {vol:?} seed {seed} ({n_plastic} plastic)"));
        }
    }
}

/// With `Volume::Element` the force and stiffness are those of `element.rs`.
#[test]
fn plain_mode_is_the_linear_triangle() {
    let (xi, tris, f_old, x) = random_setup(3);
    let p = Patches::new(&xi, &tris, &f_old, Volume::Element).unwrap();
    let st = p.evaluate(&x, &MAT).unwrap();
    let r = p.residual(&st);
    let k = dense_k(&p, &x, &MAT);
    let n = r.len();
    let mut r_ref = vec![0.0; n];
    let mut k_ref = vec![vec![0.0; n]; n];
    for (e, t) in tris.iter().enumerate() {
        let nodes = |v: &[Point]| [v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]];
        let g = element::RefGeometry::new(e, nodes(&xi)).unwrap();
        let es = element::evaluate(e, &g, nodes(&x), &f_old[e], &MAT).unwrap();
        let ke = element::stiffness(&es);
        for a in 0..6 {
            let ra = 2 * t[a / 2] as usize + a % 2;
            r_ref[ra] += es.f_int[a];
            for b in 0..6 {
                k_ref[ra][2 * t[b / 2] as usize + b % 2] += ke[a][b];
            }
        }
    }
    let rs = r_ref.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let ks = k_ref.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    for i in 0..n {
        assert!((r[i] - r_ref[i]).abs() < 1e-12 * rs, "R[{i}] {} vs {}", r[i], r_ref[i]);
        for j in 0..n {
            assert!((k[i][j] - k_ref[i][j]).abs() < 1e-12 * ks, "K[{i}][{j}]");
        }
    }
}

/// Newton on `R_free(x) = 0` with the prescribed dofs at `target`; returns
/// the positions, the residual norms per iteration and the full internal
/// force.
fn newton<M: PointMaterial>(
    p: &Patches,
    x0: &[Point],
    presc: &HashMap<usize, f64>,
    m: &M,
) -> (Vec<Point>, Vec<f64>, Vec<f64>) {
    let n = 2 * x0.len();
    let mut x = x0.to_vec();
    for (&d, &v) in presc {
        x[d / 2][d % 2] = v;
    }
    let mut eq = vec![usize::MAX; n];
    let mut n_eq = 0;
    for d in 0..n {
        if !presc.contains_key(&d) {
            eq[d] = n_eq;
            n_eq += 1;
        }
    }
    let free_norm = |r: &[f64]| {
        (0..n)
            .filter(|&d| eq[d] != usize::MAX)
            .map(|d| r[d] * r[d])
            .sum::<f64>()
            .sqrt()
    };
    let mut norms = Vec::new();
    let mut st = p.evaluate(&x, m).unwrap();
    let mut r = p.residual(&st);
    for it in 0..40 {
        let rf: Vec<f64> = (0..n).filter(|&d| eq[d] != usize::MAX).map(|d| r[d]).collect();
        let norm = free_norm(&r);
        let scale = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        norms.push(norm);
        // Converged, or stalled at the round-off floor well below the forces.
        let stalled = it >= 2 && norm > 0.25 * norms[it - 1] && (norm <= 1e-6 * scale || norm <= 1e-8 * norms[0]);
        if norm <= 1e-10 * scale || stalled {
            return (x, norms, r);
        }
        let mut map: HashMap<(usize, usize), f64> = HashMap::new();
        let st_ref = &st;
        p.stiffness(st_ref, |i, j, v| {
            if eq[i] != usize::MAX && eq[j] != usize::MAX {
                *map.entry((eq[i], eq[j])).or_insert(0.0) += v;
            }
        });
        let trip: Vec<Triplet<usize, usize, f64>> = map
            .into_iter()
            .map(|((i, j), v)| Triplet { row: i, col: j, val: v })
            .collect();
        let k = SparseColMat::<usize, f64>::try_new_from_triplets(n_eq, n_eq, &trip).unwrap();
        let lu = k.sp_lu().unwrap();
        let mut du: Vec<f64> = rf.iter().map(|v| -v).collect();
        lu.solve_in_place_with_conj(Conj::No, MatMut::from_column_major_slice_mut(&mut du, n_eq, 1));
        // Backtracking: halve the step while the trial inverts an element or
        // raises the residual (at most 10 times, then take the last admissible).
        let mut alpha = 1.0;
        let mut best = None;
        for _ in 0..11 {
            let mut xt = x.clone();
            for d in 0..n {
                if eq[d] != usize::MAX {
                    xt[d / 2][d % 2] += alpha * du[eq[d]];
                }
            }
            if let Ok(s) = p.evaluate(&xt, m) {
                let rt = p.residual(&s);
                let better = free_norm(&rt) < norm;
                best = Some((xt, s, rt));
                if better {
                    break;
                }
            }
            alpha *= 0.5;
        }
        let (xn, sn, rn) = best.expect("an admissible trial");
        x = xn;
        st = sn;
        r = rn;
    }
    let _ = st;
    panic!("Newton did not converge: {norms:?}");
}

/// Called before the first load step (`None`) and after each converged one
/// (the patches and the positions) for the material of the next step.
type MaterialAfterStep<'m, M> = dyn FnMut(Option<(&Patches, &[Point])>) -> M + 'm;

/// Thick cylinder `1 <= r <= 2`, plane strain, inner wall moved radially by
/// `u_a`, outer wall free. Returns the radial force on the inner wall
/// (sum of the inner nodes' internal forces along `e_r`), the mean outer
/// radius and the Newton residual histories of each load step.
fn cylinder<M: PointMaterial>(
    nr: usize,
    vol: Volume,
    u_a: &[f64],
    mat: &mut MaterialAfterStep<M>,
) -> (f64, f64, Vec<Vec<f64>>) {
    let nt = (2.0 * std::f64::consts::PI * nr as f64 / 2f64.ln()).round() as usize;
    let mesh = polar(1.0, 2.0, nr, nt);
    let f_old = vec![Mat2::identity(); mesh.tris.len()];
    // Total Lagrangian: the step start stays the reference, histories carry the steps.
    let p = Patches::new(&mesh.x, &mesh.tris, &f_old, vol).unwrap();
    let mut x = mesh.x.clone();
    let mut hist = Vec::new();
    let mut r_int = Vec::new();
    let mut m = mat(None);
    for &u in u_a {
        let mut presc = HashMap::new();
        for j in 0..nt {
            let q = mesh.x[j];
            let s = (1.0 + u) / (q[0].hypot(q[1]));
            presc.insert(2 * j, q[0] * s);
            presc.insert(2 * j + 1, q[1] * s);
        }
        let (xn, norms, r) = newton(&p, &x, &presc, &m);
        hist.push(norms);
        x = xn;
        r_int = r;
        m = mat(Some((&p, &x)));
    }
    let force: f64 = (0..nt)
        .map(|j| {
            let q = mesh.x[j];
            let rr = q[0].hypot(q[1]);
            (r_int[2 * j] * q[0] + r_int[2 * j + 1] * q[1]) / rr
        })
        .sum();
    let outer: f64 = (nr * nt..(nr + 1) * nt).map(|i| x[i][0].hypot(x[i][1])).sum::<f64>() / nt as f64;
    (force.abs(), outer, hist)
}

/// Lamé: `u = A r + B/r`, `B = (lambda + mu) A b^2 / mu`, `u(a) = u_a`;
/// the wall force is `|sigma_rr(a)| 2 pi a`, `sigma_rr(a) = 2 (lambda + mu) A (1 - b^2/a^2)`.
fn lame_force(mu: f64, lambda: f64, u_a: f64) -> f64 {
    let (a, b) = (1.0, 2.0);
    let aa = u_a / (a + (lambda + mu) * b * b / (mu * a));
    (2.0 * (lambda + mu) * aa * (1.0 - b * b / (a * a))).abs() * 2.0 * std::f64::consts::PI * a
}

/// Nearly incompressible neo-Hooke (`lambda/mu = 1e4`, `u_a = 1e-4`, so the
/// small-strain closed form holds to ~1e-4): the plain triangle is far too
/// stiff only on bending-like fields (next test); F-bar converges to Lamé's
/// wall force.
#[test]
fn thick_cylinder_locking_nearly_incompressible() {
    let u_a = 1e-4;
    for lambda in [1e4] {
        let mat = NeoHooke { mu: 1.0, lambda };
        let exact = lame_force(1.0, lambda, u_a);
        let mut errs = Vec::new();
        for nr in [4usize, 8, 16] {
            let mut e = [0.0; 2];
            for (i, vol) in [Volume::Element, Volume::NodalAverage].into_iter().enumerate() {
                let (force, _, hist) = cylinder(nr, vol, &[u_a], &mut |_| mat);
                e[i] = force / exact - 1.0;
                assert!(hist[0].len() <= 6, "{hist:?}");
            }
            eprintln!(
                "lambda/mu {lambda}: nr {nr}: wall force / Lame - 1: plain {:+.3e}, F-bar {:+.3e}",
                e[0], e[1]
            );
            errs.push(e);
        }
        // F-bar converges at about second order (measured: 4.9e-2, 8.7e-3, 1.5e-3
        // at lambda/mu = 1e4); the plain triangle does not lock on this
        // axisymmetric field and alternating-diagonal mesh (5.4e-2, 6.5e-2,
        // 2.0e-2): the bending test below is where it does.
        assert!(errs[2][1].abs() < 3e-3, "F-bar error {}", errs[2][1]);
        assert!(errs[2][1].abs() < 0.25 * errs[1][1].abs() && errs[1][1].abs() < 0.25 * errs[0][1].abs());
    }
}

/// Pure bending of a plane-strain beam `[0, 10] x [-1/2, 1/2]`: left end
/// `u_x = 0` (and `u_y = 0` at its middle), right end rotated, `u_x = -theta y`.
/// The exact solution is pure bending, moment `M = E' I theta / L`,
/// `E' = 4 mu (lambda + mu)/(lambda + 2 mu)`, `I = h^3/12`. At
/// `lambda/mu = 1e4`, on a mesh whose cells are all split the same way, the
/// plain triangle is several times too stiff; F-bar is about as accurate as
/// at `lambda/mu = 1.5`.
#[test]
fn bending_locking_nearly_incompressible() {
    let (len, h, theta) = (10.0, 1.0, 1e-4);
    let mut table = Vec::new();
    for lambda in [1e4, 1.5] {
        let mat = NeoHooke { mu: 1.0, lambda };
        let e_ps = 4.0 * (lambda + 1.0) / (lambda + 2.0);
        let exact = e_ps * h * h * h / 12.0 * theta / len;
        for ny in [4usize, 8] {
            let mut mesh = grid(10 * ny, ny, len, h, 0.0, 1);
            mesh.x.iter_mut().for_each(|p| p[1] -= 0.5 * h);
            // Every cell split along the same diagonal (as a Delaunay mesh of a
            // particle grid may be): the alternating split of `grid` does not lock.
            let nx = 10 * ny;
            let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
            mesh.tris = (0..ny)
                .flat_map(|j| {
                    (0..nx).flat_map(move |i| {
                        [
                            [id(i, j), id(i + 1, j), id(i + 1, j + 1)],
                            [id(i, j), id(i + 1, j + 1), id(i, j + 1)],
                        ]
                    })
                })
                .collect();
            let f_old = vec![Mat2::identity(); mesh.tris.len()];
            let mut presc = HashMap::new();
            let right: Vec<usize> = (0..mesh.x.len())
                .filter(|&i| (mesh.x[i][0] - len).abs() < 1e-12)
                .collect();
            for (i, q) in mesh.x.iter().enumerate() {
                if q[0].abs() < 1e-12 {
                    presc.insert(2 * i, q[0]);
                    if q[1].abs() < 1e-12 {
                        presc.insert(2 * i + 1, q[1]);
                    }
                }
            }
            for &i in &right {
                let q = mesh.x[i];
                presc.insert(2 * i, q[0] - theta * q[1]);
            }
            let mut ratio = [0.0; 2];
            for (k, vol) in [Volume::Element, Volume::NodalAverage].into_iter().enumerate() {
                let p = Patches::new(&mesh.x, &mesh.tris, &f_old, vol).unwrap();
                let (_, _, r) = newton(&p, &mesh.x, &presc, &mat);
                let m: f64 = right.iter().map(|&i| r[2 * i] * mesh.x[i][1]).sum();
                ratio[k] = m.abs() / exact;
            }
            eprintln!(
                "beam lambda/mu {lambda}, {}x{ny} cells: moment / exact: plain {:.4}, F-bar {:.4}",
                10 * ny,
                ratio[0],
                ratio[1]
            );
            table.push((lambda, ny, ratio));
        }
    }
    // Measured (lambda/mu = 1e4): plain 25.8 and 21.9 times too stiff,
    // F-bar 1.100 and 1.025 (second order); at lambda/mu = 1.5 plain 1.231,
    // 1.058 and F-bar 1.031, 1.008.
    let at = |l: f64, ny: usize| table.iter().find(|t| (t.0 > 1e3) == (l > 1e3) && t.1 == ny).unwrap().2;
    for ny in [4, 8] {
        assert!(at(1e4, ny)[0] > 10.0, "plain triangle, {ny} layers: {:?}", at(1e4, ny));
    }
    let (e4, e8) = (at(1e4, 4)[1] - 1.0, at(1e4, 8)[1] - 1.0);
    assert!(e8.abs() < 0.03 && e8.abs() < e4.abs() / 3.0, "F-bar: {e4} {e8}");
    assert!((at(1.5, 8)[1] - 1.0).abs() < 0.02);
}

/// Isochoric plastic flow: elastic-perfectly plastic J2 (compressible
/// elasticity, `yield_stress/mu = 1e-3`), inner wall pushed out to
/// `u_a = 2e-2` in 5 steps, the whole wall plastic. The wall pressure
/// tends to the limit `2k ln(b/a)` (current radii, `k = yield_stress/sqrt 3`);
/// the plain triangle overshoots it, F-bar approaches it.
#[test]
fn thick_cylinder_locking_plastic_flow() {
    let model = J2::new(MAT.mu, MAT.lambda, 1e-3 * MAT.mu);
    let k = model.yield_stress / 3f64.sqrt();
    let steps: Vec<f64> = (1..=5).map(|i| 2e-2 * i as f64 / 5.0).collect();
    let mut errs = Vec::new();
    for vol in [Volume::Element, Volume::NodalAverage] {
        let nr = 8;
        let mut hist: Vec<History> = Vec::new();
        let (force, outer, nh) = cylinder(nr, vol, &steps, &mut |done| {
            match done {
                None => {}
                Some((p, x)) => {
                    // Commit the converged step's histories.
                    let st = p.evaluate(x, &J2Field { model, history: &hist }).unwrap();
                    hist = st
                        .points
                        .iter()
                        .zip(&hist)
                        .map(|(pt, h)| model.evaluate(&pt.kin.fbar, h).unwrap().history)
                        .collect();
                }
            }
            if hist.is_empty() {
                hist = vec![History::virgin(); p_len(nr)];
            }
            OwnedJ2 {
                model,
                history: hist.clone(),
            }
        });
        let a = 1.0 + steps[steps.len() - 1];
        let p_wall = force / (2.0 * std::f64::consts::PI * a);
        let limit = 2.0 * k * (outer / a).ln();
        let e = p_wall / limit - 1.0;
        eprintln!(
            "J2 cylinder {vol:?}: wall pressure / limit - 1 = {e:+.3e} (Newton iterations per step {:?})",
            nh.iter().map(|h| h.len() - 1).collect::<Vec<_>>()
        );
        errs.push(e);
    }
    // Measured: plain +4.1e-3, F-bar -5.7e-4 (the plain triangle hardly
    // locks on this axisymmetric flow either; see the bending test).
    assert!(errs[1].abs() < 2e-3, "F-bar: {}", errs[1]);
}

fn p_len(nr: usize) -> usize {
    let nt = (2.0 * std::f64::consts::PI * nr as f64 / 2f64.ln()).round() as usize;
    2 * nr * nt
}

/// J2 with an owned history vector (the driver's copy of the converged state).
struct OwnedJ2 {
    model: J2,
    history: Vec<History>,
}

impl PointMaterial for OwnedJ2 {
    type Error = pfem::mechanics::plasticity::PlasticityError;
    fn respond(&self, element: usize, f: &Mat2) -> Result<pfem::mechanics::fbar::Response, Self::Error> {
        J2Field {
            model: self.model,
            history: &self.history,
        }
        .respond(element, f)
    }
}
