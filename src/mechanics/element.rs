//! Linear triangle, one Gauss point, updated Lagrangian (paper Sec. 3, docs/method.md §4).
//!
//! Shape functions on the parent triangle (eq. 12, corrected):
//! `N1 = 1 - r - s`, `N2 = r`, `N3 = s`; one Gauss point at the centroid
//! `(r, s) = (1/3, 1/3)`, weight 1/2 (exact: the gradients are constant).
//!
//! The element is described with respect to the step-start configuration
//! `xi` (nodes `xi_a`) and evaluated at the current configuration
//! `x_a = xi_a + u_a`:
//!
//! * `F_act = dx/dxi = sum_a x_a ⊗ grad_xi N_a`, `J_act = det F_act`;
//! * total deformation gradient `F = F_act F_old` (eq. 7), `J = det F`;
//! * current gradients `grad_x N_a = F_act^{-T} grad_xi N_a`, current area
//!   `a = J_act A_xi`;
//! * internal force (weak form of eq. 11)
//!   `f_a = ∫_{current} sigma grad_x N_a dv = a sigma grad_x N_a`;
//! * consistent tangent (material + geometric, spatial form)
//!   `K_ab,ij = a [ (grad_x N_a)_k c_ikjl (grad_x N_b)_l + d_ij grad_x N_a · sigma grad_x N_b ]`,
//!   with `c = A I⊗I + B II` from [`crate::mechanics::material`]:
//!   `K_ab,ij = a [ A ga_i gb_j + B/2 (d_ij ga·gb + ga_j gb_i) + d_ij ga·sigma gb ]`;
//! * element energy `E_e = A_X W(F)` with `A_X = A_xi / det F_old` the area
//!   of the element "pulled back" through `F_old`. Then `dE_e/dx_a = f_a`
//!   exactly, also when `F_old` is an interpolated (incompatible) field:
//!   `dE_e/dx_a = A_X tau grad_x N_a = (A_xi / J_old) J sigma grad_x N_a = a sigma grad_x N_a`.
//!   This is the energy used by the line search and the energy norm.
//! * body force `f` (force per current volume, i.e. `rho g` with the density
//!   at the step start): dead load over the step, lumped `A_xi f / 3` per node.
//!   Because mass is conserved (`rho a = rho_xi A_xi`), this is exactly the
//!   weight of the element, and it keeps the tangent symmetric.

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` deliberately rejects NaN too
#![allow(clippy::needless_range_loop)] // index loops follow the indices of the equations

use crate::mechanics::material::{MaterialError, NeoHooke};
use crate::mechanics::plasticity::{History, J2State, PlasticityError, VoigtTangent, J2};
use crate::mechanics::tensor::{det, inverse};
use crate::{Mat2, Point};
use thiserror::Error;

/// Which triangle a load step uses ([`crate::mechanics::newton::StepProblem::element`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ElementKind {
    /// The linear triangle of this file (one Gauss point; locks under
    /// isochoric flow, docs/method.md §12.3).
    #[default]
    Linear,
    /// The F-bar triangle over nodal patches ([`crate::mechanics::fbar`],
    /// docs/method.md §12.3): the volume change of each triangle is the mean
    /// of its nodes' patch volume ratios. Its stiffness couples a node with
    /// its second ring ([`crate::mechanics::assembly::Pattern::with_patches`]).
    FBar,
}

impl ElementKind {
    /// The lower-case name (`linear`, `fbar`).
    pub fn as_str(self) -> &'static str {
        match self {
            ElementKind::Linear => "linear",
            ElementKind::FBar => "fbar",
        }
    }
}

/// Why an element could not be evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ElementError {
    /// The step-start triangle is degenerate or clockwise.
    #[error("element {element}: step-start area {area} <= 0 (degenerate or clockwise triangle)")]
    BadReference { element: usize, area: f64 },
    /// The current triangle is inverted with respect to the step start.
    #[error("element {element}: J_act = det(dx/dxi) = {j_act} <= 0 (inverted in this step)")]
    InvertedActual { element: usize, j_act: f64 },
    /// The total deformation gradient is inverted.
    #[error("element {element}: J = det(F_act F_old) = {j} <= 0")]
    InvertedTotal { element: usize, j: f64 },
    /// NaN or infinity in the positions or in F_old.
    #[error("element {element}: non-finite positions or F_old")]
    NonFinite { element: usize },
    /// The J2 material point failed (a history that is not a stretch
    /// tensor, a return map without convergence).
    #[error("element {element}: {source}")]
    Plasticity { element: usize, source: PlasticityError },
}

impl ElementError {
    /// The element the error is about.
    pub fn element(&self) -> usize {
        match *self {
            ElementError::BadReference { element, .. }
            | ElementError::InvertedActual { element, .. }
            | ElementError::InvertedTotal { element, .. }
            | ElementError::NonFinite { element }
            | ElementError::Plasticity { element, .. } => element,
        }
    }
}

/// Step-start geometry of a triangle (fixed during a load step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefGeometry {
    /// Area in the step-start configuration `A_xi`.
    pub area: f64,
    /// `grad_xi N_a`, a = 0..3.
    pub grad: [[f64; 2]; 3],
}

impl RefGeometry {
    /// Gradients of `N1 = 1-r-s, N2 = r, N3 = s` with respect to `xi`.
    pub fn new(element: usize, p: [Point; 3]) -> Result<Self, ElementError> {
        let (x1, y1) = (p[1][0] - p[0][0], p[1][1] - p[0][1]);
        let (x2, y2) = (p[2][0] - p[0][0], p[2][1] - p[0][1]);
        let d = x1 * y2 - x2 * y1; // 2 A
        if !d.is_finite() {
            return Err(ElementError::NonFinite { element });
        }
        if !(d > 0.0) {
            return Err(ElementError::BadReference { element, area: 0.5 * d });
        }
        // dN/dxi = J^{-T} dN/d(r,s), J = [[x1, x2], [y1, y2]].
        let g2 = [y2 / d, -x2 / d];
        let g3 = [-y1 / d, x1 / d];
        let g1 = [-g2[0] - g3[0], -g2[1] - g3[1]];
        Ok(RefGeometry {
            area: 0.5 * d,
            grad: [g1, g2, g3],
        })
    }
}

/// Element state at the current configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElementState {
    /// `F_act = dx/dxi`.
    pub f_act: Mat2,
    /// `J_act = det F_act`.
    pub j_act: f64,
    /// Total `F = F_act F_old` (eq. 7).
    pub f: Mat2,
    /// `J = det F`.
    pub j: f64,
    /// Current area `a = J_act A_xi`.
    pub area: f64,
    /// `A_X = A_xi / det F_old`.
    pub area_ref: f64,
    /// Cauchy stress.
    pub sigma: Mat2,
    /// Out-of-plane Cauchy stress.
    pub sigma33: f64,
    /// Current gradients `grad_x N_a`.
    pub grad: [[f64; 2]; 3],
    /// Tangent coefficients (see module doc).
    pub c_a: f64,
    /// Tangent coefficients (see module doc).
    pub c_b: f64,
    /// A general (anisotropic) Cauchy-based spatial tangent, which replaces
    /// `c_a`, `c_b` when present (J2, [`evaluate_j2`]); `None` for neo-Hooke.
    pub general: Option<VoigtTangent>,
    /// Element energy `A_X W(F)`.
    pub energy: f64,
    /// Internal nodal forces `(f_1x, f_1y, f_2x, ...)`.
    pub f_int: [f64; 6],
}

/// The step's gradient `F_act = sum_a x_a (x) grad N_a` of the triangle
/// (`geom.grad` on the step-start configuration) and `det F_act`, checked:
/// every entry of `F_act` and `F_old` finite, `det F_act > 0`.
fn actual_gradient(
    element: usize,
    geom: &RefGeometry,
    x: [Point; 3],
    f_old: &Mat2,
) -> Result<(Mat2, f64), ElementError> {
    let mut f_act = Mat2::zeros();
    for a in 0..3 {
        for i in 0..2 {
            for k in 0..2 {
                f_act[(i, k)] += x[a][i] * geom.grad[a][k];
            }
        }
    }
    if !f_act.iter().all(|v| v.is_finite()) || !f_old.iter().all(|v| v.is_finite()) {
        return Err(ElementError::NonFinite { element });
    }
    let j_act = det(&f_act);
    if !(j_act > 0.0) {
        return Err(ElementError::InvertedActual { element, j_act });
    }
    Ok((f_act, j_act))
}

/// The shape functions' gradients in the current configuration,
/// `grad N_a = F_act^{-T} grad_n N_a`, from their gradients `geom.grad` in
/// the configuration of the step's start (the one `F_act` maps from); shared
/// by the neo-Hooke and the J2 evaluation.
fn spatial_gradients(
    element: usize,
    geom: &RefGeometry,
    f_act: &Mat2,
    j_act: f64,
) -> Result<[[f64; 2]; 3], ElementError> {
    let finv_t = inverse(f_act)
        .ok_or(ElementError::InvertedActual { element, j_act })?
        .transpose();
    let mut grad = [[0.0; 2]; 3];
    for a in 0..3 {
        let g = geom.grad[a];
        grad[a] = [
            finv_t[(0, 0)] * g[0] + finv_t[(0, 1)] * g[1],
            finv_t[(1, 0)] * g[0] + finv_t[(1, 1)] * g[1],
        ];
    }
    Ok(grad)
}

/// Evaluates the element at current nodes `x`. No allocation.
pub fn evaluate(
    element: usize,
    geom: &RefGeometry,
    x: [Point; 3],
    f_old: &Mat2,
    mat: &NeoHooke,
) -> Result<ElementState, ElementError> {
    let (f_act, j_act) = actual_gradient(element, geom, x, f_old)?;
    let f = f_act * f_old;
    let j_old = det(f_old);
    let s = match mat.evaluate(&f) {
        Ok(s) => s,
        Err(MaterialError::NonPositiveJ { j }) => return Err(ElementError::InvertedTotal { element, j }),
        Err(_) => return Err(ElementError::NonFinite { element }),
    };
    if !(j_old > 0.0) {
        return Err(ElementError::InvertedTotal { element, j: s.j });
    }
    let grad = spatial_gradients(element, geom, &f_act, j_act)?;
    let area = j_act * geom.area;
    let area_ref = geom.area / j_old;
    let mut f_int = [0.0; 6];
    for a in 0..3 {
        let g = grad[a];
        f_int[2 * a] = area * (s.sigma[(0, 0)] * g[0] + s.sigma[(0, 1)] * g[1]);
        f_int[2 * a + 1] = area * (s.sigma[(1, 0)] * g[0] + s.sigma[(1, 1)] * g[1]);
    }
    Ok(ElementState {
        f_act,
        j_act,
        f,
        j: s.j,
        area,
        area_ref,
        sigma: s.sigma,
        sigma33: s.sigma33,
        grad,
        c_a: s.tangent.a,
        c_b: s.tangent.b,
        general: None,
        energy: area_ref * s.energy,
        f_int,
    })
}

/// `F = F_act F_old` at the current nodes `x` (no material, no checks
/// beyond finiteness and `J_act > 0`).
pub fn deformation_gradient(
    element: usize,
    geom: &RefGeometry,
    x: [Point; 3],
    f_old: &Mat2,
) -> Result<Mat2, ElementError> {
    let mut f_act = Mat2::zeros();
    for a in 0..3 {
        for i in 0..2 {
            for k in 0..2 {
                f_act[(i, k)] += x[a][i] * geom.grad[a][k];
            }
        }
    }
    if !f_act.iter().all(|v| v.is_finite()) {
        return Err(ElementError::NonFinite { element });
    }
    let j_act = det(&f_act);
    if !(j_act > 0.0) {
        return Err(ElementError::InvertedActual { element, j_act });
    }
    Ok(f_act * f_old)
}

/// The linear triangle with J2 plasticity (docs/method.md §12.4) at the
/// current nodes `x`, from the history `hist` of the last converged state
/// pulled back to the step start (the `C_p^{-1}` argument of
/// [`J2::evaluate`] with the relative gradient `F_act`: at the step start it
/// is `b_e,n` itself, [`crate::mechanics::plasticity::GaussHistory::to_history`]).
///
/// * trial `b_e^tr = F_act hist F_act^T`, Kirchhoff stress `tau`, its
///   tangent `c_tau` ([`J2::evaluate`] at `F_act`; `tau` and `c_tau` are
///   spatial, so the same for any gradient with this `b_e^tr`);
/// * `J = det(F_act F_old)`, Cauchy `sigma = tau / J`, `c = c_tau / J`;
/// * `f_a = a sigma grad_x N_a = A_X tau grad_x N_a` (`a = J_act A_xi`,
///   `A_X = A_xi / det F_old`): the gradient of `A_X W_inc`, the element's
///   incremental energy (returned as `energy`);
/// * the stiffness of [`stiffness`] with the general `c`.
///
/// Returns the element state and the material point's state (the updated
/// history, pulled back to the step start, and `b_e`).
pub fn evaluate_j2(
    element: usize,
    geom: &RefGeometry,
    x: [Point; 3],
    f_old: &Mat2,
    model: &J2,
    hist: &History,
) -> Result<(ElementState, J2State), ElementError> {
    let (f_act, j_act) = actual_gradient(element, geom, x, f_old)?;
    let f = f_act * f_old;
    let j = det(&f);
    let j_old = det(f_old);
    if !(j > 0.0) || !(j_old > 0.0) {
        return Err(ElementError::InvertedTotal { element, j });
    }
    let s = match model.evaluate(&f_act, hist) {
        Ok(s) => s,
        Err(PlasticityError::NonPositiveJ { j }) => return Err(ElementError::InvertedActual { element, j_act: j }),
        Err(PlasticityError::NonFinite) => return Err(ElementError::NonFinite { element }),
        Err(source) => return Err(ElementError::Plasticity { element, source }),
    };
    let grad = spatial_gradients(element, geom, &f_act, j_act)?;
    let area = j_act * geom.area;
    let area_ref = geom.area / j_old;
    let sigma = s.tau / j;
    let mut f_int = [0.0; 6];
    for a in 0..3 {
        let g = grad[a];
        f_int[2 * a] = area * (sigma[(0, 0)] * g[0] + sigma[(0, 1)] * g[1]);
        f_int[2 * a + 1] = area * (sigma[(1, 0)] * g[0] + sigma[(1, 1)] * g[1]);
    }
    // s.tangent is c_tau / J_act (J2::evaluate's J is det F_act).
    let general = VoigtTangent(s.tangent.0 * (s.j / j));
    Ok((
        ElementState {
            f_act,
            j_act,
            f,
            j,
            area,
            area_ref,
            sigma,
            sigma33: s.tau33 / j,
            grad,
            c_a: 0.0,
            c_b: 0.0,
            general: Some(general),
            energy: area_ref * s.energy,
            f_int,
        },
        s,
    ))
}

/// Consistent element tangent (material + geometric), 6x6 symmetric, dof
/// order `(1x, 1y, 2x, 2y, 3x, 3y)`. See the module doc for the formula.
#[inline]
pub fn stiffness(st: &ElementState) -> [[f64; 6]; 6] {
    if let Some(c) = &st.general {
        return stiffness_general(st, c);
    }
    let mut k = [[0.0; 6]; 6];
    let (ca, cb, ar) = (st.c_a, st.c_b, st.area);
    let s = &st.sigma;
    for a in 0..3 {
        let ga = st.grad[a];
        for b in 0..3 {
            let gb = st.grad[b];
            let gg = ga[0] * gb[0] + ga[1] * gb[1];
            let geo = ga[0] * (s[(0, 0)] * gb[0] + s[(0, 1)] * gb[1]) + ga[1] * (s[(1, 0)] * gb[0] + s[(1, 1)] * gb[1]);
            for i in 0..2 {
                for j in 0..2 {
                    let dij = if i == j { 1.0 } else { 0.0 };
                    k[2 * a + i][2 * b + j] =
                        ar * (ca * ga[i] * gb[j] + 0.5 * cb * (dij * gg + ga[j] * gb[i]) + dij * geo);
                }
            }
        }
    }
    k
}

/// The stiffness with a general tangent `c` (Cauchy based):
/// `K_ab,ij = a [ (grad_x N_a)_k c_ikjl (grad_x N_b)_l + d_ij grad_x N_a · sigma grad_x N_b ]`.
fn stiffness_general(st: &ElementState, c: &VoigtTangent) -> [[f64; 6]; 6] {
    let mut k = [[0.0; 6]; 6];
    let ar = st.area;
    let s = &st.sigma;
    for a in 0..3 {
        let ga = st.grad[a];
        for b in 0..3 {
            let gb = st.grad[b];
            let geo = ga[0] * (s[(0, 0)] * gb[0] + s[(0, 1)] * gb[1]) + ga[1] * (s[(1, 0)] * gb[0] + s[(1, 1)] * gb[1]);
            for i in 0..2 {
                for j in 0..2 {
                    let dij = if i == j { 1.0 } else { 0.0 };
                    let mut m = 0.0;
                    for kk in 0..2 {
                        for l in 0..2 {
                            m += ga[kk] * c.component(i, kk, j, l) * gb[l];
                        }
                    }
                    k[2 * a + i][2 * b + j] = ar * (m + dij * geo);
                }
            }
        }
    }
    k
}

/// Lumped body force: `A_xi f / 3` at each node (dead load over the step, see
/// the module doc).
#[inline]
pub fn body_force(geom: &RefGeometry, f: Point) -> [f64; 6] {
    let w = geom.area / 3.0;
    [w * f[0], w * f[1], w * f[0], w * f[1], w * f[0], w * f[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    const MAT: NeoHooke = NeoHooke {
        mu: 925.0,
        lambda: 2160.0,
    };

    fn setup() -> (RefGeometry, [Point; 3], [Point; 3], Mat2) {
        let xi = [[0.1, -0.2], [1.3, 0.1], [0.4, 0.9]];
        let geom = RefGeometry::new(0, xi).unwrap();
        // Distorted, stretched current configuration.
        let x = [[0.0, -0.3], [1.9, 0.2], [0.7, 1.4]];
        let f_old = Mat2::new(1.2, 0.3, -0.1, 0.8);
        (geom, xi, x, f_old)
    }

    #[test]
    fn force_is_energy_gradient_and_stiffness_is_force_gradient() {
        let (geom, _, x, f_old) = setup();
        for f_old in [Mat2::identity(), f_old] {
            let st = evaluate(0, &geom, x, &f_old, &MAT).unwrap();
            let k = stiffness(&st);
            let h = 1e-6;
            for d in 0..6 {
                let (a, i) = (d / 2, d % 2);
                let mut xp = x;
                xp[a][i] += h;
                let mut xm = x;
                xm[a][i] -= h;
                let sp = evaluate(0, &geom, xp, &f_old, &MAT).unwrap();
                let sm = evaluate(0, &geom, xm, &f_old, &MAT).unwrap();
                let fd_e = (sp.energy - sm.energy) / (2.0 * h);
                let scale = st.f_int.iter().map(|v| v.abs()).fold(0.0, f64::max);
                assert!(
                    (fd_e - st.f_int[d]).abs() < 1e-6 * scale,
                    "dof {d}: {fd_e} vs {}",
                    st.f_int[d]
                );
                let kscale = k.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
                for e in 0..6 {
                    let fd_k = (sp.f_int[e] - sm.f_int[e]) / (2.0 * h);
                    assert!(
                        (fd_k - k[e][d]).abs() < 1e-6 * kscale,
                        "K[{e}][{d}]: fd {fd_k} vs {}",
                        k[e][d]
                    );
                }
            }
            for i in 0..6 {
                for j in 0..6 {
                    assert!((k[i][j] - k[j][i]).abs() <= 1e-12 * k[i][i].abs().max(k[j][j].abs()));
                }
            }
            let sx: f64 = (0..3).map(|a| st.f_int[2 * a]).sum();
            let sy: f64 = (0..3).map(|a| st.f_int[2 * a + 1]).sum();
            assert!(sx.abs() < 1e-12 * MAT.mu && sy.abs() < 1e-12 * MAT.mu);
            // Moment balance: sum x_a × f_a = 0 (sigma symmetric).
            let m: f64 = (0..3)
                .map(|a| x[a][0] * st.f_int[2 * a + 1] - x[a][1] * st.f_int[2 * a])
                .sum();
            assert!(m.abs() < 1e-12 * MAT.mu * 10.0);
        }
    }

    #[test]
    fn rigid_motions_give_zero_force() {
        let (geom, xi, _, _) = setup();
        let t = 0.7f64;
        let q = Mat2::new(t.cos(), -t.sin(), t.sin(), t.cos());
        let mut x = xi;
        for a in 0..3 {
            let p = q * nalgebra::Vector2::new(xi[a][0], xi[a][1]);
            x[a] = [p[0] + 3.0, p[1] - 1.0];
        }
        let st = evaluate(0, &geom, x, &Mat2::identity(), &MAT).unwrap();
        for v in st.f_int {
            assert!(v.abs() < 1e-12 * MAT.mu);
        }
        assert!(st.energy.abs() < 1e-12 * MAT.mu);
        // Rigid motion of a prestressed element: the Cauchy stress rotates
        // with it and the energy does not change.
        let f_old = Mat2::new(1.2, 0.3, -0.1, 0.8);
        let s0 = evaluate(0, &geom, xi, &f_old, &MAT).unwrap();
        let s1 = evaluate(0, &geom, x, &f_old, &MAT).unwrap();
        assert!((s1.energy - s0.energy).abs() < 1e-12 * s0.energy.abs());
        assert!((s1.sigma - q * s0.sigma * q.transpose()).norm() < 1e-12 * s0.sigma.norm());
        // The stiffness annihilates rigid translations and infinitesimal
        // rotations at a stress-free state.
        let st = evaluate(0, &geom, xi, &Mat2::identity(), &MAT).unwrap();
        let k = stiffness(&st);
        let modes = [
            [1.0, 0.0, 1.0, 0.0, 1.0, 0.0],
            [0.0, 1.0, 0.0, 1.0, 0.0, 1.0],
            [-xi[0][1], xi[0][0], -xi[1][1], xi[1][0], -xi[2][1], xi[2][0]],
        ];
        for m in modes {
            for row in k {
                let v: f64 = (0..6).map(|j| row[j] * m[j]).sum();
                assert!(v.abs() < 1e-10 * MAT.mu);
            }
        }
    }

    #[test]
    fn inversion_is_reported_with_element() {
        let (geom, xi, _, _) = setup();
        let x = [xi[0], xi[2], xi[1]];
        let e = evaluate(7, &geom, x, &Mat2::identity(), &MAT).unwrap_err();
        assert!(matches!(e, ElementError::InvertedActual { element: 7, .. }));
        assert!(e.to_string().contains("element 7"));
        let e = evaluate(3, &geom, xi, &Mat2::new(1.0, 0.0, 0.0, -1.0), &MAT).unwrap_err();
        assert!(matches!(e, ElementError::InvertedTotal { element: 3, .. }));
        assert!(RefGeometry::new(2, [xi[0], xi[2], xi[1]]).is_err());
        let e = evaluate(4, &geom, [[f64::NAN, 0.0], xi[1], xi[2]], &Mat2::identity(), &MAT).unwrap_err();
        assert!(matches!(e, ElementError::NonFinite { element: 4 }));
    }

    #[test]
    fn body_force_sums_to_weight() {
        let (geom, ..) = setup();
        let b = body_force(&geom, [0.0, -2.0]);
        let s: f64 = b.iter().sum();
        assert!((s + 2.0 * geom.area).abs() < 1e-14);
    }
}
