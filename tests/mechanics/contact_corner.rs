//! The tool's corners against the body's boundary segments (docs/method.md
//! §7.4): a sharp wedge pressed between two particles of a block's top. With
//! particles against the tool only, the tip ends inside a triangle; with the
//! corners, it stays outside every triangle, its penetration is below 1 % of
//! the spacing, the supports carry the tool's force and Newton converges
//! quadratically.

use crate::support::{grid, Mesh, MAT};
use pfem::mechanics::contact::{corner_inside_triangle, corner_penetration, BodyBoundary, StepContact, ToolPath};
use pfem::mechanics::newton::{solve_step, Prescribed, Reuse, StepProblem, StepSolution};
use pfem::{Mat2, Point};

const N: usize = 10; // cells per side of the unit block, spacing 0.1
const H: f64 = 0.1;

/// Bottom held in both dofs.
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

/// A sharp wedge (tip angle `2 atan(half_width / height)`) with its tip at
/// `(tip_x, tip_y)`, moving by `translate` over the step.
fn wedge(tip_x: f64, tip_y: f64, half_width: f64, translate: Point) -> StepContact {
    let polygon = vec![
        [tip_x, tip_y],
        [tip_x + half_width, tip_y + 0.5],
        [tip_x - half_width, tip_y + 0.5],
    ];
    let eps = 100.0 * (MAT.lambda + 2.0 * MAT.mu);
    StepContact::new(
        ToolPath::new(polygon, translate, 0.0, [0.0, 0.0]),
        0.0,
        1.0,
        Some(eps / H),
        MAT.mu,
        MAT.lambda,
        H,
    )
}

fn solve(m: &Mesh, tool: &StepContact) -> StepSolution {
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let presc = clamped_bottom(m);
    let p = StepProblem::new(&m.x, &m.tris, &f_old, MAT, &presc).with_contact(Some(tool));
    let mut sol = solve_step(&p, &mut Reuse::default()).expect("step converges");
    if let Some(rep) = sol.contact.as_mut() {
        tool.complete_report(rep, &m.x, &sol.u);
    }
    sol
}

fn end_positions(m: &Mesh, sol: &StepSolution) -> Vec<Point> {
    m.x.iter()
        .zip(&sol.u)
        .map(|(p, u)| [p[0] + u[0], p[1] + u[1]])
        .collect()
}

#[test]
fn sharp_tip_between_particles_stays_outside_the_triangles() {
    let m = grid(N, N, 1.0, 1.0, 0.0, 1);
    // Tip half-way between the top particles (0.5, 1) and (0.6, 1), 0.005
    // above; pushed 0.04 (0.4 spacings) down. Tip angle 2 atan(0.05/0.5) = 11.4 deg:
    // no particle is close enough to the tip to stop it.
    let (tip_x, tip_y, d) = (0.55, 1.005, 0.04);
    let without = wedge(tip_x, tip_y, 0.05, [0.0, -d]);
    let sol = solve(&m, &without);
    let x = end_positions(&m, &sol);
    let poly = &sol.contact.as_ref().unwrap().polygon;
    let inside = corner_inside_triangle(poly, &x, &m.tris, 0.01 * H);
    let body = BodyBoundary::of_mesh(&x, &m.tris);
    let pen_without = corner_penetration(poly, &x, &m.tris, &body);
    eprintln!("particles only: corner inside triangle {inside:?}, corner penetration {pen_without:.4e}");
    assert_eq!(inside.map(|c| c.0), Some(0), "the tip passes between the particles");
    assert!(pen_without > 0.3 * H);

    let with = without.clone().with_mesh(&m.x, &m.tris).with_corners(true);
    let sol = solve(&m, &with);
    let x = end_positions(&m, &sol);
    let c = sol.contact.as_ref().unwrap();
    let poly = &c.polygon;
    assert_eq!(corner_inside_triangle(poly, &x, &m.tris, 0.01 * H), None);
    // The tip sits on the top segment: its penetration (the report's largest,
    // corners included) below 1 % of the spacing, the same measured both ways.
    let pen = corner_penetration(poly, &x, &m.tris, &body);
    let (_, _, corner) = with.extra_forces(&m.x, &x);
    assert!((pen - corner).abs() < 1e-12, "{pen} vs {corner}");
    eprintln!(
        "with corners: corner penetration {corner:.4e} ({:.3} % of h), report max {:.4e}, force {:?}",
        100.0 * corner / H,
        c.max_penetration,
        c.force_on_tool
    );
    assert!(corner > 0.0 && corner < 0.01 * H, "corner {corner}");
    assert!(c.max_penetration >= corner);
    // Balance: the supports carry the tool's force (corner force included).
    let r: Point = sol.reactions.iter().fold([0.0, 0.0], |a, r| [a[0] + r[0], a[1] + r[1]]);
    assert!(c.force_on_tool[1] > 0.0);
    for k in 0..2 {
        assert!(
            (r[k] - c.force_on_tool[k]).abs() < 1e-7 * c.force_on_tool[1].abs(),
            "{r:?} vs {:?}",
            c.force_on_tool
        );
    }
    // Quadratic convergence in the last sub-increment (consistent tangent),
    // seen in the energy norm |R . du| (the residual norm, dominated by the
    // penalty's stiff direction, reaches its round-off floor first).
    let last_sub = sol.log.last().unwrap().sub_increment;
    let last: Vec<f64> = sol
        .log
        .iter()
        .filter(|l| l.sub_increment == last_sub && l.iteration > 0)
        .map(|l| l.energy_norm)
        .collect();
    // Values at the round-off floor of the energy (1e-15 of the first) say nothing about the rate.
    let last: Vec<f64> = last.iter().copied().filter(|&e| e > 1e-15 * last[0]).collect();
    eprintln!("energy norms of the last sub-increment: {last:?}");
    let k = last.len();
    assert!(k >= 3, "{last:?}");
    let (r0, r1, r2) = (last[k - 3], last[k - 2], last[k - 1]);
    assert!(r1 < 1e-2 * r0, "{last:?}");
    assert!(r2 / (r1 * r1) < 10.0 * r1 / (r0 * r0), "not quadratic: {last:?}");
}
