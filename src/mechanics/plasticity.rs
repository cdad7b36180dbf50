//! Finite-strain J2 plasticity at a Gauss point, plane strain (docs/method.md §12).
//!
//! References: J. C. Simo, "Algorithms for static and dynamic multiplicative
//! plasticity that preserve the classical return mapping schemes of the
//! infinitesimal theory", CMAME 99, 61–112 (1992) ("Simo 1992"); J. C. Simo,
//! T. J. R. Hughes, *Computational Inelasticity*, Springer (1998), ch. 9
//! ("S&H").
//!
//! **Kinematics.** Multiplicative split `F = F_e F_p` (3x3, plane strain:
//! `F = diag(F_inplane, 1)`). The history is the plastic metric
//! `C_p^{-1} = F_p^{-1} F_p^{-T}` (a material tensor, so a superposed rotation
//! leaves it alone and it can be carried across remeshing like `F`), with its
//! in-plane 2x2 block and its out-of-plane component `C_p^{-1}_33` (the
//! out-of-plane component of `b_e` is kept: plastic flow changes it even
//! though `F_33 = 1`), and the equivalent plastic strain `e`.
//! `b_e = F_e F_e^T = F C_p^{-1} F^T`.
//!
//! **Elastic law.** Isotropic, in the principal logarithmic elastic stretches
//! `eps_A = 1/2 ln lambda_A^2`, `lambda_A^2` the eigenvalues of `b_e`
//! (`A = 1, 2` in plane, `3` out of plane), `J_e = exp(eps_1 + eps_2 + eps_3)`:
//!
//! `W_e = mu (eps_1^2 + eps_2^2 + eps_3^2) + lambda/4 (J_e^2 - 1) - lambda/2 ln J_e`,
//!
//! Kirchhoff principal stresses `tau_A = dW_e/deps_A = 2 mu eps_A + lambda/2 (J_e^2 - 1)`,
//! `tau = sum_A tau_A m_A` (`m_A` the eigenprojections of `b_e`). The
//! volumetric function `lambda/4 (J^2 - 1) - lambda/2 ln J` is the paper's
//! `g(J)` (eq. 10, §4.2) without its `- mu ln J`; that term and
//! `mu/2 (tr b - 3)` together are `mu/2 sum_A (lambda_A^2 - 1 - 2 ln lambda_A)`,
//! whose quadratic part in the log stretches is `mu sum_A eps_A^2`. So the
//! small-strain limit is the same Lamé pair `(lambda, mu)` as the neo-Hooke
//! model of `material.rs`, but the two differ at third order in the strain
//! (this one is Simo 1992's choice: a stored energy quadratic in the log
//! stretches is what makes the return map the classical radial return,
//! exact for proportional paths, with a scalar consistency equation).
//!
//! **Yield and hardening.** `phi = |s| - sqrt(2/3) sigma_y(e)`, `s = dev tau`
//! (3x3 deviator, `|s|` its norm), with
//! `sigma_y(e) = yield_stress + (saturation_stress - yield_stress)(1 - exp(-saturation_exponent e)) + hardening e`.
//!
//! **Algorithm** (Simo 1992; S&H ch. 9; in principal axes), with
//! the history `(C_p^{-1,n}, e^n)` of the last converged state:
//!
//! 1. elastic predictor `b_e^tr = F C_p^{-1,n} F^T` (in-plane: `F b F^T` of
//!    the 2x2 blocks; `b_e33^tr = C_p^{-1,n}_33`); this is `f b_e^n f^T`
//!    with the relative `f = F F_n^{-1}` (= `F_act` of `element.rs`), since
//!    `b_e^n = F_n C_p^{-1,n} F_n^T`;
//! 2. its eigenvalues in closed form (in plane: [`sym_eig`]; out of
//!    plane: `b_e33`), `eps_A^tr = 1/2 ln lambda_A^2,tr`;
//! 3. trial deviator `s_A^tr = 2 mu (eps_A^tr - (eps_1^tr + eps_2^tr + eps_3^tr)/3)`;
//!    `phi^tr = |s^tr| - sqrt(2/3) sigma_y(e^n)`; if `phi^tr <= 0` the step is
//!    elastic;
//! 4. otherwise, with `n_A = s_A^tr / |s^tr|`, solve the scalar consistency
//!    equation `g(dgamma) = |s^tr| - 2 mu dgamma - sqrt(2/3) sigma_y(e^n + sqrt(2/3) dgamma) = 0`
//!    by Newton (`g' = -2 mu - 2/3 sigma_y'`); `sigma_y` is concave and
//!    increasing, so `g` is convex and decreasing and Newton from
//!    `dgamma = 0` increases monotonically to the unique root;
//! 5. exponential return: `eps_A = eps_A^tr - dgamma n_A` (the flow is
//!    isochoric: `sum_A n_A = 0`, so `J_e = J_e^tr` and
//!    `det C_p^{-1}` is kept), `e = e^n + sqrt(2/3) dgamma`,
//!    `s = (1 - 2 mu dgamma / |s^tr|) s^tr`;
//! 6. `b_e = sum_A exp(2 eps_A) m_A` (the eigenprojections of `b_e^tr`), and
//!    `C_p^{-1} = F^{-1} b_e F^{-T}`, `C_p^{-1}_33 = exp(2 eps_3)`.
//!
//! **Consistent tangent** (Simo 1992; S&H ch. 9). The algorithmic
//! Kirchhoff stress is an isotropic function `tau(b_e^tr)`, so its Lie
//! derivative is `d tau - l tau - tau l^T = c_tau : sym(l)`, `l = dF F^{-1}`
//! (the form `material.rs` uses), with, for in-plane `d = sym(l)`,
//!
//! `c_tau : d = sum_{A,B in 1,2} (a_AB - 2 tau_A d_AB)(m_B : d) m_A
//!            + gamma_12 (m_1 d m_2 + m_2 d m_1)`,
//!
//! `a_AB = d tau_A / d eps_B^tr` (the algorithmic moduli of the infinitesimal
//! theory in log strain: `a = K I(x)I + 2 mu beta (II - 1/3 I(x)I) - 2 mu gbar n(x)n`,
//! `K = 2 mu/3 + lambda J_e^2`, `beta = 1 - 2 mu dgamma / |s^tr|`,
//! `gbar = 2 mu / (2 mu + 2/3 sigma_y') - (1 - beta)`; elastic: `beta = 1`, `gbar = 0`), and
//!
//! `gamma_12 = (tau_1 - tau_2)(x_1 + x_2)/(x_1 - x_2) - (tau_1 + tau_2)`,
//! `x_A = lambda_A^2,tr`. With `tau_1 - tau_2 = 2 mu beta (eps_1^tr - eps_2^tr)`
//! this is `gamma_12 = 2 mu beta (x_1 + x_2) phi(x_1, x_2) - (tau_1 + tau_2)`,
//! `phi(x, y) = ln(x/y) / (2 (x - y)) = ln1p(d/y)/(2 d)`, `d = x - y`, which
//! is smooth through `x = y`: there `phi = 1/(2x)` and
//! `gamma_12 = 2 mu beta - 2 tau_1 = a_11 - a_12 - 2 tau_1` (the limit of the
//! spectral formula; the tangent is then `a_12 tr(d) I + (a_11 - a_12 - 2 tau_1) d`,
//! independent of the eigenvector picked). The out-of-plane stress varies
//! as `d tau_33 = sum_{B in 1,2} a_3B (m_B : d)`. The tangent has major
//! symmetry (associative flow). The element consumes the Cauchy-based
//! `c = c_tau / J` ([`VoigtTangent`], same Voigt convention as
//! [`crate::mechanics::material::SpatialTangent::voigt`]).
//!
//! **Incremental energy.** With the history fixed, the update is the
//! minimiser of `W_e(eps) + int_{e^n}^{e} sigma_y` over the plastic
//! increment, so its value
//! `W_inc = W_e(eps) + D(e^n, e)`,
//! `D = yield_stress de + (saturation_stress - yield_stress)(de + exp(-delta e^n) expm1(-delta de)/delta) + hardening/2 (e^2 - e^n^2)`
//! (`de = e - e^n`, `delta = saturation_exponent`, the middle term 0 for
//! `delta = 0`) is a potential of the algorithmic stress: `P = dW_inc/dF`
//! (tested by finite differences). It is the energy the line search needs.

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` deliberately rejects NaN too
#![allow(clippy::needless_range_loop)] // index loops follow the indices of the equations

use crate::mechanics::tensor::{det, inverse, is_finite, sym_eig};
use crate::Mat2;
use nalgebra::{Matrix3, Vector3};
use thiserror::Error;

/// Errors of a J2 evaluation or of its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum PlasticityError {
    /// A material parameter out of range.
    #[error("invalid J2 parameter {name} = {value} (need {need})")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        need: &'static str,
    },
    /// `det F <= 0`.
    #[error("deformation gradient has J = det F = {j} <= 0")]
    NonPositiveJ { j: f64 },
    /// `F` has a NaN or infinite entry.
    #[error("deformation gradient is not finite")]
    NonFinite,
    /// The history is not a plastic metric (symmetric positive definite) or
    /// the equivalent plastic strain is negative or not finite.
    #[error("invalid plastic history: {what}")]
    InvalidHistory { what: &'static str },
    /// The scalar consistency equation did not converge.
    #[error("J2 return map did not converge in {iterations} iterations (residual {residual:e})")]
    NoConvergence { iterations: usize, residual: f64 },
}

/// Parameters of the J2 model (MPa; keys of the scene's `[material]` table).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct J2 {
    /// Shear modulus `mu`.
    pub mu: f64,
    /// Lamé constant `lambda`.
    pub lambda: f64,
    /// Initial yield stress `sigma_y(0)`.
    pub yield_stress: f64,
    /// Linear hardening modulus (default 0).
    pub hardening: f64,
    /// Saturation stress (default `yield_stress`: no saturation term).
    pub saturation_stress: f64,
    /// Saturation exponent (default 0).
    pub saturation_exponent: f64,
}

/// The plastic history at a Gauss point: `C_p^{-1}` (in-plane block and
/// out-of-plane component) and the equivalent plastic strain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct History {
    /// In-plane block of `C_p^{-1} = F_p^{-1} F_p^{-T}` (symmetric).
    pub cp_inv: Mat2,
    /// Out-of-plane component `C_p^{-1}_33`.
    pub cp_inv33: f64,
    /// Equivalent plastic strain `e`.
    pub eqps: f64,
}

impl History {
    /// No plastic deformation: `C_p^{-1} = I`, `e = 0`.
    pub fn virgin() -> History {
        History {
            cp_inv: Mat2::identity(),
            cp_inv33: 1.0,
            eqps: 0.0,
        }
    }

    /// `det C_p^{-1} = (det F_p)^{-2}`, 1 for isochoric plastic flow.
    pub fn det_cp_inv(&self) -> f64 {
        det(&self.cp_inv) * self.cp_inv33
    }

    pub(crate) fn check(&self) -> Result<(), PlasticityError> {
        let c = &self.cp_inv;
        if !is_finite(c) || !self.cp_inv33.is_finite() || !self.eqps.is_finite() {
            return Err(PlasticityError::InvalidHistory { what: "not finite" });
        }
        if (c[(0, 1)] - c[(1, 0)]).abs() > 1e-12 * c.norm() {
            return Err(PlasticityError::InvalidHistory {
                what: "C_p^-1 is not symmetric",
            });
        }
        if !(c[(0, 0)] > 0.0) || !(det(c) > 0.0) || !(self.cp_inv33 > 0.0) {
            return Err(PlasticityError::InvalidHistory {
                what: "C_p^-1 is not positive definite",
            });
        }
        if !(self.eqps >= 0.0) {
            return Err(PlasticityError::InvalidHistory {
                what: "equivalent plastic strain < 0",
            });
        }
        Ok(())
    }
}

/// The plastic state of one Gauss point (one triangle) as a load step takes
/// it and gives it back ([`crate::mechanics::newton::StepProblem::history`],
/// [`crate::mechanics::newton::StepSolution::history`]; docs/method.md §12.4):
/// the elastic left Cauchy–Green tensor `b_e = F_e F_e^T` of the
/// configuration it belongs to (the step's start on input, its end on
/// output), with its out-of-plane component, and the equivalent plastic
/// strain.
///
/// `b_e` is a spatial tensor: the step's trial state is
/// `b_e^tr = f b_e,n f^T` with the step's relative gradient `f = F_act`
/// (docs/method.md §12.4), so the stress does not depend on `F_old` at all
/// and a triangle that stays from one step to the next carries its `b_e`
/// exactly. `det b_e = J_e^2` is the elastic volume change; `b_e` is
/// symmetric positive definite.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaussHistory {
    /// `b_e`: `xx`, `xy`, `yy`, `zz` (the out-of-plane component, which
    /// plastic flow changes although `F_33 = 1`).
    pub be: [f64; 4],
    /// Equivalent plastic strain `e >= 0`.
    pub eps_p: f64,
}

impl GaussHistory {
    /// No plastic deformation and no stress: `b_e = I`, `e = 0`.
    pub const VIRGIN: GaussHistory = GaussHistory {
        be: [1.0, 0.0, 1.0, 1.0],
        eps_p: 0.0,
    };

    /// The in-plane block of `b_e`.
    pub fn be_inplane(&self) -> Mat2 {
        Mat2::new(self.be[0], self.be[1], self.be[1], self.be[2])
    }

    /// From `b_e` (in plane, made symmetric), `b_e33` and `e`.
    pub fn new(be: &Mat2, be33: f64, eps_p: f64) -> GaussHistory {
        GaussHistory {
            be: [be[(0, 0)], 0.5 * (be[(0, 1)] + be[(1, 0)]), be[(1, 1)], be33],
            eps_p,
        }
    }

    /// The [`History`] of [`J2::evaluate`] at the configuration of this
    /// `b_e`: evaluated with the relative gradient `f` from that
    /// configuration, `b_e^tr = f b_e f^T` (the `C_p^{-1}` of
    /// [`J2::evaluate`] pulled back to that configuration is `b_e` itself).
    pub fn to_history(&self) -> History {
        History {
            cp_inv: self.be_inplane(),
            cp_inv33: self.be[3],
            eqps: self.eps_p,
        }
    }

    /// Checks that `b_e` is finite, symmetric positive definite and `e >= 0`
    /// finite.
    pub fn check(&self) -> Result<(), PlasticityError> {
        self.to_history().check()
    }
}

/// General spatial tangent in plane strain, Voigt order (11, 22, 12) with
/// tensor shear, the convention of [`crate::mechanics::material::SpatialTangent::voigt`]:
/// `sigma_voigt = D eps_voigt`, `eps_voigt = (e11, e22, 2 e12)`, so
/// `c_ijkl = D[v(ij)][v(kl)]` with `v(11) = 0, v(22) = 1, v(12) = v(21) = 2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VoigtTangent(pub Matrix3<f64>);

