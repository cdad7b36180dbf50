//! Implicit dynamics: the Bossak-Newmark time integrator with a lumped mass
//! (docs/method.md §13).
//!
//! **Scheme.** Bossak's modification of Newmark's method (W. L. Wood,
//! M. Bossak, O. C. Zienkiewicz, *An alpha modification of Newmark's
//! method*, International Journal for Numerical Methods in Engineering 15,
//! 1562–1566 (1980); the scheme of Kratos' PfemSolidMechanics). Over a time
//! step `h` from `(u_n, v_n, a_n)` the semi-discrete balance
//! `M a + f_int(x) = f_ext` is enforced at the end of the step with the
//! inertia taken at the Bossak point:
//!
//! `M ((1 - alpha_b) a_(n+1) + alpha_b a_n) + f_int(x_(n+1)) - f_ext = 0`,
//!
//! with Newmark's relations
//!
//! `x_(n+1) = x_n + h v_n + h^2 ((1/2 - beta) a_n + beta a_(n+1))`,
//! `v_(n+1) = v_n + h ((1 - gamma) a_n + gamma a_(n+1))`,
//!
//! and `gamma = 1/2 - alpha_b`, `beta = (1 - alpha_b)^2 / 4`, `alpha_b` in
//! `[-1/3, 0]`. The scheme is unconditionally stable and second-order
//! accurate for linear problems; its spectral radius at `h omega -> inf` is
//! `rho_inf = (1 + alpha_b) / (1 - alpha_b)`, so the scene gives
//! `solver.spectral_radius = rho_inf` in `[0.5, 1]` and
//! `alpha_b = (rho_inf - 1) / (rho_inf + 1)` ([`Bossak::from_spectral_radius`]).
//! `rho_inf = 1` (`alpha_b = 0`) is the trapezoidal rule (average
//! acceleration): no numerical damping, energy conserved exactly for a
//! linear free vibration and to second order in `h` otherwise;
//! `rho_inf < 1` damps the modes with `h omega >> 1` (the ones the mesh
//! cannot resolve) and barely touches the resolved ones. (Chung & Hulbert's
//! generalised-alpha, J. Appl. Mech. 60, 371–375 (1993), would add a second
//! parameter on the stiffness side; Bossak suffices here, as in Kratos.)
//!
//! **Unknowns.** Newton keeps solving for the positions `x`. With
//! `u = x - x_n` the acceleration is `a_(n+1) = (u - u~) / (beta h^2)`,
//! `u~ = h v_n + h^2 (1/2 - beta) a_n` (the predicted displacement), so the
//! effective residual is the static one plus the inertia force
//! `f_dyn,d = m_d ((1 - alpha_b) (u_d - u~_d) / (beta h^2) + alpha_b a_n,d)`
//! and the effective tangent is the static one plus
//! `c m_d` on the diagonal, `c = (1 - alpha_b) / (beta h^2)`. The inertia
//! force is the gradient of the potential
//! `Pi_dyn = sum_d m_d (c/2 (u_d - u~_d)^2 + alpha_b a_n,d u_d)`,
//! so the line search's energy check keeps working. A positive diagonal
//! added to a symmetric matrix keeps it symmetric, and the effective tangent
//! of every piece is positive definite for `h` small enough even where the
//! static one is singular (a piece with no support): Cholesky still applies.
//!
//! **Mass.** Row-sum lumped mass of the linear triangle: each of its three
//! nodes gets `rho A_X / 3`, `A_X = A_xi / det F_old` the triangle's area in
//! the reference configuration (so `rho` is the reference density and the
//! mass of a triangle does not change while it deforms). Lumped rather than
//! consistent: it keeps the pattern and the positive diagonal, gives the
//! initial acceleration without a solve, and for linear triangles its
//! frequency error is of the same order `O(h^2)` as the consistent mass's,
//! with the opposite sign. The mass of a particle is recomputed from the
//! step's triangles; remeshing moves mass between particles (the total is
//! the sum of the triangles' `rho A_X` and changes only with the mesh's
//! area).
//!
//! **Units.** pfem's units are N, mm, MPa = N/mm^2 and s; mass then comes in
//! t (tonnes, 1 N = 1 t mm / s^2) and density in t/mm^3 (steel: 7.85e-9).

use crate::Point;

/// The Bossak-Newmark parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bossak {
    /// `alpha_b` in `[-1/3, 0]`.
    pub alpha_b: f64,
    /// `beta = (1 - alpha_b)^2 / 4`.
    pub beta: f64,
    /// `gamma = 1/2 - alpha_b`.
    pub gamma: f64,
}

