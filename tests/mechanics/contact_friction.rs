//! Coulomb friction between the tool and the body (docs/method.md §7.5): a
//! block clamped at its bottom, pressed by a flat tool in one load step and
//! dragged sideways in the next (a keyframed path). Dragged far, every
//! particle under the tool slides and the tool carries a tangential force of
//! exactly `mu_f` times its normal force; dragged a little, the contact
//! sticks but at its two ends (the tangential force below `mu_f` times the
//! normal force, the particles moving with the tool), and the supports
//! carry the tool's force in both cases. Sliding, Newton converges
//! quadratically with the consistent (non-symmetric) slip tangent.

use crate::support::{grid, Mesh, MAT};
use pfem::mechanics::contact::{gap, Keyframe, StepContact, ToolPath};
use pfem::mechanics::newton::{solve_step, Prescribed, Reuse, StepProblem, StepSolution};
use pfem::{Mat2, Point};

const N: usize = 10;
const H: f64 = 0.1;

fn clamped_bottom(m: &Mesh) -> Vec<Prescribed> {
    let mut p = Vec::new();
    for (i, x) in m.x.iter().enumerate() {
        if x[1] == 0.0 {
            for comp in 0..2 {
                p.push(Prescribed {
                    node: i as u32,
                    comp,
                    increment: 0.0,
                });
            }
        }
    }
    p
}

/// Flat tool `[-0.5, 1.5] x [1, 1.5]`: down by `d` until t = 0.5, then
/// across by `drag` at that depth until t = 1.
fn path(d: f64, drag: f64) -> ToolPath {
    let polygon = vec![[-0.5, 1.0], [1.5, 1.0], [1.5, 1.5], [-0.5, 1.5]];
    ToolPath::keyframed(
        polygon,
        [0.0, 0.0],
        vec![
            Keyframe {
                t: 0.5,
                translate: [0.0, -d],
                rotate: 0.0,
            },
            Keyframe {
                t: 1.0,
                translate: [drag, -d],
                rotate: 0.0,
            },
        ],
    )
}

/// One load step of the tool from run load factor `t0` to `t1` on the
/// mesh at `xi` with `f_old`.
fn step(
    m: &Mesh,
    xi: &[Point],
    f_old: &[Mat2],
    path: &ToolPath,
    t0: f64,
    t1: f64,
    mu_f: f64,
) -> (StepSolution, StepContact) {
    let tool = StepContact::new(path.clone(), t0, t1, None, MAT.mu, MAT.lambda, H)
        .with_friction(mu_f)
        .with_mesh(xi, &m.tris);
    let presc = clamped_bottom(m);
    let mut p = StepProblem::new(xi, &m.tris, f_old, MAT, &presc).with_contact(Some(&tool));
    // The partial-slip case switches particles between stick and slip over
    // its iterations (29 of them): room for that.
    p.options.max_iter = 100;
    let mut sol = solve_step(&p, &mut Reuse::default()).expect("step converges");
    let rep = sol.contact.as_mut().unwrap();
    tool.complete_report(rep, xi, &sol.u);
    (sol, tool)
}

struct Dragged {
    /// Force of the body on the tool at the end of the drag.
    force: Point,
    /// Sum of the support reactions.
    reactions: Point,
    /// Particles in contact that slip, that stick.
    slipping: usize,
    sticking: usize,
    /// Largest tangential displacement of a sticking particle relative to the tool point it started the drag on.
    max_slip: f64,
    /// The drag step's Newton log.
    log: Vec<pfem::mechanics::newton::NewtonIter>,
}

fn press_and_drag(d: f64, drag: f64, mu_f: f64) -> Dragged {
    let m = grid(N, N, 1.0, 1.0, 0.0, 1);
    let p = path(d, drag);
    let f0 = vec![Mat2::identity(); m.tris.len()];
    let (s1, _) = step(&m, &m.x, &f0, &p, 0.0, 0.5, mu_f);
    let x1: Vec<Point> = m.x.iter().zip(&s1.u).map(|(a, u)| [a[0] + u[0], a[1] + u[1]]).collect();
    let (s2, tool) = step(&m, &x1, &s1.gauss_f, &p, 0.5, 1.0, mu_f);
    let x2: Vec<Point> = x1.iter().zip(&s2.u).map(|(a, u)| [a[0] + u[0], a[1] + u[1]]).collect();
    let rep = s2.contact.as_ref().unwrap();
    let eps = tool.eps;
    let (mut slipping, mut sticking, mut max_slip) = (0, 0, 0.0f64);
    for i in 0..x2.len() {
        let Some(gp) = gap(&rep.polygon, x2[i]) else { continue };
        let q = tool.carried(x1[i], 1.0);
        let wt = x2[i][0] - q[0]; // the tool's edge is horizontal: tangent = x
        if eps * wt.abs() >= mu_f * eps * gp.g * (1.0 - 1e-12) {
            slipping += 1;
        } else {
            sticking += 1;
            max_slip = max_slip.max(wt.abs());
        }
    }
    let reactions = s2.reactions.iter().fold([0.0, 0.0], |a, r| [a[0] + r[0], a[1] + r[1]]);
    eprintln!(
        "drag {drag}: force on the tool {:?}, ratio {:.6}, reactions {reactions:?}, slipping {slipping}, sticking {sticking}, max slip {max_slip:.3e}, newton iterations {}, sub-increments {}, cuts {}, last {:?}",
        rep.force_on_tool,
        rep.force_on_tool[0] / rep.force_on_tool[1],
        s2.log.len(),
        s2.sub_increments,
        s2.cuts,
        &s2.log[s2.log.len().saturating_sub(6)..].iter().map(|l| (l.residual_norm, l.step_length)).collect::<Vec<_>>()
    );
    Dragged {
        force: rep.force_on_tool,
        reactions,
        slipping,
        sticking,
        max_slip,
        log: s2.log.clone(),
    }
}