#[inline]
fn voigt_index(i: usize, j: usize) -> usize {
    if i == j {
        i
    } else {
        2
    }
}

impl VoigtTangent {
    /// Component `c_ijkl` (indices 0 or 1).
    #[inline]
    pub fn component(&self, i: usize, j: usize, k: usize, l: usize) -> f64 {
        self.0[(voigt_index(i, j), voigt_index(k, l))]
    }

    /// `c : e` (only the symmetric part of `e` counts).
    #[inline]
    pub fn contract(&self, e: &Mat2) -> Mat2 {
        let v = Vector3::new(e[(0, 0)], e[(1, 1)], e[(0, 1)] + e[(1, 0)]);
        let s = self.0 * v;
        Mat2::new(s[0], s[2], s[2], s[1])
    }
}

/// Everything the element needs at one Gauss point, plus the updated history.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct J2State {
    /// `J = det F`.
    pub j: f64,
    /// Incremental energy per reference volume `W_inc` (module doc).
    pub energy: f64,
    /// The stored elastic energy `W_e(eps)` per reference volume (module doc).
    pub elastic_energy: f64,
    /// Kirchhoff stress (in-plane).
    pub tau: Mat2,
    /// Cauchy stress (in-plane).
    pub sigma: Mat2,
    /// Out-of-plane Kirchhoff stress.
    pub tau33: f64,
    /// Out-of-plane Cauchy stress.
    pub sigma33: f64,
    /// Cauchy-based spatial tangent `c = c_tau / J` (in-plane).
    pub tangent: VoigtTangent,
    /// `d sigma33`-row of the Cauchy-based tangent: `d tau33 = J tangent33 . eps_voigt(sym l)`.
    pub tangent33: Vector3<f64>,
    /// Plastic multiplier of this increment (0 when elastic).
    pub delta_gamma: f64,
    /// The history after this increment (to be committed when the step converges).
    pub history: History,
    /// In-plane `b_e` after the increment.
    pub be: Mat2,
    /// Out-of-plane `b_e33` after the increment.
    pub be33: f64,
}