impl Bossak {
    /// The scheme of parameter `alpha_b` (`[-1/3, 0]`; not checked here).
    pub fn new(alpha_b: f64) -> Bossak {
        Bossak {
            alpha_b,
            beta: 0.25 * (1.0 - alpha_b) * (1.0 - alpha_b),
            gamma: 0.5 - alpha_b,
        }
    }

    /// The scheme with the spectral radius `rho_inf` (in `[0.5, 1]`) at
    /// infinite frequency: `alpha_b = (rho_inf - 1) / (rho_inf + 1)`.
    pub fn from_spectral_radius(rho_inf: f64) -> Bossak {
        Bossak::new((rho_inf - 1.0) / (rho_inf + 1.0))
    }

    /// `rho_inf = (1 + alpha_b) / (1 - alpha_b)`.
    pub fn spectral_radius(&self) -> f64 {
        (1.0 + self.alpha_b) / (1.0 - self.alpha_b)
    }
}

/// The dynamics of one load step: what [`crate::mechanics::newton`] needs
/// besides the static problem.
#[derive(Clone, Copy, Debug)]
pub struct Dynamics<'a> {
    /// Reference density `rho` (t/mm^3), > 0.
    pub density: f64,
    /// The step's time increment (s), > 0.
    pub dt: f64,
    /// The scheme.
    pub scheme: Bossak,
    /// Velocity per particle at the step's start (the rows of `xi`).
    pub v: &'a [Point],
    /// Acceleration per particle at the step's start; `None` (the first
    /// step): from the balance at the start, `a = M^-1 (f_ext - f_int(xi))`
    /// on the free dofs, 0 on the prescribed ones ([`initial_acceleration`]).
    pub a: Option<&'a [Point]>,
}

/// Lumped mass per dof `2 i + c` (both components of a particle alike):
/// `m_i = sum over the triangles at i of rho A_xi / (3 det F_old)`; 0 for a
/// particle in no triangle.
pub fn lumped_mass(areas_xi: &[f64], det_f_old: &[f64], triangles: &[[u32; 3]], n: usize, density: f64) -> Vec<f64> {
    let mut m = vec![0.0; 2 * n];
    for ((tri, &a), &j) in triangles.iter().zip(areas_xi).zip(det_f_old) {
        let w = density * (a / j) / 3.0;
        for &v in tri {
            m[2 * v as usize] += w;
            m[2 * v as usize + 1] += w;
        }
    }
    m
}

/// The initial acceleration `a_d = (f_ext,d - f_int,d) / m_d` on the dofs
/// with `free[d]` (and mass), 0 elsewhere; `residual = f_int - f_ext`.
pub fn initial_acceleration(residual: &[f64], mass: &[f64], free: &[bool]) -> Vec<f64> {
    (0..residual.len())
        .map(|d| {
            if free[d] && mass[d] > 0.0 {
                -residual[d] / mass[d]
            } else {
                0.0
            }
        })
        .collect()
}

/// The inertia of one time (sub-)step `h` from the start state
/// `(x_n, v_n, a_n)` (per dof): the force, tangent and potential added to the
/// static ones, and the update of `v`, `a` (module doc).
#[derive(Clone, Debug)]
pub struct Inertia {
    /// The scheme.
    pub scheme: Bossak,
    /// Time step `h`.
    pub h: f64,
    /// Lumped mass per dof.
    pub mass: Vec<f64>,
    /// Positions per dof at the step's start.
    pub x_n: Vec<f64>,
    /// Velocity per dof at the step's start.
    pub v_n: Vec<f64>,
    /// Acceleration per dof at the step's start.
    pub a_n: Vec<f64>,
    /// `u~ = h v_n + h^2 (1/2 - beta) a_n` per dof.
    pub u_pred: Vec<f64>,
}

impl Inertia {
    /// The inertia of a step of length `h` from `(x_n, v_n, a_n)`.
    pub fn new(scheme: Bossak, h: f64, mass: Vec<f64>, x_n: Vec<f64>, v_n: Vec<f64>, a_n: Vec<f64>) -> Inertia {
        let k = h * h * (0.5 - scheme.beta);
        let u_pred = v_n.iter().zip(&a_n).map(|(v, a)| h * v + k * a).collect();
        Inertia {
            scheme,
            h,
            mass,
            x_n,
            v_n,
            a_n,
            u_pred,
        }
    }

