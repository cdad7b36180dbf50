//! Transfer of the deformation gradient between Gauss points and particles
//! (paper eqs. 13–19, docs/method.md §5) and the Gauss-point eigen analysis (docs/method.md §6).
//!
//! * Lumped L2 projection over the **current** configuration (eqs. 17–18):
//!   `F_I = sum_e (A_e/3) F_e / sum_e (A_e/3)` over the triangles `e` that
//!   touch particle `I`, `A_e` the current area. Particles in no triangle
//!   keep their previous `F`.
//! * Interpolation back to the Gauss point of the next mesh (eq. 19):
//!   `F_old(GP) = sum_I N_I(GP) F_I`; at the centroid `N_I = 1/3`, i.e. the
//!   mean of the three nodal values.
//! * Eigenvalues `lambda_C1 >= lambda_C2` of `C = F^T F` and the unit
//!   eigenvector of the larger one at every Gauss point.
//! * The plastic history of J2 (docs/method.md §12.5): the elastic left
//!   Cauchy–Green tensor `b_e` (in-plane block and `b_e33`) and the
//!   equivalent plastic strain `e` of each Gauss point, projected to the
//!   particles with the same lumped weights, `b_e` **through its logarithm**:
//!   `L_I = sum_e (A_e/3) log b_e,e / sum_e (A_e/3)`,
//!   `e_I = sum_e (A_e/3) e_e / sum_e (A_e/3)`, and interpolated back with
//!   eq. 19 followed by the exponential, `b_e(GP) = exp(sum_I N_I L_I)`.
//!   `log` and `exp` act on the eigenvalues (`log b = sum_A ln(l_A) m_A`),
//!   in plane by the closed form of [`sym_eig`] and out of plane on `b_e33`.
//!   Why the logarithm: a weighted mean of logarithms is symmetric, and its
//!   exponential is symmetric positive definite whatever the weights and the
//!   rotations between the Gauss points' principal axes, i.e. again an
//!   elastic stretch; and `det exp(L) = exp(tr L)` with `tr` linear, so the
//!   elastic volume `ln det b_e = 2 ln J_e` is averaged linearly (a field of
//!   uniform `J_e` keeps it exactly). The component-wise mean of `b_e`
//!   itself is SPD too but not volume-preserving: after large rotations of
//!   the principal axes it inflates the determinant (`det((A + B)/2) >=
//!   sqrt(det A det B)`, equality only for `A = B`), e.g. two isochoric
//!   stretches `diag(s^2, s^-2)` at 90 degrees average to `(s^2 + s^-2)/2 I`,
//!   an elastic dilatation from a field with none; the log mean gives `I`.

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` deliberately rejects NaN too

use crate::mechanics::tensor::{eig_c_of_f, sym_eig, SymEig};
use crate::{Mat2, Point};

/// A symmetric tensor of plane strain with its out-of-plane component,
/// `[xx, xy, yy, zz]` (the row layout of `/gauss/be` and `/particles/log_be`).
pub type Sym4 = [f64; 4];

/// `g(s) = sum_A g(l_A) m_A` of the symmetric in-plane block `[xx, xy, yy]`
/// (eigenvalues and eigenvectors of [`sym_eig`]), written as
/// `g(l_2) I + (g(l_1) - g(l_2)) v_1 v_1^T`, so equal eigenvalues give
/// `g(l) I` whatever `v_1`.
fn sym_fn(s: &Sym4, g: impl Fn(f64) -> f64) -> [f64; 3] {
    let e = sym_eig(&Mat2::new(s[0], s[1], s[1], s[2]));
    let (g1, g2) = (g(e.l1), g(e.l2));
    let d = g1 - g2;
    let [c, sn] = e.v1;
    [g2 + d * c * c, d * c * sn, g2 + d * sn * sn]
}

/// `log b` of a symmetric positive definite `b = [xx, xy, yy, zz]`:
/// `sum_A ln(l_A) m_A` in plane, `ln b_zz` out of plane. Not finite when
/// `b` is not positive definite.
pub fn sym_log(b: &Sym4) -> Sym4 {
    let [xx, xy, yy] = sym_fn(b, f64::ln);
    [xx, xy, yy, b[3].ln()]
}

/// `exp L` of a symmetric `L = [xx, xy, yy, zz]`: `sum_A exp(mu_A) m_A` in
/// plane, `exp L_zz` out of plane; symmetric positive definite with
/// `det = exp(tr L)`.
pub fn sym_exp(l: &Sym4) -> Sym4 {
    let [xx, xy, yy] = sym_fn(l, f64::exp);
    [xx, xy, yy, l[3].exp()]
}

/// The lumped projection weights `A_e / 3` (current area, eq. 17) of the
/// triangles, 0 for a triangle of non-positive area (skipped, as in
/// [`project_lumped`]).
fn lumped_weights(x_current: &[Point], triangles: &[[u32; 3]]) -> Vec<f64> {
    triangles
        .iter()
        .map(|tri| {
            let [a, b, c] = tri.map(|i| x_current[i as usize]);
            let area = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]));
            if area > 0.0 {
                area / 3.0
            } else {
                0.0
            }
        })
        .collect()
}

/// The J2 history of the particles (module doc; docs/method.md §12.5),
/// one row per particle: `log b_e` and the equivalent plastic strain.
#[derive(Clone, Debug, PartialEq)]
pub struct NodalHistory {
    /// `log b_e` as `[xx, xy, yy, zz]` (`/particles/log_be`).
    pub log_be: Vec<Sym4>,
    /// Equivalent plastic strain (`/particles/eps_p`).
    pub eps_p: Vec<f64>,
}

impl NodalHistory {
    /// No plastic deformation, no stress: `log b_e = 0`, `e = 0` (`b_e = I`).
    pub fn virgin(n: usize) -> NodalHistory {
        NodalHistory {
            log_be: vec![[0.0; 4]; n],
            eps_p: vec![0.0; n],
        }
    }
}

/// Eqs. 17–18 for the J2 history: the lumped L2 projection over the current
/// configuration of `log b_e` (component by component) and of `e` from the
/// Gauss points (`gauss_be` rows `[xx, xy, yy, zz]`, `gauss_eps_p`) to the
/// particles; particles in no triangle (or only in triangles of
/// non-positive area) keep `prev`. Same weights and order of summation as
/// [`project_lumped`].
pub fn project_history_lumped(
    x_current: &[Point],
    triangles: &[[u32; 3]],
    gauss_be: &[Sym4],
    gauss_eps_p: &[f64],
    prev: &NodalHistory,
) -> NodalHistory {
    let n = x_current.len();
    let w = lumped_weights(x_current, triangles);
    let mut num = vec![[0.0f64; 5]; n];
    let mut den = vec![0.0f64; n];
    for (t, tri) in triangles.iter().enumerate() {
        if w[t] == 0.0 {
            continue;
        }
        let l = sym_log(&gauss_be[t]);
        let row = [l[0], l[1], l[2], l[3], gauss_eps_p[t]];
        for &i in tri {
            for (acc, v) in num[i as usize].iter_mut().zip(row) {
                *acc += v * w[t];
            }
            den[i as usize] += w[t];
        }
    }
    let mut out = prev.clone();
    for (i, (acc, &d)) in num.iter().zip(&den).enumerate() {
        if d > 0.0 {
            let r = acc.map(|v| v / d);
            out.log_be[i] = [r[0], r[1], r[2], r[3]];
            out.eps_p[i] = r[4];
        }
    }
    out
}

/// Eq. 19 for the J2 history at the centroid of each triangle:
/// `b_e = exp((L_1 + L_2 + L_3) / 3)`, `e = (e_1 + e_2 + e_3) / 3` from the
/// particles' [`NodalHistory`]. Returns the rows `[xx, xy, yy, zz]` of
/// `b_e` and `e` per triangle.
pub fn interpolate_history(triangles: &[[u32; 3]], nodal: &NodalHistory) -> (Vec<Sym4>, Vec<f64>) {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| i as usize);
            let (la, lb, lc) = (nodal.log_be[a], nodal.log_be[b], nodal.log_be[c]);
            let l: Sym4 = std::array::from_fn(|k| (la[k] + lb[k] + lc[k]) / 3.0);
            (sym_exp(&l), (nodal.eps_p[a] + nodal.eps_p[b] + nodal.eps_p[c]) / 3.0)
        })
        .unzip()
}

/// Eq. 19 at the centroid: `F_old(GP) = (F_1 + F_2 + F_3) / 3` per triangle.
pub fn interpolate_f_old(triangles: &[[u32; 3]], nodal_f: &[Mat2]) -> Vec<Mat2> {
    triangles
        .iter()
        .map(|t| (nodal_f[t[0] as usize] + nodal_f[t[1] as usize] + nodal_f[t[2] as usize]) / 3.0)
        .collect()
}

/// Eqs. 17–18: lumped L2 projection of the Gauss-point `F` to the particles
/// on the current configuration `x_current`. Particles in no triangle keep
/// `nodal_f_prev`. Triangles with non-positive current area are skipped
/// (they cannot come out of a converged step).
pub fn project_lumped(
    x_current: &[Point],
    triangles: &[[u32; 3]],
    gauss_f: &[Mat2],
    nodal_f_prev: &[Mat2],
) -> Vec<Mat2> {
    let n = x_current.len();
    let mut num = vec![Mat2::zeros(); n];
    let mut den = vec![0.0f64; n];
    for (t, tri) in triangles.iter().enumerate() {
        let [a, b, c] = tri.map(|i| x_current[i as usize]);
        let area = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]));
        if !(area > 0.0) {
            continue;
        }
        let w = area / 3.0;
        for &i in tri {
            num[i as usize] += gauss_f[t] * w;
            den[i as usize] += w;
        }
    }
    (0..n)
        .map(|i| if den[i] > 0.0 { num[i] / den[i] } else { nodal_f_prev[i] })
        .collect()
}

/// `solver.f_mean = "polar"` (docs/method.md §5.1): the polar parts of
/// `F = V R` (`det F > 0`), `log V = 1/2 log(F F^T)` as `[xx, xy, yy]` and
/// the rotation `R` as `[cos theta, sin theta]`. For `F = [[a, b], [c, d]]`
/// and `V = [[p, q], [q, r]]` symmetric positive definite,
/// `F = V R(theta)` gives `a + d = (p + r) cos theta` and
/// `c - b = (p + r) sin theta` with `p + r > 0`, so
/// `theta = atan2(c - b, a + d)`. Not finite when `det F <= 0`.
fn polar_log(f: &Mat2) -> ([f64; 3], [f64; 2]) {
    let b = f * f.transpose();
    let l = sym_fn(&[b[(0, 0)], 0.5 * (b[(0, 1)] + b[(1, 0)]), b[(1, 1)], 1.0], |e| {
        0.5 * e.ln()
    });
    let (a, bb, c, d) = (f[(0, 0)], f[(0, 1)], f[(1, 0)], f[(1, 1)]);
    let (sn, cs) = (c - bb).atan2(a + d).sin_cos();
    (l, [cs, sn])
}

/// The weighted polar mean of deformation gradients (docs/method.md §5.1):
///
/// `F_bar = exp(sum_k w_k log V_k / sum_k w_k) R_bar`, with `R_bar` the
/// rotation of `sum_k w_k R_k` (the circular mean of the angles; the
/// identity when that sum is 0), for `F_k = V_k R_k` and weights `w_k > 0`.
///
/// Why (the failure it removes): the component-wise mean of rotated
/// gradients is not a gradient of the same strain: `(R(0) + R(phi)) / 2 =
/// cos(phi/2) R(phi/2)`, a stress-free pair averaging to a compression of
/// area ratio `cos^2(phi/2)` (0 at `phi = 180 deg`; with stretches as well
/// the mean can have `det < 0`, measured in the plunge with `rho_inf = 0.5`). Measured in the turning plunge: a new triangle
/// joining the curled chip (particles rotated ~145 deg) to the workpiece got
/// `det F_old = 0.26` from nodes with `det F` of 0.97 .. 1.0, 176 N mm per mm
/// of elastic energy out of nothing (docs/cutting-failures.md).
///
/// Guarantees (proofs):
/// 1. *Stretches bounded by the inputs'.* `L_bar = sum w_k L_k / sum w_k` is a
///    convex combination of symmetric matrices; by the Rayleigh quotient its
///    eigenvalues lie in `[min_k l_min(L_k), max_k l_max(L_k)]`, and `exp` is
///    monotone, so every principal stretch of `F_bar` lies between the
///    smallest and the largest principal stretch of the `F_k`. In particular
///    `det F_bar = exp(tr L_bar)` (tr linear) is the weighted geometric mean
///    of the `det F_k`: positive, between their min and max, and exact for a
///    field of uniform `J`.
/// 2. *No energy created (neo-Hooke, per reference volume).* The plane-strain
///    neo-Hooke energy (§4.2) as a function of the principal log-stretches
///    `e_1, e_2`, `W = mu/2 (e^(2 e_1) + e^(2 e_2) - 2) + lambda/4
///    (e^(2(e_1 + e_2)) - 1) - (lambda/2 + mu)(e_1 + e_2)`, has the Hessian
///    `diag(2 mu e^(2 e_1), 2 mu e^(2 e_2)) + lambda e^(2(e_1 + e_2)) [[1, 1], [1, 1]]`,
///    positive definite, so `W` is convex and symmetric in `(e_1, e_2)`; by
///    Davis' theorem (C. Davis, Arch. Math. 8 (1957) 276; A. S. Lewis, SIAM
///    J. Optim. 6 (1996) 164) `L -> W(eig L)` is then convex on symmetric
///    matrices. `W` is objective, `W(F) = W(V)` = that function of `log V`,
///    so Jensen's inequality gives `W(F_bar) <= sum w_k W(F_k) / sum w_k`.
/// 3. *Consistency.* Equal `F_k = F` give `F` back (to round-off); rigid
///    rotations `F_k = R_k` give a rotation (`log V_k = 0`), stress-free;
///    `F_k -> Q F_k` (a rigid rotation of the whole field) gives `Q F_bar`.
///
/// The rotation only matters for what is reported (`/particles/F`, the
/// eigenvectors of `C`): the stress of an isotropic material depends on
/// `F_act F_old` through `b = F_act V_old^2 F_act^T` only.
pub fn polar_mean<'a>(items: impl Iterator<Item = (f64, &'a Mat2)>) -> Option<Mat2> {
    let mut sum = PolarSum::default();
    for (w, f) in items {
        sum.add(w, &polar_log(f));
    }
    sum.mean()
}

