//! Finite-strain J2 plasticity at the material point (`mechanics::plasticity`,
//! docs/method.md §12) against its oracles: finite differences of the
//! incremental energy and of the stress over random load/unload paths,
//! the Hencky closed form below yield, isochoric flow, one step = many steps
//! on proportional paths, plane-strain closed forms, objectivity and the
//! equal-eigenvalue limit of the tangent.

use pfem::mechanics::material::NeoHooke;
use pfem::mechanics::plasticity::{History, J2State, J2};
use pfem::mechanics::tensor::{det, inverse};
use pfem::testing::Rng;
use pfem::Mat2;

const MU: f64 = 925.0;
const LAMBDA: f64 = 2160.0;

fn perfect() -> J2 {
    J2::new(MU, LAMBDA, 20.0)
}
fn linear() -> J2 {
    J2 {
        hardening: 150.0,
        ..perfect()
    }
}
fn saturating() -> J2 {
    J2 {
        hardening: 40.0,
        saturation_stress: 45.0,
        saturation_exponent: 15.0,
        ..perfect()
    }
}

fn rot(t: f64) -> Mat2 {
    Mat2::new(t.cos(), -t.sin(), t.sin(), t.cos())
}

fn rand_mat(rng: &mut Rng) -> Mat2 {
    Mat2::new(rng.s(), rng.s(), rng.s(), rng.s())
}

/// A seeded random path of 80 steps from `I`: 40 steps of a drift (yielding),
/// 20 back (elastic unloading, then reverse yielding) and 20 of noise.
fn random_path(seed: u64) -> Vec<Mat2> {
    let mut rng = Rng(seed);
    let drift = rand_mat(&mut rng) * 0.004;
    let mut f = Mat2::identity();
    let mut path = Vec::new();
    for k in 0..80 {
        let dir = if k < 40 {
            1.0
        } else if k < 60 {
            -1.0
        } else {
            0.0
        };
        f += drift * dir + rand_mat(&mut rng) * 0.0015;
        assert!(det(&f) > 0.5);
        path.push(f);
    }
    path
}

/// Central difference of the Kirchhoff stress along `df` (relative step `h`).
fn fd_tau(m: &J2, f: &Mat2, df: &Mat2, hist: &History, h: f64) -> Option<(Mat2, f64)> {
    let p = m.evaluate(&(f + df * h), hist).unwrap();
    let q = m.evaluate(&(f - df * h), hist).unwrap();
    if p.plastic() != q.plastic() {
        return None; // the pair straddles the yield surface: the tangent jumps there
    }
    Some(((p.tau - q.tau) / (2.0 * h), (p.tau33 - q.tau33) / (2.0 * h)))
}

/// The tangent's prediction `d tau = J c : sym(l) + l tau + tau l^T`, `l = dF F^{-1}`.
fn tangent_tau(s: &J2State, f: &Mat2, df: &Mat2) -> (Mat2, f64) {
    let l = df * inverse(f).unwrap();
    let sl = (l + l.transpose()) * 0.5;
    let d = s.tangent.contract(&l) * s.j + l * s.tau + s.tau * l.transpose();
    let ev = nalgebra::Vector3::new(sl[(0, 0)], sl[(1, 1)], 2.0 * sl[(0, 1)]);
    (d, s.j * s.tangent33.dot(&ev))
}