    /// `c = (1 - alpha_b) / (beta h^2)`: the factor of the mass in the tangent.
    pub fn tangent_factor(&self) -> f64 {
        (1.0 - self.scheme.alpha_b) / (self.scheme.beta * self.h * self.h)
    }

    /// `a_(n+1) = (u - u~) / (beta h^2)` of dof `d` at position `x`.
    #[inline]
    pub fn acceleration(&self, d: usize, x: f64) -> f64 {
        (x - self.x_n[d] - self.u_pred[d]) / (self.scheme.beta * self.h * self.h)
    }

    /// The inertia force `m_d ((1 - alpha_b) a_(n+1) + alpha_b a_n)` of dof `d` at `x`.
    #[inline]
    pub fn force(&self, d: usize, x: f64) -> f64 {
        let ab = self.scheme.alpha_b;
        self.mass[d] * ((1.0 - ab) * self.acceleration(d, x) + ab * self.a_n[d])
    }

    /// The inertia potential `m_d (c/2 (u - u~)^2 + alpha_b a_n u)` of dof `d`
    /// at `x` (its derivative is [`Inertia::force`]).
    #[inline]
    pub fn potential(&self, d: usize, x: f64) -> f64 {
        let u = x - self.x_n[d];
        let e = u - self.u_pred[d];
        self.mass[d] * (0.5 * self.tangent_factor() * e * e + self.scheme.alpha_b * self.a_n[d] * u)
    }

    /// `(v_(n+1), a_(n+1))` of dof `d` at the converged position `x`.
    #[inline]
    pub fn update(&self, d: usize, x: f64) -> (f64, f64) {
        let a = self.acceleration(d, x);
        let g = self.scheme.gamma;
        (self.v_n[d] + self.h * ((1.0 - g) * self.a_n[d] + g * a), a)
    }
}

/// The velocity a particle keeps when it leaves the mesh (docs/method.md
/// §13 (released particles), `tool.release_material`): the mean velocity of the material around
/// it in the mesh it leaves, the area-weighted mean of the mean velocities
/// of its triangles,
///
/// `v_rel,i = v_i + sum_(T at i) A_T dv_T / sum_(T at i) A_T`,
/// `dv_T = 1/3 sum_(j in T) (v_j - v_i)`
///
/// (`A_T` the triangle's area at `x`; written as `v_i` plus a mean of
/// differences so that a uniform velocity is returned exactly, bit for bit),
/// and `v_i` itself for a particle in no triangle (or in triangles of no
/// area). Its own last velocity is the Newmark update of the step's motion,
/// which for a particle the contact has just pushed (or the tool's cut has
/// just freed) is the jump of a fraction of a spacing in one time step; the
/// material around it carries the motion the body had.
pub fn material_velocity(x: &[Point], triangles: &[[u32; 3]], v: &[Point]) -> Vec<Point> {
    let n = v.len();
    let mut sum = vec![[0.0; 2]; n];
    let mut area = vec![0.0; n];
    for t in triangles {
        let [a, b, c] = t.map(|i| x[i as usize]);
        let at = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs();
        for &i in t {
            let vi = v[i as usize];
            // Differences to v_i: with a uniform velocity every term is 0 exactly.
            let d = [
                (v[t[0] as usize][0] - vi[0]) + (v[t[1] as usize][0] - vi[0]) + (v[t[2] as usize][0] - vi[0]),
                (v[t[0] as usize][1] - vi[1]) + (v[t[1] as usize][1] - vi[1]) + (v[t[2] as usize][1] - vi[1]),
            ];
            sum[i as usize][0] += at * d[0] / 3.0;
            sum[i as usize][1] += at * d[1] / 3.0;
            area[i as usize] += at;
        }
    }
    (0..n)
        .map(|i| {
            if area[i] > 0.0 {
                [v[i][0] + sum[i][0] / area[i], v[i][1] + sum[i][1] / area[i]]
            } else {
                v[i]
            }
        })
        .collect()
}

