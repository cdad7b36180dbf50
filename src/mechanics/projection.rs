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

    #[test]
    fn eig_per_gauss_point() {
        let e = eig_c(&[Mat2::new(1.0, 0.0, 0.0, 2.0), Mat2::new(3.0, 0.0, 0.0, 1.0)]);
        assert_eq!(e[0].l1, 4.0);
        assert!((e[0].v1[1].abs() - 1.0).abs() < 1e-15);
        assert_eq!(e[1].l1, 9.0);
        assert_eq!(e[1].v1, [1.0, 0.0]);
    }
}