/// The weighted sums of [`polar_mean`]: `sum w log V`, `sum w R` (as
/// `[cos, sin]`) and `sum w`.
#[derive(Clone, Copy, Default)]
struct PolarSum {
    l: [f64; 3],
    r: [f64; 2],
    w: f64,
}

impl PolarSum {
    /// Adds `w` times the polar parts `(log V, R)` of one gradient ([`polar_log`]).
    fn add(&mut self, w: f64, (lk, rk): &([f64; 3], [f64; 2])) {
        for (l, lk) in self.l.iter_mut().zip(lk) {
            *l += w * lk;
        }
        self.r[0] += w * rk[0];
        self.r[1] += w * rk[1];
        self.w += w;
    }

    /// The mean `exp(L_bar) R_bar`; `None` without positive weight.
    fn mean(&self) -> Option<Mat2> {
        let (l, r, wsum) = (self.l, self.r, self.w);
        if !(wsum > 0.0) {
            return None;
        }
        let v = sym_fn(&[l[0] / wsum, l[1] / wsum, l[2] / wsum, 0.0], f64::exp);
        let norm = r[0].hypot(r[1]);
        let (cs, sn) = if norm > 0.0 {
            (r[0] / norm, r[1] / norm)
        } else {
            (1.0, 0.0)
        };
        let v = Mat2::new(v[0], v[1], v[1], v[2]);
        Some(v * Mat2::new(cs, -sn, sn, cs))
    }
}