/// The stress is the derivative of the incremental energy, `P = dW_inc/dF`,
/// and the tangent the derivative of the stress, by central differences
/// (relative 1e-6) along random paths that yield, unload elastically and
/// yield in reverse, for the three hardening laws.
#[test]
fn stress_and_tangent_match_finite_differences_on_random_paths() {
    for (mi, m) in [perfect(), linear(), saturating()].iter().enumerate() {
        for seed in 0..4u64 {
            let mut hist = History::virgin();
            let (mut n_plastic, mut n_elastic, mut n_skipped) = (0, 0, 0);
            let (mut worst_p, mut worst_c) = (0.0f64, 0.0f64);
            let mut unloaded_after_yield = false;
            let mut rng = Rng(100 + seed);
            for f in random_path(10 * mi as u64 + seed) {
                let s = m.evaluate(&f, &hist).unwrap();
                if s.plastic() {
                    n_plastic += 1;
                } else {
                    n_elastic += 1;
                    unloaded_after_yield |= hist.eqps > 0.0;
                }
                // P = dW_inc/dF.
                let h = 1e-7;
                let mut p_fd = Mat2::zeros();
                for i in 0..2 {
                    for j in 0..2 {
                        let mut e = Mat2::zeros();
                        e[(i, j)] = h;
                        let wp = m.evaluate(&(f + e), &hist).unwrap().energy;
                        let wm = m.evaluate(&(f - e), &hist).unwrap().energy;
                        p_fd[(i, j)] = (wp - wm) / (2.0 * h);
                    }
                }
                let tau_fd = p_fd * f.transpose();
                let scale = s.tau.norm().max(m.yield_stress);
                worst_p = worst_p.max((tau_fd - s.tau).norm() / scale);
                assert!(
                    (tau_fd - s.tau).norm() < 1e-6 * scale,
                    "model {mi} seed {seed}: tau {} vs fd {tau_fd}",
                    s.tau
                );
                // Tangent along random directions.
                for _ in 0..3 {
                    let df = rand_mat(&mut rng);
                    let Some((fd, fd33)) = fd_tau(m, &f, &df, &hist, 1e-7) else {
                        n_skipped += 1;
                        continue;
                    };
                    let (an, an33) = tangent_tau(&s, &f, &df);
                    worst_c = worst_c.max((fd - an).norm() / an.norm());
                    assert!(
                        (fd - an).norm() < 1e-6 * an.norm(),
                        "model {mi} seed {seed} plastic {}: fd {fd} an {an}",
                        s.plastic()
                    );
                    assert!((fd33 - an33).abs() < 1e-6 * an.norm(), "tau33: fd {fd33} an {an33}");
                }
                hist = s.history;
            }
            eprintln!(
                "model {mi} seed {seed}: {n_plastic} plastic, {n_elastic} elastic, {n_skipped} skipped; max rel err stress {worst_p:.1e}, tangent {worst_c:.1e}"
            );
            assert!(
                n_plastic >= 10 && n_elastic >= 5,
                "{n_plastic} plastic, {n_elastic} elastic"
            );
            assert!(unloaded_after_yield);
            assert!(n_skipped <= 2, "{n_skipped} straddling pairs");
        }
    }
}

/// Hencky's closed form, `tau = V diag(2 mu eps_A + lambda/2 (J^2 - 1)) V^T`
/// from an independent 3x3 eigen-decomposition of `b = diag(F F^T, 1)`.
fn hencky(f: &Mat2) -> (Mat2, f64) {
    let b = f * f.transpose();
    let b3 = nalgebra::Matrix3::new(b[(0, 0)], b[(0, 1)], 0.0, b[(1, 0)], b[(1, 1)], 0.0, 0.0, 0.0, 1.0);
    let e = nalgebra::SymmetricEigen::new(b3);
    let j = det(f);
    let p = 0.5 * LAMBDA * (j * j - 1.0);
    let d = nalgebra::Matrix3::from_diagonal(&e.eigenvalues.map(|x| MU * x.ln() + p));
    let t = e.eigenvectors * d * e.eigenvectors.transpose();
    (Mat2::new(t[(0, 0)], t[(0, 1)], t[(1, 0)], t[(1, 1)]), t[(2, 2)])
}

