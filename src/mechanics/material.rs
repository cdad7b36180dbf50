//! Plane-strain compressible neo-Hooke material (paper eqs. 9–10, docs/method.md §4),
//! and [`Material`], the choice of a load step between it and J2 plasticity.
//!
//! With `F` the in-plane 2x2 deformation gradient and `F33 = 1` (plane strain):
//!
//! * `J = det F`, `b = F F^T`, `tr b = b11 + b22 + 1`;
//! * stored energy per reference volume (eq. 9)
//!   `W = mu/2 (tr b - 3) + g(J)`,
//!   `g(J) = lambda/4 (J^2 - 1) - lambda/2 ln J - mu ln J` (eq. 10);
//! * Kirchhoff stress `tau = 2 b dW/db = mu (b - I) + lambda/2 (J^2 - 1) I`,
//!   in-plane components; the out-of-plane component is
//!   `tau33 = mu (b33 - 1) + lambda/2 (J^2 - 1) = lambda/2 (J^2 - 1)`;
//! * Cauchy stress `sigma = tau / J`;
//! * spatial tangent (Cauchy based, for the current configuration)
//!   `c = (1/J) [ lambda J^2 I⊗I + (2 mu - lambda (J^2 - 1)) II ]`,
//!   `II_ijkl = (d_ik d_jl + d_il d_jk)/2`. The Kirchhoff-based tangent is
//!   `J c`; it relates a variation `dF` of `F` to the variation of `tau` by
//!   `d tau = J c : sym(l) + l tau + tau l^T`, `l = dF F^{-1}` (Lie derivative).
//!
//! `J <= 0` or a non-finite `F` is an error, never a NaN.

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` deliberately rejects NaN too

use crate::mechanics::plasticity::{PlasticityError, J2};
use crate::mechanics::tensor::{det, inverse, is_finite};
use crate::Mat2;
use thiserror::Error;

/// The material of a load step ([`crate::mechanics::newton::StepProblem::material`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    /// The paper's compressible neo-Hooke model (this file, docs/method.md §4.2):
    /// hyperelastic, no history.
    NeoHooke(NeoHooke),
    /// Finite-strain J2 plasticity ([`crate::mechanics::plasticity`],
    /// docs/method.md §12): needs the plastic history of each Gauss point.
    J2(J2),
}

impl From<NeoHooke> for Material {
    fn from(m: NeoHooke) -> Material {
        Material::NeoHooke(m)
    }
}

impl From<J2> for Material {
    fn from(m: J2) -> Material {
        Material::J2(m)
    }
}

impl Material {
    /// Shear modulus `mu`.
    pub fn mu(&self) -> f64 {
        match self {
            Material::NeoHooke(m) => m.mu,
            Material::J2(m) => m.mu,
        }
    }

    /// Lamé constant `lambda`.
    pub fn lambda(&self) -> f64 {
        match self {
            Material::NeoHooke(m) => m.lambda,
            Material::J2(m) => m.lambda,
        }
    }

    /// Whether the model carries a plastic history per Gauss point.
    pub fn has_history(&self) -> bool {
        matches!(self, Material::J2(_))
    }

    /// The parameters' checks of the model.
    pub fn validate(&self) -> Result<(), MaterialError> {
        match self {
            Material::NeoHooke(m) => m.validate(),
            Material::J2(m) => m.validate().map_err(MaterialError::from),
        }
    }
}

/// Errors of a material evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum MaterialError {
    /// `det F <= 0`: the material is inverted or crushed.
    #[error("deformation gradient has J = det F = {j} <= 0")]
    NonPositiveJ { j: f64 },
    /// `F` has a NaN or infinite entry.
    #[error("deformation gradient is not finite")]
    NonFinite,
    /// Material parameters out of range.
    #[error("invalid neo-Hooke parameters mu = {mu}, lambda = {lambda} (need mu > 0, lambda >= 0, finite)")]
    InvalidParameters { mu: f64, lambda: f64 },
    /// A failure of the J2 model (parameters, history, return map).
    #[error(transparent)]
    Plasticity(#[from] PlasticityError),
}

/// Isotropic spatial tangent `c = a I⊗I + b II` (Cauchy based, i.e. already
/// divided by `J`): `a = lambda J`, `b = (2 mu - lambda (J^2 - 1)) / J`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialTangent {
    /// Coefficient of `I⊗I`.
    pub a: f64,
    /// Coefficient of the symmetric identity `II`.
    pub b: f64,
}

impl SpatialTangent {
    /// Component `c_ijkl` (indices 0 or 1).
    #[inline]
    pub fn component(&self, i: usize, j: usize, k: usize, l: usize) -> f64 {
        let d = |p: usize, q: usize| if p == q { 1.0 } else { 0.0 };
        self.a * d(i, j) * d(k, l) + 0.5 * self.b * (d(i, k) * d(j, l) + d(i, l) * d(j, k))
    }

    /// Voigt matrix in the order (11, 22, 12) with tensor (not engineering)
    /// shear: `D = [[a+b, a, 0], [a, a+b, 0], [0, 0, b/2]]`, so that
    /// `sigma_voigt = D eps_voigt` with `eps_voigt = (e11, e22, 2 e12)`.
    pub fn voigt(&self) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::new(
            self.a + self.b,
            self.a,
            0.0,
            self.a,
            self.a + self.b,
            0.0,
            0.0,
            0.0,
            0.5 * self.b,
        )
    }

    /// `c : e` for a symmetric (or not: only its symmetric part counts) `e`.
    #[inline]
    pub fn contract(&self, e: &Mat2) -> Mat2 {
        let s = (e + e.transpose()) * 0.5;
        Mat2::identity() * (self.a * (e[(0, 0)] + e[(1, 1)])) + s * self.b
    }
}

/// Everything the element needs at one Gauss point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StressState {
    /// `J = det F`.
    pub j: f64,
    /// Stored energy per reference volume `W(F)`.
    pub energy: f64,
    /// Kirchhoff stress (in-plane).
    pub tau: Mat2,
    /// Cauchy stress (in-plane).
    pub sigma: Mat2,
    /// Out-of-plane Kirchhoff stress `tau33 = lambda/2 (J^2 - 1)`.
    pub tau33: f64,
    /// Out-of-plane Cauchy stress `sigma33 = tau33 / J`.
    pub sigma33: f64,
    /// Spatial tangent (Cauchy based).
    pub tangent: SpatialTangent,
}

/// Plane-strain neo-Hooke material of the paper (eqs. 9–10).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeoHooke {
    /// Shear modulus `mu` (MPa).
    pub mu: f64,
    /// Lamé constant `lambda` (MPa).
    pub lambda: f64,
}

impl NeoHooke {
    /// Checks `mu > 0`, `lambda >= 0`, both finite.
    pub fn validate(&self) -> Result<(), MaterialError> {
        if self.mu.is_finite() && self.lambda.is_finite() && self.mu > 0.0 && self.lambda >= 0.0 {
            Ok(())
        } else {
            Err(MaterialError::InvalidParameters {
                mu: self.mu,
                lambda: self.lambda,
            })
        }
    }

    #[inline]
    fn check(f: &Mat2) -> Result<f64, MaterialError> {
        if !is_finite(f) {
            return Err(MaterialError::NonFinite);
        }
        let j = det(f);
        if !(j > 0.0) || !j.is_finite() {
            return Err(MaterialError::NonPositiveJ { j });
        }
        Ok(j)
    }

    /// `W(F) = mu/2 (b11 + b22 + 1 - 3) + lambda/4 (J^2-1) - (lambda/2 + mu) ln J` (eqs. 9–10).
    pub fn energy(&self, f: &Mat2) -> Result<f64, MaterialError> {
        let j = Self::check(f)?;
        Ok(self.energy_unchecked(f, j))
    }

    #[inline]
    fn energy_unchecked(&self, f: &Mat2, j: f64) -> f64 {
        let trb = f.norm_squared() + 1.0;
        let lnj = j.ln();
        0.5 * self.mu * (trb - 3.0) + 0.25 * self.lambda * (j * j - 1.0) - (0.5 * self.lambda + self.mu) * lnj
    }

    /// Kirchhoff stress `tau = mu (b - I) + lambda/2 (J^2 - 1) I` (in-plane).
    pub fn kirchhoff(&self, f: &Mat2) -> Result<Mat2, MaterialError> {
        let j = Self::check(f)?;
        Ok(self.kirchhoff_unchecked(f, j))
    }

    #[inline]
    fn kirchhoff_unchecked(&self, f: &Mat2, j: f64) -> Mat2 {
        let b = f * f.transpose();
        (b - Mat2::identity()) * self.mu + Mat2::identity() * (0.5 * self.lambda * (j * j - 1.0))
    }

    /// Out-of-plane Kirchhoff stress `tau33 = lambda/2 (J^2 - 1)`.
    pub fn kirchhoff_33(&self, f: &Mat2) -> Result<f64, MaterialError> {
        let j = Self::check(f)?;
        Ok(0.5 * self.lambda * (j * j - 1.0))
    }

    /// Cauchy stress `sigma = tau / J` (in-plane).
    pub fn cauchy(&self, f: &Mat2) -> Result<Mat2, MaterialError> {
        let j = Self::check(f)?;
        Ok(self.kirchhoff_unchecked(f, j) / j)
    }

    /// Out-of-plane Cauchy stress `sigma33 = lambda/2 (J^2 - 1) / J`.
    pub fn cauchy_33(&self, f: &Mat2) -> Result<f64, MaterialError> {
        let j = Self::check(f)?;
        Ok(0.5 * self.lambda * (j * j - 1.0) / j)
    }

    /// First Piola–Kirchhoff stress `P = tau F^{-T} = dW/dF` (in-plane).
    pub fn piola(&self, f: &Mat2) -> Result<Mat2, MaterialError> {
        let j = Self::check(f)?;
        let finv = inverse(f).ok_or(MaterialError::NonPositiveJ { j })?;
        Ok(self.kirchhoff_unchecked(f, j) * finv.transpose())
    }

    /// Spatial tangent `c = (1/J)[lambda J^2 I⊗I + (2 mu - lambda (J^2-1)) II]`.
    pub fn tangent(&self, f: &Mat2) -> Result<SpatialTangent, MaterialError> {
        let j = Self::check(f)?;
        Ok(self.tangent_unchecked(j))
    }

    #[inline]
    fn tangent_unchecked(&self, j: f64) -> SpatialTangent {
        SpatialTangent {
            a: self.lambda * j,
            b: (2.0 * self.mu - self.lambda * (j * j - 1.0)) / j,
        }
    }

    /// All of the above at once (one check, no allocation).
    #[inline]
    pub fn evaluate(&self, f: &Mat2) -> Result<StressState, MaterialError> {
        let j = Self::check(f)?;
        let tau = self.kirchhoff_unchecked(f, j);
        let tau33 = 0.5 * self.lambda * (j * j - 1.0);
        Ok(StressState {
            j,
            energy: self.energy_unchecked(f, j),
            tau,
            sigma: tau / j,
            tau33,
            sigma33: tau33 / j,
            tangent: self.tangent_unchecked(j),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;

    const MAT: NeoHooke = NeoHooke {
        mu: 925.0,
        lambda: 2160.0,
    };

    /// Random F with J in [0.2, 3].
    fn random_f(rng: &mut Rng) -> Mat2 {
        loop {
            let f = Mat2::new(0.3 + 1.5 * rng.f(), rng.f() - 0.5, rng.f() - 0.5, 0.3 + 1.5 * rng.f());
            let j = det(&f);
            if (0.2..=3.0).contains(&j) {
                return f;
            }
        }
    }

    fn rel(a: &Mat2, b: &Mat2) -> f64 {
        (a - b).norm() / b.norm().max(1e-300)
    }

    #[test]
    fn zero_stress_at_identity() {
        let s = MAT.evaluate(&Mat2::identity()).unwrap();
        assert_eq!(s.tau, Mat2::zeros());
        assert_eq!(s.sigma, Mat2::zeros());
        assert_eq!(s.tau33, 0.0);
        assert_eq!(s.energy, 0.0);
    }

    #[test]
    fn tangent_at_identity_is_linear_elastic() {
        let t = MAT.tangent(&Mat2::identity()).unwrap();
        let d = t.voigt();
        let (l, m) = (MAT.lambda, MAT.mu);
        let expect = nalgebra::Matrix3::new(l + 2.0 * m, l, 0.0, l, l + 2.0 * m, 0.0, 0.0, 0.0, m);
        assert!((d - expect).norm() < 1e-12 * expect.norm());
        for i in 0..2 {
            for j in 0..2 {
                for k in 0..2 {
                    for q in 0..2 {
                        let dd = |p: usize, r: usize| if p == r { 1.0 } else { 0.0 };
                        let lin = l * dd(i, j) * dd(k, q) + m * (dd(i, k) * dd(j, q) + dd(i, q) * dd(j, k));
                        assert!((t.component(i, j, k, q) - lin).abs() < 1e-12 * (l + m));
                    }
                }
            }
        }
    }

    /// P = dW/dF by central differences, tau = P F^T, relative 1e-6.
    #[test]
    fn stress_vs_energy_finite_differences() {
        let mut rng = Rng(7);
        for _ in 0..200 {
            let f = random_f(&mut rng);
            let h = 1e-6;
            let mut p_fd = Mat2::zeros();
            for i in 0..2 {
                for j in 0..2 {
                    let mut fp = f;
                    fp[(i, j)] += h;
                    let mut fm = f;
                    fm[(i, j)] -= h;
                    p_fd[(i, j)] = (MAT.energy(&fp).unwrap() - MAT.energy(&fm).unwrap()) / (2.0 * h);
                }
            }
            let tau = MAT.kirchhoff(&f).unwrap();
            let tau_fd = p_fd * f.transpose();
            assert!(rel(&tau_fd, &tau) < 1e-6, "F = {f} tau = {tau} fd = {tau_fd}");
            assert!(rel(&p_fd, &MAT.piola(&f).unwrap()) < 1e-6);
            let sigma = MAT.cauchy(&f).unwrap();
            assert!(rel(&(sigma * det(&f)), &tau) < 1e-14);
        }
    }

    /// d tau[dF] = J c : sym(l) + l tau + tau l^T, l = dF F^{-1} (FD, relative 1e-6).
    #[test]
    fn tangent_vs_stress_finite_differences() {
        let mut rng = Rng(99);
        for _ in 0..200 {
            let f = random_f(&mut rng);
            let df = Mat2::new(rng.f() - 0.5, rng.f() - 0.5, rng.f() - 0.5, rng.f() - 0.5);
            let h = 1e-6;
            let fd = (MAT.kirchhoff(&(f + df * h)).unwrap() - MAT.kirchhoff(&(f - df * h)).unwrap()) / (2.0 * h);
            let j = det(&f);
            let l = df * inverse(&f).unwrap();
            let tau = MAT.kirchhoff(&f).unwrap();
            let c = MAT.tangent(&f).unwrap();
            let an = c.contract(&l) * j + l * tau + tau * l.transpose();
            assert!(
                (fd - an).norm() < 1e-6 * (an.norm() + MAT.mu),
                "F = {f}: fd {fd} an {an}"
            );
            // tau33 variation: d tau33 = lambda J^2 tr(l) (component (3,3,k,k) of J c, l33 = 0).
            let fd33 =
                (MAT.kirchhoff_33(&(f + df * h)).unwrap() - MAT.kirchhoff_33(&(f - df * h)).unwrap()) / (2.0 * h);
            let an33 = MAT.lambda * j * j * (l[(0, 0)] + l[(1, 1)]);
            assert!((fd33 - an33).abs() < 1e-6 * (an33.abs() + MAT.mu));
        }
    }

    #[test]
    fn objectivity() {
        let mut rng = Rng(3);
        for _ in 0..100 {
            let f = random_f(&mut rng);
            let t = std::f64::consts::TAU * rng.f();
            let q = Mat2::new(t.cos(), -t.sin(), t.sin(), t.cos());
            let s = MAT.cauchy(&f).unwrap();
            let sq = MAT.cauchy(&(q * f)).unwrap();
            assert!(rel(&sq, &(q * s * q.transpose())) < 1e-12);
            let w = MAT.energy(&f).unwrap();
            assert!((MAT.energy(&(q * f)).unwrap() - w).abs() < 1e-12 * (w.abs() + MAT.mu));
            // Isotropy: W(F Q) = W(F).
            assert!((MAT.energy(&(f * q)).unwrap() - w).abs() < 1e-12 * (w.abs() + MAT.mu));
        }
    }

    #[test]
    fn inverted_or_nan_is_error() {
        let inv = Mat2::new(1.0, 0.0, 0.0, -1.0);
        assert!(matches!(MAT.evaluate(&inv), Err(MaterialError::NonPositiveJ { .. })));
        assert!(matches!(
            MAT.energy(&Mat2::zeros()),
            Err(MaterialError::NonPositiveJ { .. })
        ));
        assert!(matches!(
            MAT.cauchy(&Mat2::new(f64::NAN, 0.0, 0.0, 1.0)),
            Err(MaterialError::NonFinite)
        ));
        assert!(matches!(
            MAT.tangent(&Mat2::new(f64::INFINITY, 0.0, 0.0, 1.0)),
            Err(MaterialError::NonFinite)
        ));
        assert!(NeoHooke { mu: -1.0, lambda: 1.0 }.validate().is_err());
        assert!(MAT.validate().is_ok());
    }
}