/// Kinetic energy `1/2 sum_d m_d v_d^2`.
pub fn kinetic_energy(mass: &[f64], v: &[f64]) -> f64 {
    0.5 * mass.iter().zip(v).map(|(m, v)| m * v * v).sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One dof, `m a + k u = 0`: the Bossak step in closed form. With
    /// `alpha_b = 0` (trapezoidal rule) the energy `m v^2/2 + k u^2/2` is the
    /// same after every step; with `alpha_b < 0` it decays, and the decay per
    /// step grows with `h omega`.
    fn sdof(scheme: Bossak, h: f64, steps: usize) -> f64 {
        let (m, k) = (2.0, 8.0);
        let (mut u, mut v) = (0.0, 1.0);
        let mut a = -k * u / m;
        for _ in 0..steps {
            let inertia = Inertia::new(scheme, h, vec![m], vec![u], vec![v], vec![a]);
            // Linear: solve m c (x - u - u~) + m alpha_b a_n... exactly:
            // R(x) = force(x) + k x = 0, R' = m c + k.
            let c = inertia.tangent_factor();
            let r0 = inertia.force(0, u) + k * u;
            let x = u - r0 / (m * c + k);
            let (vn, an) = inertia.update(0, x);
            u = x;
            v = vn;
            a = an;
        }
        0.5 * m * v * v + 0.5 * k * u * u
    }

    #[test]
    fn trapezoidal_rule_conserves_linear_energy_and_bossak_damps_high_modes() {
        let e0 = 0.5 * 2.0;
        let omega = 2.0; // sqrt(k/m)
        for h in [0.01, 0.3, 3.0] {
            let e = sdof(Bossak::new(0.0), h / omega, 200);
            assert!((e - e0).abs() < 1e-12 * e0, "h omega {h}: energy {e} vs {e0}");
        }
        let damped = Bossak::from_spectral_radius(0.5);
        assert!((damped.spectral_radius() - 0.5).abs() < 1e-15);
        assert!((damped.alpha_b + 1.0 / 3.0).abs() < 1e-15);
        let low = sdof(damped, 0.01 / omega, 100) / e0;
        let high = sdof(damped, 30.0 / omega, 10) / e0;
        assert!(low > 0.999, "resolved mode keeps its energy: {low}");
        assert!(high < 1e-4, "unresolved mode is damped: {high}");
    }

    #[test]
    fn force_is_the_derivative_of_the_potential() {
        let i = Inertia::new(Bossak::new(-0.2), 0.1, vec![3.0], vec![1.0], vec![0.5], vec![-2.0]);
        for x in [0.7, 1.0, 1.3] {
            let h = 1e-6;
            let fd = (i.potential(0, x + h) - i.potential(0, x - h)) / (2.0 * h);
            assert!((fd - i.force(0, x)).abs() < 1e-7 * i.force(0, x).abs().max(1.0));
        }
        let c = i.tangent_factor();
        let fd = (i.force(0, 1.2) - i.force(0, 1.1)) / 0.1;
        assert!((fd - 3.0 * c).abs() < 1e-9 * c);
    }

    /// A body in uniform motion releases its particles with that motion,
    /// bit for bit (random mesh, random non-representable velocity); a
    /// jumped particle takes the mean of its triangles; a particle in no
    /// triangle keeps its own.
    #[test]
    fn material_velocity_keeps_uniform_motion_exactly() {
        let mut rng = crate::testing::Rng(13);
        let x: Vec<Point> = (0..60).map(|_| [rng.f(), rng.f()]).collect();
        let tris: Vec<[u32; 3]> = (0..80)
            .map(|_| [rng.below(59) as u32, rng.below(59) as u32, rng.below(59) as u32])
            .collect();
        let u = [0.1 + rng.f(), -0.3 - 7.0 * rng.f()];
        let v = vec![u; 60];
        assert!(material_velocity(&x, &tris, &v).iter().all(|&w| w == u));
        // Particle 59 is in no triangle: it keeps its velocity.
        let mut v2 = v.clone();
        v2[59] = [123.0, -4.0];
        assert_eq!(material_velocity(&x, &tris, &v2)[59], [123.0, -4.0]);
        // A fan of two equal triangles around particle 0 at the origin; particle 0 jumped.
        let x = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]];
        let tris = [[0, 1, 2], [0, 2, 3]];
        let v = [[500.0, 0.0], [1.0, 2.0], [1.0, 2.0], [1.0, 2.0]];
        let w = material_velocity(&x, &tris, &v)[0];
        // Each triangle's mean: (500 + 2)/3 in x, 4/3 in y.
        assert!(
            (w[0] - 502.0 / 3.0).abs() < 1e-12 && (w[1] - 4.0 / 3.0).abs() < 1e-12,
            "{w:?}"
        );
    }

    #[test]
    fn lumped_mass_is_a_third_of_each_triangle() {
        let m = lumped_mass(&[1.0, 2.0], &[1.0, 2.0], &[[0, 1, 2], [1, 3, 2]], 5, 3.0);
        assert_eq!(m, vec![1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 1.0, 1.0, 0.0, 0.0]);
    }
}