/// Below yield the model is hyperelastic: Hencky in the log stretches with
/// the paper's volumetric function (1e-12). It is not the neo-Hooke model of
/// `material.rs`: the two agree at small strain (same Lamé pair) and differ
/// at second order in the stress, `mu (exp(2 eps) - 1) - 2 mu eps = 2 mu eps^2 + ...`.
#[test]
fn below_yield_is_hencky_and_neo_hooke_to_first_order() {
    let big = J2::new(MU, LAMBDA, 1e9);
    let nh = NeoHooke { mu: MU, lambda: LAMBDA };
    let mut rng = Rng(21);
    for _ in 0..200 {
        let f = Mat2::identity() + rand_mat(&mut rng) * 0.4;
        if det(&f) < 0.3 {
            continue;
        }
        let s = big.evaluate(&f, &History::virgin()).unwrap();
        assert!(!s.plastic());
        let (t, t33) = hencky(&f);
        assert!((s.tau - t).norm() < 1e-12 * (t.norm() + MU), "{} vs {t}", s.tau);
        assert!((s.tau33 - t33).abs() < 1e-12 * (t.norm() + MU));
        assert_eq!(s.history.eqps, 0.0);
        assert!((s.history.cp_inv - Mat2::identity()).norm() < 1e-12);
    }
    // Against neo-Hooke: the difference falls as the square of the strain.
    let dir = Mat2::new(0.3, -0.7, 0.2, 0.5);
    let diff = |a: f64| {
        let f = Mat2::identity() + dir * a;
        (big.evaluate(&f, &History::virgin()).unwrap().tau - nh.kirchhoff(&f).unwrap()).norm()
    };
    let (d1, d2) = (diff(1e-2), diff(5e-3));
    let rate = (d1 / d2).log2();
    assert!((rate - 2.0).abs() < 0.05, "rate {rate}");
    assert!(d1 < 3.0 * MU * 1e-4, "{d1}");
}

/// Plastic flow is isochoric: `det C_p^{-1} = (det F_p)^{-2} = 1` (1e-12)
/// over long random paths; the history moves only when the step yields.
#[test]
fn plastic_flow_keeps_det_fp_one() {
    for seed in 0..6u64 {
        let m = saturating();
        let mut hist = History::virgin();
        for f in random_path(50 + seed) {
            let s = m.evaluate(&f, &hist).unwrap();
            assert!(
                (s.history.det_cp_inv() - 1.0).abs() < 1e-12,
                "{}",
                s.history.det_cp_inv()
            );
            // b_e = F C_p^{-1} F^T is the history that comes out.
            let be = f * s.history.cp_inv * f.transpose();
            assert!((be - s.be).norm() < 1e-12 * s.be.norm());
            assert!((s.history.cp_inv33 - s.be33).abs() < 1e-15);
            if !s.plastic() {
                assert!((s.history.cp_inv - hist.cp_inv).norm() < 1e-12);
                assert_eq!(s.history.eqps, hist.eqps);
            }
            hist = s.history;
        }
        assert!(hist.eqps > 0.0);
        assert!((hist.cp_inv - Mat2::identity()).norm() > 1e-3);
    }
}

/// On a proportional path (fixed principal axes, fixed direction of the
/// deviatoric log strain) the exponential radial return is exact for any
/// isotropic hardening law, the saturation law included: the flow direction
/// does not change and the yield condition holds at the end of every step,
/// so the sum of the steps' multipliers solves the one-step consistency
/// equation. 1 step and 100 steps agree to 1e-10 (the Newton tolerance).
#[test]
fn proportional_loading_one_step_equals_hundred_steps() {
    let axes = rot(0.37);
    for m in [perfect(), linear(), saturating()] {
        for (a, b) in [(0.15, -0.15), (0.12, -0.05), (-0.2, 0.03)] {
            let f_at = |t: f64| axes * Mat2::new((t * a).exp(), 0.0, 0.0, (t * b).exp()) * axes.transpose();
            let one = m.evaluate(&f_at(1.0), &History::virgin()).unwrap();
            let mut hist = History::virgin();
            let mut s = one;
            for k in 1..=100 {
                s = m.evaluate(&f_at(k as f64 / 100.0), &hist).unwrap();
                hist = s.history;
            }
            assert!(one.plastic());
            assert!(
                (one.tau - s.tau).norm() < 1e-10 * one.tau.norm(),
                "{} vs {}",
                one.tau,
                s.tau
            );
            assert!((one.tau33 - s.tau33).abs() < 1e-10 * one.tau.norm());
            assert!((one.history.eqps - s.history.eqps).abs() < 1e-10 * one.history.eqps);
            assert!((one.history.cp_inv - s.history.cp_inv).norm() < 1e-10);
        }
    }
}