/// Eqs. 17–18 with the polar mean (`solver.f_mean = "polar"`,
/// docs/method.md §5.1): `F_I` = [`polar_mean`] of the Gauss-point `F_e` of
/// the triangles at `I` with the weights `A_e / 3` of [`project_lumped`]
/// (current area; triangles of non-positive area skipped); particles in no
/// triangle keep `nodal_f_prev`.
pub fn project_polar(
    x_current: &[Point],
    triangles: &[[u32; 3]],
    gauss_f: &[Mat2],
    nodal_f_prev: &[Mat2],
) -> Vec<Mat2> {
    // Each triangle's polar parts once, added to its three particles in
    // triangle order (the order polar_mean over a particle's triangles adds).
    let w = lumped_weights(x_current, triangles);
    let mut sums = vec![PolarSum::default(); x_current.len()];
    for (t, tri) in triangles.iter().enumerate() {
        if w[t] > 0.0 {
            let parts = polar_log(&gauss_f[t]);
            for &i in tri {
                sums[i as usize].add(w[t], &parts);
            }
        }
    }
    sums.iter()
        .zip(nodal_f_prev)
        .map(|(s, prev)| s.mean().unwrap_or(*prev))
        .collect()
}

/// Eq. 19 with the polar mean (`solver.f_mean = "polar"`, docs/method.md
/// §5.1): `F_old(GP)` = [`polar_mean`] of the three nodal `F` with equal weights.
pub fn interpolate_f_old_polar(triangles: &[[u32; 3]], nodal_f: &[Mat2]) -> Vec<Mat2> {
    triangles
        .iter()
        .map(|t| polar_mean(t.iter().map(|&i| (1.0, &nodal_f[i as usize]))).expect("three weights of 1"))
        .collect()
}