impl J2State {
    /// True when this increment yielded.
    pub fn plastic(&self) -> bool {
        self.delta_gamma > 0.0
    }
}

const SQRT_2_3: f64 = 0.816_496_580_927_726; // sqrt(2/3)

impl J2 {
    /// Perfect plasticity with the given elastic constants and yield stress
    /// (the defaults of the other keys).
    pub fn new(mu: f64, lambda: f64, yield_stress: f64) -> J2 {
        J2 {
            mu,
            lambda,
            yield_stress,
            hardening: 0.0,
            saturation_stress: yield_stress,
            saturation_exponent: 0.0,
        }
    }

    /// Checks `mu > 0`, `lambda >= 0`, `yield_stress > 0`, `hardening >= 0`,
    /// `saturation_stress >= yield_stress`, `saturation_exponent >= 0`, all
    /// finite (softening is not allowed: the consistency equation would lose
    /// its unique root and the boundary value problem its well-posedness).
    pub fn validate(&self) -> Result<(), PlasticityError> {
        let checks: [(&'static str, f64, bool, &'static str); 6] = [
            ("mu", self.mu, self.mu > 0.0, "> 0, finite"),
            ("lambda", self.lambda, self.lambda >= 0.0, ">= 0, finite"),
            (
                "yield_stress",
                self.yield_stress,
                self.yield_stress > 0.0,
                "> 0, finite",
            ),
            ("hardening", self.hardening, self.hardening >= 0.0, ">= 0, finite"),
            (
                "saturation_stress",
                self.saturation_stress,
                self.saturation_stress >= self.yield_stress,
                ">= yield_stress, finite (no softening)",
            ),
            (
                "saturation_exponent",
                self.saturation_exponent,
                self.saturation_exponent >= 0.0,
                ">= 0, finite",
            ),
        ];
        for (name, value, ok, need) in checks {
            if !ok || !value.is_finite() {
                return Err(PlasticityError::InvalidParameter { name, value, need });
            }
        }
        Ok(())
    }