/// Isochoric plane-strain stretch `F = Q diag(l, 1/l) Q^T`: elastic until
/// `2 sqrt(2) mu ln l = sqrt(2/3) yield_stress`; beyond, with perfect
/// plasticity, the in-plane stress difference is `2k`, `k = yield_stress/sqrt 3`,
/// and with linear hardening `H` it is `sqrt 2 sqrt(2/3) (yield_stress + H e)`,
/// `e = sqrt(2/3) (2 sqrt 2 mu ln l - sqrt(2/3) yield_stress) / (2 mu + 2H/3)`;
/// saturation hardening against a bisection of the consistency equation.
/// Out of plane `tau33 = 0` (no deviatoric flow there, `J = 1`).
#[test]
fn plane_strain_isochoric_closed_forms() {
    let q = rot(-0.8);
    let sy = 20.0;
    let ln_yield = sy / (2.0 * 3f64.sqrt() * MU);
    for m in [perfect(), linear(), saturating()] {
        for steps in [1usize, 37] {
            let mut hist = History::virgin();
            let mut s = None;
            let lnl_end = 0.08;
            for k in 1..=steps {
                let lnl = lnl_end * k as f64 / steps as f64;
                let f = q * Mat2::new(lnl.exp(), 0.0, 0.0, (-lnl).exp()) * q.transpose();
                let st = m.evaluate(&f, &hist).unwrap();
                hist = st.history;
                s = Some(st);
            }
            let s = s.unwrap();
            let t = q.transpose() * s.tau * q;
            let diff = t[(0, 0)] - t[(1, 1)];
            let strial = 2.0 * 2f64.sqrt() * MU * lnl_end;
            // sqrt(2) |s| with |s| = sqrt(2/3) sigma_y(e): solve for e by bisection.
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..200 {
                let e = 0.5 * (lo + hi);
                let g = strial - 2.0 * MU * e / (2.0f64 / 3.0).sqrt() - (2.0f64 / 3.0).sqrt() * m.flow_stress(e);
                if g > 0.0 {
                    lo = e;
                } else {
                    hi = e;
                }
            }
            let e = 0.5 * (lo + hi);
            let expect = 2f64.sqrt() * (2.0f64 / 3.0).sqrt() * m.flow_stress(e);
            assert!((diff - expect).abs() < 1e-10 * expect, "{diff} vs {expect}");
            assert!((s.history.eqps - e).abs() < 1e-10 * e);
            if m.hardening == 0.0 && m.saturation_exponent == 0.0 {
                let k = sy / 3f64.sqrt();
                assert!((diff - 2.0 * k).abs() < 1e-12 * k, "{diff} vs 2k = {}", 2.0 * k);
            }
            if m.saturation_exponent == 0.0 {
                let e_lin = (2.0f64 / 3.0).sqrt() * (strial - (2.0f64 / 3.0).sqrt() * sy)
                    / (2.0 * MU + 2.0 * m.hardening / 3.0);
                assert!((s.history.eqps - e_lin).abs() < 1e-12 * e_lin);
            }
            assert!(s.tau33.abs() < 1e-12 * expect, "{}", s.tau33);
            assert!((t[(0, 0)] + t[(1, 1)]).abs() < 1e-12 * expect);
            assert!(t[(0, 1)].abs() < 1e-12 * expect);
        }
        // Just below the yield stretch: elastic, difference 4 mu ln l.
        let lnl = 0.999 * ln_yield;
        let s = m
            .evaluate(&Mat2::new(lnl.exp(), 0.0, 0.0, (-lnl).exp()), &History::virgin())
            .unwrap();
        assert!(!s.plastic());
        assert!((s.tau[(0, 0)] - s.tau[(1, 1)] - 4.0 * MU * lnl).abs() < 1e-12 * MU);
        let lnl = 1.001 * ln_yield;
        assert!(m
            .evaluate(&Mat2::new(lnl.exp(), 0.0, 0.0, (-lnl).exp()), &History::virgin())
            .unwrap()
            .plastic());
    }
}

