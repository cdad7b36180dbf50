//! Contact accuracy against Hertz' line contact (docs/method.md §7 (contact between pieces)): a
//! rigid cylinder of radius `R` (a polygon of many vertices) pressed
//! frictionlessly into an elastic block, plane strain, small strain. With the
//! force per thickness `P` the tool carries, Hertz gives the half-width and
//! the peak pressure
//!
//! `a = sqrt(4 P R / (pi E*))`, `p0 = 2 P / (pi a)`, `E* = E / (1 - nu^2)`.
//!
//! Measured from the contact forces `f_i` at the particles (positions `x_i`
//! from the cylinder's axis): `a` from the pressure's second moment
//! (`sum x^2 f / sum f = a^2 / 4` for the elliptic Hertz pressure), `p0` from
//! the force of the particle under the axis over its share of the surface.
//! Half the block is modelled (rollers on the symmetry line). The errors
//! fall under refinement with a fitted rate; `PFEM_STRESS=long` adds a finer
//! mesh.

use crate::support::{grid, MAT};
use pfem::mechanics::contact::{StepContact, ToolPath};
use pfem::mechanics::newton::{solve_step, Prescribed, Reuse, StepProblem};
use pfem::Mat2;

const W: f64 = 3.0; // half-width of the block
const HB: f64 = 3.0; // height
const R: f64 = 5.0; // cylinder radius
const DEPTH: f64 = 0.05; // the cylinder's travel below the block's top

/// `(a, p0)` measured and `(a, p0)` of Hertz for the measured force, with `n` cells across the half-width.
fn indent(n: usize) -> ([f64; 2], [f64; 2]) {
    let m = grid(n, n, W, HB, 0.0, 1);
    let h = W / n as f64;
    let mut presc = Vec::new();
    for (i, x) in m.x.iter().enumerate() {
        if x[1] == 0.0 {
            for comp in 0..2 {
                presc.push(Prescribed {
                    node: i as u32,
                    comp,
                    increment: 0.0,
                });
            }
        } else if x[0] == 0.0 {
            presc.push(Prescribed {
                node: i as u32,
                comp: 0,
                increment: 0.0,
            });
        }
    }
    // The cylinder's lowest point just touches the top at t = 0.
    let k = 4000;
    let polygon: Vec<_> = (0..k)
        .map(|j| {
            let th = -std::f64::consts::FRAC_PI_2 + 2.0 * std::f64::consts::PI * j as f64 / k as f64;
            [R * th.cos(), HB + R + R * th.sin()]
        })
        .collect();
    let tool = StepContact::new(
        ToolPath::new(polygon, [0.0, -DEPTH], 0.0, [0.0, 0.0]),
        0.0,
        1.0,
        None,
        MAT.mu,
        MAT.lambda,
        h,
    );
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let p = StepProblem::new(&m.x, &m.tris, &f_old, MAT, &presc).with_contact(Some(&tool));
    let sol = solve_step(&p, &mut Reuse::default()).expect("step converges");
    let c = sol.contact.unwrap();
    let (mut sum_f, mut sum_x2f, mut f_axis) = (0.0, 0.0, 0.0);
    for (i, f) in c.force.iter().enumerate() {
        if f[1] == 0.0 {
            continue;
        }
        let x = m.x[i][0] + sol.u[i][0];
        sum_f += -f[1]; // the tool pushes the particles down
        sum_x2f += x * x * -f[1];
        if m.x[i][0] == 0.0 {
            f_axis = -f[1];
        }
    }
    let p_full = 2.0 * sum_f; // both halves
    let a = 2.0 * (sum_x2f / sum_f).sqrt();
    let p0 = f_axis / (0.5 * h); // the axis particle carries half a spacing
    let (mu, la) = (MAT.mu, MAT.lambda);
    let e = mu * (3.0 * la + 2.0 * mu) / (la + mu);
    let nu = la / (2.0 * (la + mu));
    let e_star = e / (1.0 - nu * nu);
    let a_h = (4.0 * p_full * R / (std::f64::consts::PI * e_star)).sqrt();
    let p0_h = 2.0 * p_full / (std::f64::consts::PI * a_h);
    eprintln!(
        "hertz n {n} (h {h}): P {p_full:.4}, a {a:.5} vs {a_h:.5} ({:+.3} %), p0 {p0:.3} vs {p0_h:.3} ({:+.3} %), a/h {:.1}, {} in contact",
        100.0 * (a / a_h - 1.0),
        100.0 * (p0 / p0_h - 1.0),
        a_h / h,
        c.n_active
    );
    ([a, p0], [a_h, p0_h])
}

/// Least-squares slope of `ln e` against `ln h`.
fn rate(h: &[f64], e: &[f64]) -> f64 {
    let n = h.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = (h.iter().map(|v| v.ln()).collect(), e.iter().map(|v| v.ln()).collect());
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

#[test]
fn cylinder_on_a_block_converges_to_hertz() {
    let mut ns = vec![15, 30, 60];
    if std::env::var("PFEM_STRESS").as_deref() == Ok("long") {
        ns.push(120);
    }
    let (mut hs, mut ea, mut ep) = (Vec::new(), Vec::new(), Vec::new());
    for &n in &ns {
        let (m, hz) = indent(n);
        hs.push(W / n as f64);
        ea.push((m[0] / hz[0] - 1.0).abs());
        ep.push((m[1] / hz[1] - 1.0).abs());
    }
    let (ra, rp) = (rate(&hs, &ea), rate(&hs, &ep));
    eprintln!("hertz: errors a {ea:?} (rate {ra:.2}), p0 {ep:?} (rate {rp:.2})");
    // Measured (n = 15, 30, 60, 120): a within 0.9, 1.3, 1.8, 1.3 % (a floor of
    // the model: finite block a/H = 0.15, p0/E* = 4 % strain), p0 off by
    // 14.3, 8.5, 4.6, 2.3 % (first order: rate 0.88 over the four).
    for (k, e) in ea.iter().enumerate() {
        assert!(*e < 0.025, "a off by {e} at h {}", hs[k]);
    }
    for k in 1..ep.len() {
        assert!(ep[k] < 0.7 * ep[k - 1], "p0 error does not fall: {ep:?}");
    }
    assert!(rp > 0.7, "p0 rate {rp}: {ep:?}");
    assert!(*ep.last().unwrap() < 0.05, "{ep:?}");
}