    /// `sigma_y(e) = yield_stress + (saturation_stress - yield_stress)(1 - exp(-saturation_exponent e)) + hardening e`.
    #[inline]
    pub fn flow_stress(&self, e: f64) -> f64 {
        self.yield_stress - (self.saturation_stress - self.yield_stress) * (-self.saturation_exponent * e).exp_m1()
            + self.hardening * e
    }

    /// `sigma_y'(e) = (saturation_stress - yield_stress) saturation_exponent exp(-saturation_exponent e) + hardening`.
    #[inline]
    pub fn flow_stress_slope(&self, e: f64) -> f64 {
        (self.saturation_stress - self.yield_stress) * self.saturation_exponent * (-self.saturation_exponent * e).exp()
            + self.hardening
    }

    /// `D(e_n, e) = int_{e_n}^{e} sigma_y` (module doc).
    fn dissipation(&self, e_n: f64, e: f64) -> f64 {
        let de = e - e_n;
        let d = self.saturation_exponent;
        let sat = if d > 0.0 {
            de + (-d * e_n).exp() * (-d * de).exp_m1() / d
        } else {
            0.0
        };
        self.yield_stress * de
            + (self.saturation_stress - self.yield_stress) * sat
            + 0.5 * self.hardening * (e * e - e_n * e_n)
    }