/// Eigen analysis of `C = F^T F` per Gauss point (larger eigenvalue first,
/// unit eigenvector of the larger one).
pub fn eig_c(gauss_f: &[Mat2]) -> Vec<SymEig> {
    gauss_f.iter().map(eig_c_of_f).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_field_is_reproduced_and_free_particles_keep_f() {
        let x = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [5.0, 5.0]];
        let tris = [[0, 1, 2], [0, 2, 3]];
        let f = Mat2::new(1.1, 0.2, -0.3, 0.9);
        let prev = vec![Mat2::identity() * 2.0; 5];
        let nodal = project_lumped(&x, &tris, &[f, f], &prev);
        for nf in &nodal[..4] {
            assert!((nf - f).norm() < 1e-15);
        }
        assert_eq!(nodal[4], prev[4]);
        let g = interpolate_f_old(&tris, &nodal);
        assert!((g[0] - f).norm() < 1e-15 && (g[1] - f).norm() < 1e-15);
    }

    #[test]
    fn weights_are_current_areas() {
        // Node 0 touches a triangle of area 1/2 (F = A) and one of area 2 (F = B).
        let x = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-2.0, 0.0], [0.0, -2.0]];
        let tris = [[0, 1, 2], [0, 3, 4]];
        let (a, b) = (Mat2::identity(), Mat2::identity() * 3.0);
        let nodal = project_lumped(&x, &tris, &[a, b], &[Mat2::zeros(); 5]);
        let expect = (a * 0.5 + b * 2.0) / 2.5;
        assert!((nodal[0] - expect).norm() < 1e-15);
        assert_eq!(nodal[1], a);
        assert_eq!(nodal[3], b);
        let g = interpolate_f_old(&tris, &nodal);
        assert!((g[0] - (expect + a + a) / 3.0).norm() < 1e-15);
    }

    use crate::testing::Rng;

    /// `R diag(l1, l2) R^T` with `R` the rotation by `theta`, and `zz`.
    fn stretch(theta: f64, l1: f64, l2: f64, zz: f64) -> Sym4 {
        let (sn, c) = theta.sin_cos();
        [
            l1 * c * c + l2 * sn * sn,
            (l1 - l2) * c * sn,
            l1 * sn * sn + l2 * c * c,
            zz,
        ]
    }

    fn det4(b: &Sym4) -> f64 {
        (b[0] * b[2] - b[1] * b[1]) * b[3]
    }

    /// The eigenvalues of the in-plane block and `zz`, smallest first.
    fn min_eig(b: &Sym4) -> f64 {
        sym_eig(&Mat2::new(b[0], b[1], b[1], b[2])).l2.min(b[3])
    }

    /// A 5x5 grid of jittered points, two triangles per cell (counter-clockwise).
    fn mesh(rng: &mut Rng) -> (Vec<Point>, Vec<[u32; 3]>) {
        let x = crate::testing::jitter(&crate::testing::grid(5, 5, 1.0), 0.2, rng);
        let mut tris = Vec::new();
        for j in 0..4u32 {
            for i in 0..4u32 {
                let k = j * 5 + i;
                tris.push([k, k + 1, k + 6]);
                tris.push([k, k + 6, k + 5]);
            }
        }
        (x, tris)
    }

    #[test]
    fn log_and_exp_are_inverse_and_keep_the_determinant() {
        let mut rng = Rng(16);
        for _ in 0..200 {
            let b = stretch(
                std::f64::consts::PI * rng.s(),
                (3.0 * rng.s()).exp(),
                (3.0 * rng.s()).exp(),
                (rng.s()).exp(),
            );
            let l = sym_log(&b);
            let back = sym_exp(&l);
            let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for k in 0..4 {
                assert!((back[k] - b[k]).abs() <= 1e-13 * scale, "{b:?} -> {back:?}");
            }
            // det b = exp(tr log b)
            let tr = l[0] + l[2] + l[3];
            assert!((det4(&b).ln() - tr).abs() < 1e-12);
        }
        // Equal eigenvalues: log(c I) = ln(c) I exactly in plane.
        let l = sym_log(&[2.0, 0.0, 2.0, 3.0]);
        assert_eq!(l, [2f64.ln(), 0.0, 2f64.ln(), 3f64.ln()]);
        assert_eq!(sym_exp(&[0.0; 4]), [1.0, 0.0, 1.0, 1.0]);
    }

    /// The oracle of the choice of `log b_e` (module doc): random rotations
    /// and stretches of one elastic volume `det b_e = J_e^2`, projected to
    /// the particles and interpolated back, stay symmetric positive definite
    /// with the same determinant (1e-12); the component-wise mean of `b_e`
    /// inflates it.
    #[test]
    fn log_projection_keeps_be_spd_with_its_determinant() {
        let mut rng = Rng(1916);
        let (x, tris) = mesh(&mut rng);
        let je2 = 1.3f64; // det b_e of every Gauss point
        let be: Vec<Sym4> = (0..tris.len())
            .map(|_| {
                let (l1, zz) = ((2.0 * rng.s()).exp(), (0.5 * rng.s()).exp());
                let l2 = je2 / (l1 * zz);
                stretch(std::f64::consts::PI * rng.s(), l1, l2, zz)
            })
            .collect();
        let eps: Vec<f64> = (0..tris.len()).map(|_| rng.f()).collect();
        let nodal = project_history_lumped(&x, &tris, &be, &eps, &NodalHistory::virgin(x.len()));
        let (back, back_eps) = interpolate_history(&tris, &nodal);
        for (b, e) in back.iter().zip(&back_eps) {
            assert!(min_eig(b) > 0.0, "{b:?}");
            assert!((det4(b) / je2 - 1.0).abs() < 1e-12, "det {} for {je2}", det4(b));
            assert!((0.0..1.0).contains(e));
        }
        // The component-wise mean (what a projection of b_e itself gives).
        let mut inflated = 0.0f64;
        for t in &tris {
            let m: Sym4 = std::array::from_fn(|k| {
                t.iter()
                    .map(|&i| {
                        // nodal component-wise lumped mean of b_e
                        let (mut num, mut den) = (0.0, 0.0);
                        for (e, tri) in tris.iter().enumerate() {
                            if tri.contains(&i) {
                                let w = lumped_weights(&x, &tris)[e];
                                num += w * be[e][k];
                                den += w;
                            }
                        }
                        num / den
                    })
                    .sum::<f64>()
                    / 3.0
            });
            inflated = inflated.max(det4(&m) / je2 - 1.0);
        }
        assert!(inflated > 0.1, "component-wise mean inflates det b_e by {inflated}");
    }

    #[test]
    fn history_constant_field_is_reproduced_and_free_particles_keep_theirs() {
        let mut rng = Rng(7);
        let (mut x, tris) = mesh(&mut rng);
        x.push([50.0, 50.0]); // a free particle
        let b = stretch(0.7, 1.4, 0.6, 1.1);
        let nt = tris.len();
        let mut prev = NodalHistory::virgin(x.len());
        prev.log_be[25] = [0.1, 0.2, 0.3, 0.4];
        prev.eps_p[25] = 0.5;
        let nodal = project_history_lumped(&x, &tris, &vec![b; nt], &vec![0.25; nt], &prev);
        assert_eq!(nodal.log_be[25], prev.log_be[25]);
        assert_eq!(nodal.eps_p[25], 0.5);
        let (back, eps) = interpolate_history(&tris, &nodal);
        for (g, e) in back.iter().zip(&eps) {
            for k in 0..4 {
                assert!((g[k] - b[k]).abs() < 1e-14, "{g:?} vs {b:?}");
            }
            assert!((e - 0.25).abs() < 1e-16);
        }
        // The weights are those of F's projection: a linear field of e is
        // projected like the xx component of F.
        let eps_lin: Vec<f64> = tris
            .iter()
            .map(|t| t.iter().map(|&i| x[i as usize][0]).sum::<f64>() / 3.0)
            .collect();
        let f: Vec<Mat2> = eps_lin.iter().map(|&v| Mat2::new(v, 0.0, 0.0, 0.0)).collect();
        let nf = project_lumped(&x, &tris, &f, &vec![Mat2::zeros(); x.len()]);
        let nh = project_history_lumped(&x, &tris, &vec![b; nt], &eps_lin, &NodalHistory::virgin(x.len()));
        for (e, f) in nh.eps_p.iter().zip(&nf).take(25) {
            assert_eq!(*e, f[(0, 0)]);
        }
    }

    /// `R(theta) diag(l1, l2) R(theta)^T` as a matrix, times the rotation `R(phi)`.
    fn gradient(theta: f64, l1: f64, l2: f64, phi: f64) -> Mat2 {
        let s = stretch(theta, l1, l2, 1.0);
        let (sn, c) = phi.sin_cos();
        Mat2::new(s[0], s[1], s[1], s[2]) * Mat2::new(c, -sn, sn, c)
    }

    fn random_gradient(rng: &mut Rng) -> Mat2 {
        let pi = std::f64::consts::PI;
        gradient(pi * rng.s(), (0.4 * rng.s()).exp(), (0.4 * rng.s()).exp(), pi * rng.s())
    }

    /// The failure the polar mean removes (docs/method.md §5.1): rigid
    /// rotations of random angles, stress-free, average component-wise to a
    /// compression (here down to `det = 0.1` or below) and to a rotation,
    /// stress-free to round-off, with the polar mean.
    #[test]
    fn polar_mean_of_rotations_is_a_rotation() {
        let nh = crate::mechanics::material::NeoHooke {
            mu: 925.0,
            lambda: 2160.0,
        };
        let mut rng = Rng(145);
        let mut worst_linear = f64::INFINITY;
        for _ in 0..200 {
            let f: Vec<Mat2> = (0..3)
                .map(|_| gradient(0.0, 1.0, 1.0, std::f64::consts::PI * rng.s()))
                .collect();
            let tris = [[0u32, 1, 2]];
            let p = interpolate_f_old_polar(&tris, &f)[0];
            assert!((p.transpose() * p - Mat2::identity()).norm() < 1e-14, "{p}");
            assert!(nh.energy(&p).unwrap().abs() < 1e-10);
            worst_linear = worst_linear.min(interpolate_f_old(&tris, &f)[0].determinant());
        }
        assert!(worst_linear < 0.1, "the linear mean compresses: det {worst_linear}");
    }

    /// Guarantees 1 and 2 of [`polar_mean`] on random gradients and weights:
    /// the principal stretches of the mean lie within the inputs', its
    /// determinant is their weighted geometric mean, and the neo-Hooke energy
    /// density of the mean is at most the weighted mean of the inputs'
    /// (Jensen); a rigid rotation `Q` of the inputs rotates the mean.
    #[test]
    fn polar_mean_bounds_stretches_and_energy() {
        let nh = crate::mechanics::material::NeoHooke {
            mu: 925.0,
            lambda: 2160.0,
        };
        let mut rng = Rng(2026);
        let sv = |f: &Mat2| {
            let e = sym_eig(&(f * f.transpose()));
            (e.l2.sqrt(), e.l1.sqrt())
        };
        let q = gradient(0.0, 1.0, 1.0, 2.1);
        for _ in 0..500 {
            let k = 1 + rng.below(6);
            let f: Vec<Mat2> = (0..k).map(|_| random_gradient(&mut rng)).collect();
            let w: Vec<f64> = (0..k).map(|_| 0.05 + rng.f()).collect();
            let m = polar_mean(w.iter().copied().zip(&f)).unwrap();
            let (lo, hi) = f.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), g| {
                let (a, b) = sv(g);
                (lo.min(a), hi.max(b))
            });
            let (a, b) = sv(&m);
            assert!(
                a >= lo * (1.0 - 1e-13) && b <= hi * (1.0 + 1e-13),
                "{a} {b} not in [{lo}, {hi}]"
            );
            let wsum: f64 = w.iter().sum();
            let lnj: f64 = w.iter().zip(&f).map(|(w, g)| w * g.determinant().ln()).sum::<f64>() / wsum;
            assert!((m.determinant().ln() - lnj).abs() < 1e-13);
            let mean_w: f64 = w.iter().zip(&f).map(|(w, g)| w * nh.energy(g).unwrap()).sum::<f64>() / wsum;
            let wm = nh.energy(&m).unwrap();
            assert!(wm <= mean_w * (1.0 + 1e-12) + 1e-12, "W(mean) {wm} > mean W {mean_w}");
            let qf: Vec<Mat2> = f.iter().map(|g| q * g).collect();
            let qm = polar_mean(w.iter().copied().zip(&qf)).unwrap();
            assert!((qm - q * m).norm() < 1e-13 * m.norm());
        }
    }

    /// A uniform `F` is projected and interpolated back to round-off; a
    /// free particle keeps its own.
    #[test]
    fn polar_transfer_reproduces_a_uniform_field() {
        let mut rng = Rng(5);
        let (mut x, tris) = mesh(&mut rng);
        x.push([50.0, 50.0]);
        let f = gradient(0.4, 1.3, 0.8, 2.9);
        let mut prev = vec![Mat2::identity(); x.len()];
        prev[25] = Mat2::new(1.0, 2.0, 3.0, 4.0);
        let nodal = project_polar(&x, &tris, &vec![f; tris.len()], &prev);
        assert_eq!(nodal[25], prev[25]);
        for g in nodal[..25].iter().chain(&interpolate_f_old_polar(&tris, &nodal)) {
            assert!((g - f).norm() < 1e-14, "{g} vs {f}");
        }
    }

    #[test]
    fn eig_per_gauss_point() {
        let e = eig_c(&[Mat2::new(1.0, 0.0, 0.0, 2.0), Mat2::new(3.0, 0.0, 0.0, 1.0)]);
        assert_eq!(e[0].l1, 4.0);
        assert!((e[0].v1[1].abs() - 1.0).abs() < 1e-15);
        assert_eq!(e[1].l1, 9.0);
        assert_eq!(e[1].v1, [1.0, 0.0]);
    }
}