/// A superposed rotation `F -> Q F` rotates the stress and the tangent and
/// leaves the (material) history alone.
#[test]
fn objectivity() {
    let m = saturating();
    let mut rng = Rng(77);
    for seed in 0..3u64 {
        let mut hist = History::virgin();
        for f in random_path(200 + seed) {
            let q = rot(std::f64::consts::TAU * rng.f());
            let s = m.evaluate(&f, &hist).unwrap();
            let r = m.evaluate(&(q * f), &hist).unwrap();
            let scale = s.tau.norm().max(m.yield_stress);
            assert!((r.tau - q * s.tau * q.transpose()).norm() < 1e-12 * scale);
            assert!((r.tau33 - s.tau33).abs() < 1e-12 * scale);
            assert!((r.history.cp_inv - s.history.cp_inv).norm() < 1e-12);
            assert!((r.history.cp_inv33 - s.history.cp_inv33).abs() < 1e-12);
            assert!((r.history.eqps - s.history.eqps).abs() <= 1e-12 * s.history.eqps.max(1e-12));
            assert!((r.energy - s.energy).abs() < 1e-12 * (s.energy.abs() + m.yield_stress));
            let e = rand_mat(&mut rng);
            let e = (e + e.transpose()) * 0.5;
            let rot_c = q * s.tangent.contract(&(q.transpose() * e * q)) * q.transpose();
            assert!((r.tangent.contract(&e) - rot_c).norm() < 1e-10 * (MU + LAMBDA));
            hist = s.history;
        }
    }
}

/// Equal in-plane eigenvalues of `b_e^tr` (here `F = s Q`): the spectral
/// tangent has a removable singularity there. At the degenerate point and
/// next to it (eigenvalue gaps 1e-12 .. 1e-4) the tangent matches central
/// differences (1e-6) and is continuous; elastic and plastic
/// (the out-of-plane log stretch differs, so `s^tr != 0`).
#[test]
fn tangent_at_equal_eigenvalues() {
    let mut rng = Rng(8);
    for m in [linear(), saturating()] {
        for s_iso in [1.004, 1.08, 0.93] {
            for gap in [0.0, 1e-12, 1e-8, 1e-4] {
                let f = rot(0.6) * Mat2::new(s_iso * (1.0 + gap), 0.0, 0.0, s_iso) * rot(-0.2);
                let st = m.evaluate(&f, &History::virgin()).unwrap();
                assert_eq!(st.plastic(), s_iso != 1.004, "s = {s_iso}");
                for _ in 0..4 {
                    let df = rand_mat(&mut rng);
                    let (fd, fd33) = fd_tau(&m, &f, &df, &History::virgin(), 1e-6).unwrap();
                    let (an, an33) = tangent_tau(&st, &f, &df);
                    assert!(
                        (fd - an).norm() < 1e-6 * an.norm(),
                        "s {s_iso} gap {gap}: fd {fd} an {an}"
                    );
                    assert!((fd33 - an33).abs() < 1e-6 * an.norm());
                }
                if gap == 0.0 {
                    // The limit form: c_tau = a_12 I(x)I + (a_11 - a_12 - 2 tau_1) II on the plane.
                    let c = st.tangent.0 * st.j;
                    assert!((c[(0, 0)] - c[(1, 1)]).abs() < 1e-12 * c.norm());
                    assert!((c[(0, 0)] - c[(0, 1)] - 2.0 * c[(2, 2)]).abs() < 1e-10 * c.norm());
                    assert!(c[(0, 2)].abs() < 1e-12 * c.norm() && c[(1, 2)].abs() < 1e-12 * c.norm());
                }
            }
            // Continuity across the degenerate point.
            let c0 = m
                .evaluate(&(Mat2::identity() * s_iso), &History::virgin())
                .unwrap()
                .tangent
                .0;
            let c1 = m
                .evaluate(&Mat2::new(s_iso * (1.0 + 1e-9), 0.0, 0.0, s_iso), &History::virgin())
                .unwrap()
                .tangent
                .0;
            assert!((c0 - c1).norm() < 1e-7 * c0.norm(), "{c0} {c1}");
        }
    }
}