    /// The elastic part of the energy, `W_e(eps)` (module doc).
    fn elastic_energy(&self, eps: &[f64; 3]) -> f64 {
        let tr = eps[0] + eps[1] + eps[2];
        let je2 = (2.0 * tr).exp();
        self.mu * (eps[0] * eps[0] + eps[1] * eps[1] + eps[2] * eps[2]) + 0.25 * self.lambda * (je2 - 1.0)
            - 0.5 * self.lambda * tr
    }

    /// One increment from the history `hist` to the total in-plane
    /// deformation gradient `f` (`F_33 = 1`): stress, consistent tangent,
    /// updated history (module doc, steps 1-6). Does not validate the
    /// parameters (call [`J2::validate`] once).
    pub fn evaluate(&self, f: &Mat2, hist: &History) -> Result<J2State, PlasticityError> {
        if !is_finite(f) {
            return Err(PlasticityError::NonFinite);
        }
        let j = det(f);
        if !(j > 0.0) || !j.is_finite() {
            return Err(PlasticityError::NonPositiveJ { j });
        }
        hist.check()?;
        let (mu, lambda) = (self.mu, self.lambda);
        // 1. Elastic predictor.
        let c = crate::mechanics::tensor::sym(&hist.cp_inv);
        let btr = crate::mechanics::tensor::sym(&(f * c * f.transpose()));
        let b33 = hist.cp_inv33;
        // 2. Principal values, closed form.
        let eig = sym_eig(&btr);
        let dl = 2.0 * (0.5 * (btr[(0, 0)] - btr[(1, 1)])).hypot(btr[(0, 1)]); // x1 - x2 >= 0
        let (x1, x2) = (eig.l1, eig.l2);
        if !(x2 > 0.0) {
            return Err(PlasticityError::InvalidHistory {
                what: "trial b_e is not positive definite",
            });
        }
        let v = [eig.v1[0], eig.v1[1]];
        let w = [-v[1], v[0]];
        let eps_tr = [0.5 * x1.ln(), 0.5 * x2.ln(), 0.5 * b33.ln()];
        let tr = eps_tr[0] + eps_tr[1] + eps_tr[2];
        // 3. Trial deviator and yield check.
        let mut s_tr = [0.0; 3];
        for a in 0..3 {
            s_tr[a] = 2.0 * mu * (eps_tr[a] - tr / 3.0);
        }
        let norm_tr = (s_tr[0] * s_tr[0] + s_tr[1] * s_tr[1] + s_tr[2] * s_tr[2]).sqrt();
        let e_n = hist.eqps;
        let phi_tr = norm_tr - SQRT_2_3 * self.flow_stress(e_n);
        // 4. Scalar consistency equation.
        let mut dgamma = 0.0;
        let mut slope = 0.0;
        if phi_tr > 0.0 {
            let mut it = 0;
            loop {
                let e = e_n + SQRT_2_3 * dgamma;
                let g = norm_tr - 2.0 * mu * dgamma - SQRT_2_3 * self.flow_stress(e);
                slope = self.flow_stress_slope(e);
                let dg = g / (2.0 * mu + 2.0 / 3.0 * slope);
                dgamma += dg;
                it += 1;
                if dg.abs() <= 1e-15 * dgamma.abs() || g.abs() <= 1e-15 * norm_tr {
                    break;
                }
                if it >= 60 || !dgamma.is_finite() {
                    return Err(PlasticityError::NoConvergence {
                        iterations: it,
                        residual: g,
                    });
                }
            }
            slope = self.flow_stress_slope(e_n + SQRT_2_3 * dgamma);
        }
        let n = if phi_tr > 0.0 {
            [s_tr[0] / norm_tr, s_tr[1] / norm_tr, s_tr[2] / norm_tr]
        } else {
            [0.0; 3]
        };
        // 5. Exponential return in log stretches.
        let mut eps = eps_tr;
        for a in 0..3 {
            eps[a] -= dgamma * n[a];
        }
        let e = e_n + SQRT_2_3 * dgamma;
        let je2 = (2.0 * tr).exp();
        let p_vol = 0.5 * lambda * (je2 - 1.0);
        let mut tau_p = [0.0; 3];
        for a in 0..3 {
            tau_p[a] = 2.0 * mu * eps[a] + p_vol;
        }
        // 6. Update b_e, C_p^{-1}.
        let m1 = Mat2::new(v[0] * v[0], v[0] * v[1], v[1] * v[0], v[1] * v[1]);
        let m2 = Mat2::new(w[0] * w[0], w[0] * w[1], w[1] * w[0], w[1] * w[1]);
        let be = m1 * (2.0 * eps[0]).exp() + m2 * (2.0 * eps[1]).exp();
        let be33 = (2.0 * eps[2]).exp();
        let finv = inverse(f).ok_or(PlasticityError::NonPositiveJ { j })?;
        let cp_new = crate::mechanics::tensor::sym(&(finv * be * finv.transpose()));
        let tau = m1 * tau_p[0] + m2 * tau_p[1];
        // Algorithmic moduli a_AB = d tau_A / d eps_B^tr.
        let beta = if phi_tr > 0.0 {
            1.0 - 2.0 * mu * dgamma / norm_tr
        } else {
            1.0
        };
        let gbar = if phi_tr > 0.0 {
            2.0 * mu / (2.0 * mu + 2.0 / 3.0 * slope) - (1.0 - beta)
        } else {
            0.0
        };
        let kk = 2.0 * mu / 3.0 + lambda * je2;
        let mut a = [[0.0; 3]; 3];
        for p in 0..3 {
            for q in 0..3 {
                let d = if p == q { 1.0 } else { 0.0 };
                a[p][q] = kk + 2.0 * mu * beta * (d - 1.0 / 3.0) - 2.0 * mu * gbar * n[p] * n[q];
            }
        }
        // gamma_12 through phi(x1, x2) = ln1p(d/x2) / (2 d), smooth at d = 0.
        let phi12 = if dl > 0.0 {
            0.5 * (dl / x2).ln_1p() / dl
        } else {
            0.5 / x2
        };
        let gamma12 = 2.0 * mu * beta * (x1 + x2) * phi12 - (tau_p[0] + tau_p[1]);
        // Columns of the Kirchhoff-based Voigt tangent and the tau33 row.
        let units = [
            Mat2::new(1.0, 0.0, 0.0, 0.0),
            Mat2::new(0.0, 0.0, 0.0, 1.0),
            Mat2::new(0.0, 0.5, 0.5, 0.0),
        ];
        let quad = |x: &[f64; 2], d: &Mat2, y: &[f64; 2]| {
            x[0] * (d[(0, 0)] * y[0] + d[(0, 1)] * y[1]) + x[1] * (d[(1, 0)] * y[0] + d[(1, 1)] * y[1])
        };
        let vw = Mat2::new(
            2.0 * v[0] * w[0],
            v[0] * w[1] + w[0] * v[1],
            v[1] * w[0] + w[1] * v[0],
            2.0 * v[1] * w[1],
        );
        let mut ct = Matrix3::zeros();
        let mut c33 = Vector3::zeros();
        for (col, d) in units.iter().enumerate() {
            let md = [quad(&v, d, &v), quad(&w, d, &w)];
            let x12 = quad(&v, d, &w);
            let c1 = (a[0][0] - 2.0 * tau_p[0]) * md[0] + a[0][1] * md[1];
            let c2 = a[1][0] * md[0] + (a[1][1] - 2.0 * tau_p[1]) * md[1];
            let cd = m1 * c1 + m2 * c2 + vw * (gamma12 * x12);
            ct[(0, col)] = cd[(0, 0)];
            ct[(1, col)] = cd[(1, 1)];
            ct[(2, col)] = 0.5 * (cd[(0, 1)] + cd[(1, 0)]);
            c33[col] = a[2][0] * md[0] + a[2][1] * md[1];
        }
        let elastic_energy = self.elastic_energy(&eps);
        let energy = elastic_energy + if dgamma > 0.0 { self.dissipation(e_n, e) } else { 0.0 };
        Ok(J2State {
            j,
            energy,
            elastic_energy,
            tau,
            sigma: tau / j,
            tau33: tau_p[2],
            sigma33: tau_p[2] / j,
            tangent: VoigtTangent(ct / j),
            tangent33: c33 / j,
            delta_gamma: dgamma,
            history: History {
                cp_inv: cp_new,
                cp_inv33: be33,
                eqps: e,
            },
            be,
            be33,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;

    fn model() -> J2 {
        J2 {
            mu: 925.0,
            lambda: 2160.0,
            yield_stress: 20.0,
            hardening: 50.0,
            saturation_stress: 35.0,
            saturation_exponent: 12.0,
        }
    }

    #[test]
    fn parameters_are_checked_with_their_names() {
        assert!(model().validate().is_ok());
        assert!(J2::new(925.0, 2160.0, 20.0).validate().is_ok());
        let cases: [(&str, J2); 6] = [
            ("mu", J2 { mu: 0.0, ..model() }),
            (
                "lambda",
                J2 {
                    lambda: -1.0,
                    ..model()
                },
            ),
            (
                "yield_stress",
                J2 {
                    yield_stress: f64::NAN,
                    ..model()
                },
            ),
            (
                "hardening",
                J2 {
                    hardening: -1.0,
                    ..model()
                },
            ),
            (
                "saturation_stress",
                J2 {
                    saturation_stress: 10.0,
                    ..model()
                },
            ),
            (
                "saturation_exponent",
                J2 {
                    saturation_exponent: f64::INFINITY,
                    ..model()
                },
            ),
        ];
        for (name, m) in cases {
            let e = m.validate().unwrap_err();
            assert!(
                matches!(e, PlasticityError::InvalidParameter { name: n, .. } if n == name),
                "{e}"
            );
            assert!(e.to_string().contains(name), "{e}");
        }
    }

    #[test]
    fn flow_stress_and_dissipation_agree() {
        let m = model();
        assert_eq!(m.flow_stress(0.0), m.yield_stress);
        assert!((m.flow_stress(1e3) - (m.saturation_stress + m.hardening * 1e3)).abs() < 1e-9);
        let mut rng = Rng(5);
        for _ in 0..50 {
            let e0 = 0.3 * rng.f();
            let e1 = e0 + 0.3 * rng.f();
            let h = 1e-6;
            let fd = (m.flow_stress(e1 + h) - m.flow_stress(e1 - h)) / (2.0 * h);
            assert!((fd - m.flow_stress_slope(e1)).abs() < 1e-6 * m.flow_stress_slope(e1));
            let fd = (m.dissipation(e0, e1 + h) - m.dissipation(e0, e1 - h)) / (2.0 * h);
            assert!((fd - m.flow_stress(e1)).abs() < 1e-6 * m.flow_stress(e1));
        }
        assert_eq!(J2::new(1.0, 1.0, 2.0).dissipation(0.5, 1.5), 2.0);
    }

    #[test]
    fn bad_input_is_an_error_not_a_nan() {
        let m = model();
        let h = History::virgin();
        assert!(matches!(
            m.evaluate(&Mat2::new(1.0, 0.0, 0.0, -1.0), &h),
            Err(PlasticityError::NonPositiveJ { .. })
        ));
        assert!(matches!(
            m.evaluate(&Mat2::new(f64::NAN, 0.0, 0.0, 1.0), &h),
            Err(PlasticityError::NonFinite)
        ));
        let bad = History { eqps: -1.0, ..h };
        assert!(matches!(
            m.evaluate(&Mat2::identity(), &bad),
            Err(PlasticityError::InvalidHistory { .. })
        ));
        let bad = History {
            cp_inv: Mat2::new(1.0, 2.0, 2.0, 1.0),
            ..h
        };
        assert!(matches!(
            m.evaluate(&Mat2::identity(), &bad),
            Err(PlasticityError::InvalidHistory { .. })
        ));
        let bad = History {
            cp_inv: Mat2::new(1.0, 0.1, 0.0, 1.0),
            ..h
        };
        assert!(m.evaluate(&Mat2::identity(), &bad).is_err());
    }

    #[test]
    fn zero_stress_and_isotropic_tangent_at_identity() {
        let m = model();
        let s = m.evaluate(&Mat2::identity(), &History::virgin()).unwrap();
        assert_eq!(s.tau, Mat2::zeros());
        assert_eq!(s.tau33, 0.0);
        assert_eq!(s.energy, 0.0);
        assert!(!s.plastic());
        // c = lambda I(x)I + 2 mu II at the reference state.
        let (l, mu) = (m.lambda, m.mu);
        let expect = Matrix3::new(l + 2.0 * mu, l, 0.0, l, l + 2.0 * mu, 0.0, 0.0, 0.0, mu);
        assert!((s.tangent.0 - expect).norm() < 1e-12 * expect.norm(), "{}", s.tangent.0);
    }
}