#[test]
fn dragged_far_the_block_slides_at_mu_times_the_normal_force() {
    let mu_f = 0.3;
    let r = press_and_drag(0.02, 0.2, mu_f);
    assert!(r.force[1] > 0.0, "pressed: {:?}", r.force);
    // Every top particle but a corner one is in contact, and all slide.
    assert!(
        r.sticking == 0 && r.slipping >= N,
        "{} slip, {} stick",
        r.slipping,
        r.sticking
    );
    // The tool drags +x; the body holds it back: force on the tool -x.
    let ratio = -r.force[0] / r.force[1];
    assert!((ratio - mu_f).abs() < 1e-9, "tangential / normal {ratio}");
    // The consistent slip tangent (not symmetric, solved by LU) converges
    // quadratically: in the last sub-increment, the order estimated from
    // three successive residuals above the round-off floor (1e-9 here) is
    // near 2 (measured 2.26; the symmetric stick part alone converged
    // linearly, by 0.15 per iteration, in 14 iterations against 6).
    // The consistent slip tangent (not symmetric, solved by LU) converges
    // quadratically: in the sub-increment that iterates (the first; the
    // later ones start converged from the predictor), the order estimated
    // from its three residuals above the round-off floor (1e-9 here) is
    // near 2 (measured 2.26: 1.27, 5.2e-3, 2.1e-8; the symmetric stick part
    // alone converged linearly, by 0.15 per iteration, in 14 iterations
    // against 6). Every solve of the drag is LU.
    let res: Vec<f64> = r
        .log
        .iter()
        .filter(|l| l.sub_increment == 0 && l.residual_norm > 1e-9)
        .map(|l| l.residual_norm)
        .collect();
    assert!(res.len() >= 3, "{:?}", r.log);
    let k = res.len() - 3;
    let order = (res[k + 2] / res[k + 1]).ln() / (res[k + 1] / res[k]).ln();
    assert!(order > 1.8, "convergence order {order}: {res:?}");
    assert!(r.log.len() <= 8, "{} iterations", r.log.len());
    assert!(
        r.log
            .iter()
            .all(|l| l.factorization == pfem::mechanics::linear_solver::Factorization::Lu),
        "sliding: LU"
    );
    for k in 0..2 {
        assert!(
            (r.reactions[k] - r.force[k]).abs() < 1e-6 * r.force[1],
            "{:?} vs {:?}",
            r.reactions,
            r.force
        );
    }
}

#[test]
fn dragged_a_little_the_contact_sticks() {
    let mu_f = 0.3;
    let drag = 0.002;
    let r = press_and_drag(0.02, drag, mu_f);
    // Partial slip (Cattaneo-Mindlin): only the particles at the two ends of
    // the contact, where the block's corners concentrate the shear, slide.
    assert!(
        r.slipping <= 2 && r.sticking >= N - 2,
        "{} slip, {} stick",
        r.slipping,
        r.sticking
    );
    let ratio = -r.force[0] / r.force[1];
    assert!(ratio > 0.0 && ratio < mu_f, "tangential / normal {ratio}");
    // The particles follow the tool: their slip is the penalty's elastic
    // slip f_t / eps, far below the drag.
    assert!(r.max_slip < 1e-2 * drag, "max slip {}", r.max_slip);
    for k in 0..2 {
        assert!(
            (r.reactions[k] - r.force[k]).abs() < 1e-6 * r.force[1],
            "{:?} vs {:?}",
            r.reactions,
            r.force
        );
    }
    // Frictionless, the same drag carries no tangential force at all.
    let r0 = press_and_drag(0.02, drag, 0.0);
    assert!(r0.force[0].abs() < 1e-9 * r0.force[1], "{:?}", r0.force);
}
