//! Rigid-tool contact on a block (docs/method.md §7): closed-form plane-strain
//! compression by a flat frictionless tool, penalty convergence, thin fast
//! tools, tool-held pieces, far tools, and the no-tool path.

use crate::support::{grid, Mesh, MAT};
use pfem::mechanics::contact::{gap, StepContact, ToolPath};
use pfem::mechanics::newton::{solve_step, NewtonOptions, Prescribed, Reuse, StepProblem, StepSolution};
use pfem::{Mat2, Point};

const W: f64 = 1.0;
const H: f64 = 1.0;
const N: usize = 10; // cells per side, spacing 0.1

fn block() -> Mesh {
    grid(N, N, W, H, 0.0, 1)
}

/// Rollers: bottom uy = 0, left ux = 0 (plus `extra`).
fn rollers(m: &Mesh) -> Vec<Prescribed> {
    let mut p = Vec::new();
    for (i, x) in m.x.iter().enumerate() {
        if x[1] == 0.0 {
            p.push(Prescribed {
                node: i as u32,
                comp: 1,
                increment: 0.0,
            });
        }
        if x[0] == 0.0 {
            p.push(Prescribed {
                node: i as u32,
                comp: 0,
                increment: 0.0,
            });
        }
    }
    p
}

/// Flat tool: `[-0.5, 1.5] x [bottom, bottom + thickness]`, moving down by `d` over the step.
fn flat_tool(bottom: f64, thickness: f64, d: f64, eps: f64) -> StepContact {
    let polygon = vec![
        [-0.5, bottom],
        [1.5, bottom],
        [1.5, bottom + thickness],
        [-0.5, bottom + thickness],
    ];
    StepContact {
        path: ToolPath {
            polygon,
            translate: [0.0, -d],
            rotate: 0.0,
            about: [0.0, 0.0],
            keys: Vec::new(),
        },
        t0: 0.0,
        t1: 1.0,
        eps,
        spacing: W / N as f64,
        k_stab: 1e-8 * (MAT.lambda + 2.0 * MAT.mu),
        friction: 0.0,
        body: None,
        corners: false,
    }
}

fn solve(m: &Mesh, presc: &[Prescribed], tool: Option<&StepContact>) -> StepSolution {
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let p = StepProblem::new(&m.x, &m.tris, &f_old, MAT, presc).with_contact(tool);
    solve_step(&p, &mut Reuse::default()).expect("step converges")
}

/// Homogeneous plane strain `F = diag(a, b)` with `sigma_xx = 0`: from
/// `tau_xx = mu (a^2 - 1) + lambda/2 (a^2 b^2 - 1) = 0` solved by a scalar
/// Newton on `a`; returns `(a, sigma_yy)`, `sigma_yy = tau_yy / (a b)`.
fn closed_form(b: f64) -> (f64, f64) {
    let (mu, la) = (MAT.mu, MAT.lambda);
    let mut a = 1.0f64;
    for _ in 0..50 {
        let f = mu * (a * a - 1.0) + 0.5 * la * (a * a * b * b - 1.0);
        let df = 2.0 * a * (mu + 0.5 * la * b * b);
        a -= f / df;
    }
    let j = a * b;
    (a, (mu * (b * b - 1.0) + 0.5 * la * (j * j - 1.0)) / j)
}

/// Force of the block on the tool for a homogeneous stretch `b`: `-sigma_yy a W` (upwards).
fn cf_force(b: f64) -> f64 {
    let (a, s) = closed_form(b);
    -s * a * W
}

fn top_nodes(m: &Mesh) -> Vec<usize> {
    (0..m.x.len()).filter(|&i| m.x[i][1] == H).collect()
}

/// Brute-force penetration of the final positions into the final tool.
fn brute_max_penetration(poly: &[Point], x: &[Point]) -> f64 {
    let mut worst: f64 = 0.0;
    for p in x {
        if pfem::mechanics::contact::inside(poly, *p) {
            let m = poly.len();
            let mut d = f64::INFINITY;
            for i in 0..m {
                let (a, b) = (poly[i], poly[(i + 1) % m]);
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                let s = (((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
                d = d.min((a[0] + s * ex - p[0]).hypot(a[1] + s * ey - p[1]));
            }
            worst = worst.max(d);
        }
    }
    worst
}

#[test]
fn flat_tool_compression_matches_closed_form() {
    let m = block();
    let presc = rollers(&m);
    let eps = 100.0 * (MAT.lambda + 2.0 * MAT.mu);
    for &d in &[0.05, 0.2] {
        let tool = flat_tool(H, 0.5, d, eps);
        let sol = solve(&m, &presc, Some(&tool));
        let c = sol.contact.as_ref().unwrap();
        let x: Vec<Point> =
            m.x.iter()
                .zip(&sol.u)
                .map(|(p, u)| [p[0] + u[0], p[1] + u[1]])
                .collect();
        // Exactly the top row is in contact, pushed out of the tool.
        let top = top_nodes(&m);
        assert_eq!(c.n_active, top.len());
        for &i in &top {
            assert!(c.gap[i] > 0.0 && c.force[i][0] == 0.0 && c.force[i][1] < 0.0);
        }
        // Reported penetration = brute force on the output, and it is small.
        let brute = brute_max_penetration(&c.polygon, &x);
        assert!(
            (brute - c.max_penetration).abs() <= 1e-15 * H,
            "{brute} vs {}",
            c.max_penetration
        );
        // Bracket: the top lies between y = H - d and H - d + g_max, so the
        // force lies between the closed forms of these two stretches.
        let (b_lo, b_hi) = ((H - d) / H, (H - d + c.max_penetration) / H);
        let (f_hi, f_lo) = (cf_force(b_lo), cf_force(b_hi));
        let f = c.force_on_tool[1];
        assert!(
            c.force_on_tool[0].abs() < 1e-9 * f,
            "lateral force {}",
            c.force_on_tool[0]
        );
        assert!(
            f >= f_lo * (1.0 - 1e-9) && f <= f_hi * (1.0 + 1e-9),
            "d {d}: force {f} not in [{f_lo}, {f_hi}]"
        );
        // Penetration to the penalty's accuracy: interior top particles carry
        // sigma h, so g ~ |sigma_yy| h / eps.
        let g_est = cf_force(b_lo) / W * tool.spacing / eps;
        assert!(
            c.max_penetration < 1.5 * g_est && c.max_penetration > 0.5 * g_est,
            "g {} vs estimate {g_est}",
            c.max_penetration
        );
        // Lateral expansion: the free right side sits at a W (closed form at the mean top height).
        let mean_top = top.iter().map(|&i| x[i][1]).sum::<f64>() / top.len() as f64;
        let (a, _) = closed_form(mean_top / H);
        for (i, p) in m.x.iter().enumerate() {
            if p[0] == W {
                assert!(
                    (x[i][0] - a * W).abs() < 2.0 * c.max_penetration,
                    "right side {} vs {}",
                    x[i][0],
                    a * W
                );
            }
        }
        // The support's force on the bottom (the reaction) equals the body's force on the tool.
        let bottom: f64 = (0..m.x.len())
            .filter(|&i| m.x[i][1] == 0.0)
            .map(|i| sol.reactions[i][1])
            .sum();
        assert!((bottom - f).abs() < 1e-8 * f, "bottom reaction {bottom} vs tool {f}");
        // The travel limit split the step: 0.5 h per sub-increment.
        assert_eq!(c.tool_sub_increments, (d / 0.05f64).round() as u32);
        assert!(sol.sub_increments >= c.tool_sub_increments);
        eprintln!(
            "d {d}: force {f:.6} in [{f_lo:.6}, {f_hi:.6}], max pen {:.3e} (est {g_est:.3e}), its {}",
            c.max_penetration,
            sol.log.len()
        );
    }
}

/// The penetration falls like 1/eps and the force error with it.
#[test]
fn penetration_falls_as_one_over_penalty() {
    let m = block();
    let presc = rollers(&m);
    let d = 0.1;
    let base = MAT.lambda + 2.0 * MAT.mu;
    let mut prev: Option<(f64, f64)> = None;
    for &c in &[1.0, 10.0, 100.0, 1000.0] {
        let eps = c * base;
        let sol = solve(&m, &presc, Some(&flat_tool(H, 0.5, d, eps)));
        let r = sol.contact.unwrap();
        let err = (r.force_on_tool[1] - cf_force((H - d) / H)).abs();
        eprintln!(
            "c {c}: max pen {:.4e}, eps*pen {:.4e}, force error {:.4e}",
            r.max_penetration,
            eps * r.max_penetration,
            err
        );
        if let Some((g0, e0)) = prev {
            let rate_g = g0 / r.max_penetration;
            let rate_e = e0 / err;
            // Ten times the penalty: ~ten times less (1/eps), with the
            // nonlinearity of the material at the lowest penalty.
            assert!(rate_g > 8.0 && rate_g < 12.0, "penetration ratio {rate_g}");
            assert!(rate_e > 8.0 && rate_e < 12.0, "force error ratio {rate_e}");
        }
        prev = Some((r.max_penetration, err));
    }
}

/// A tool thinner than the move of one step would pass through the top row
/// without the travel limit; with it the result equals the thick tool's.
#[test]
fn thin_fast_tool_does_not_pass_through() {
    let m = block();
    let presc = rollers(&m);
    let eps = 100.0 * (MAT.lambda + 2.0 * MAT.mu);
    let d = 0.15;
    let thin = flat_tool(H, 0.02, d, eps);
    // travel 0.15, limit min(0.1 / 2, 0.02 / 4) = 0.005.
    assert_eq!(thin.sub_increments(), 30);
    let sol = solve(&m, &presc, Some(&thin));
    let thick = solve(&m, &presc, Some(&flat_tool(H, 0.5, d, eps)));
    let (a, b) = (sol.contact.unwrap(), thick.contact.unwrap());
    eprintln!(
        "thin: {:?} {} {:?}; thick {:?}",
        a.force_on_tool,
        a.n_active,
        top_nodes(&m)
            .iter()
            .map(|&i| m.x[i][1] + sol.u[i][1])
            .collect::<Vec<_>>(),
        b.force_on_tool
    );
    assert_eq!(a.n_active, top_nodes(&m).len());
    for &i in &top_nodes(&m) {
        // Below the tool's bottom face (H - d), never above its top face.
        let y = m.x[i][1] + sol.u[i][1];
        assert!(y < H - d + 1e-3 && y > H - d - 1e-3, "top particle {i} at {y}");
    }
    assert!((a.force_on_tool[1] - b.force_on_tool[1]).abs() < 1e-6 * b.force_on_tool[1]);
}

/// A block with no support at all, pushed by the tool: not singular (the
/// stabilisation springs), it moves with the tool, is reported.
#[test]
fn piece_held_only_by_the_tool_is_pushed() {
    let m = block();
    let eps = 100.0 * (MAT.lambda + 2.0 * MAT.mu);
    let d = 0.1;
    let sol = solve(&m, &[], Some(&flat_tool(H, 0.5, d, eps)));
    let c = sol.contact.unwrap();
    assert!(sol.held_pieces.is_empty());
    assert_eq!(c.stabilised_pieces, 1);
    for u in &sol.u {
        assert!((u[1] + d).abs() < 1e-4 && u[0].abs() < 1e-4, "u {u:?}");
    }
    // The springs' force on the body balances the tool's (= minus the body's force on the tool).
    assert!(
        (c.force_on_tool[1] - c.stabilisation_force[1]).abs() < 1e-9,
        "{:?} vs {:?}",
        c.force_on_tool,
        c.stabilisation_force
    );
    assert!(c.force_on_tool[1] > 0.0);
    // Without a tool the same piece is held still.
    let none = solve(&m, &[], None);
    assert_eq!(none.held_pieces.len(), 1);
}

/// A tool that never reaches the body gives bit-for-bit the no-tool result,
/// however fast it moves; no tool at all is `solve_step`.
#[test]
fn far_tool_and_no_tool_are_exactly_the_plain_step() {
    let m = block();
    let mut presc = rollers(&m);
    for &i in &top_nodes(&m) {
        presc.push(Prescribed {
            node: i as u32,
            comp: 1,
            increment: -0.1,
        });
    }
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let p = StepProblem::new(&m.x, &m.tris, &f_old, MAT, &presc);
    let plain = solve_step(&p, &mut Reuse::default()).unwrap();
    let none = solve_step(&p.with_contact(None), &mut Reuse::default()).unwrap();
    let mut far = flat_tool(10.0, 0.5, -5.0, 1e5); // moves further away, 100 spacings per step
    far.path.translate = [3.0, 7.0];
    let farsol = solve_step(&p.with_contact(Some(&far)), &mut Reuse::default()).unwrap();
    for s in [&none, &farsol] {
        assert_eq!(s.u, plain.u);
        assert_eq!(s.reactions, plain.reactions);
        assert_eq!(s.energy.to_bits(), plain.energy.to_bits());
        assert_eq!(s.log.len(), plain.log.len());
        assert_eq!(s.sub_increments, plain.sub_increments);
    }
    assert!(none.contact.is_none() && plain.contact.is_none());
    let fc = farsol.contact.unwrap();
    assert_eq!(
        (
            fc.n_active,
            fc.max_penetration,
            fc.force_on_tool,
            fc.tool_sub_increments
        ),
        (0, 0.0, [0.0, 0.0], 1)
    );
}

/// A tilted, rotating wedge pressed into the block: Newton converges with
/// the active set changing, no particle ends inside by more than reported,
/// the tool force matches the reactions, and the last iterations converge
/// quadratically (consistent tangent).
#[test]
fn rotating_wedge_converges_quadratically() {
    let m = block();
    let presc = rollers(&m);
    let eps = 100.0 * (MAT.lambda + 2.0 * MAT.mu);
    // Wedge tip at (0.55, 1.02), flanks rising to the sides.
    let polygon = vec![[0.55, 1.02], [1.2, 1.4], [1.2, 1.8], [-0.1, 1.8], [-0.1, 1.4]];
    let tool = StepContact {
        path: ToolPath {
            polygon,
            translate: [0.05, -0.2],
            rotate: 10f64.to_radians(),
            about: [0.55, 1.02],
            keys: Vec::new(),
        },
        t0: 0.0,
        t1: 1.0,
        eps,
        spacing: 0.1,
        k_stab: 1e-8 * (MAT.lambda + 2.0 * MAT.mu),
        friction: 0.0,
        body: None,
        corners: false,
    };
    let sol = solve(&m, &presc, Some(&tool));
    let c = sol.contact.as_ref().unwrap();
    assert!(c.n_active >= 3, "active {}", c.n_active);
    let x: Vec<Point> =
        m.x.iter()
            .zip(&sol.u)
            .map(|(p, u)| [p[0] + u[0], p[1] + u[1]])
            .collect();
    let brute = brute_max_penetration(&c.polygon, &x);
    assert!(brute <= c.max_penetration + 1e-15);
    for (i, p) in x.iter().enumerate() {
        let g = gap(&c.polygon, *p).map_or(0.0, |q| q.g);
        assert!((g - c.gap[i]).abs() <= 1e-15, "particle {i}");
    }
    // Penetration small compared with the spacing.
    assert!(c.max_penetration < 0.02 * 0.1, "max pen {}", c.max_penetration);
    // Global balance: the supports' forces on the body = the body's force on the tool.
    let r: Point = sol.reactions.iter().fold([0.0, 0.0], |a, r| [a[0] + r[0], a[1] + r[1]]);
    assert!(
        (r[0] - c.force_on_tool[0]).abs() < 1e-7 * c.force_on_tool[1].abs(),
        "{r:?} vs {:?}",
        c.force_on_tool
    );
    assert!(
        (r[1] - c.force_on_tool[1]).abs() < 1e-7 * c.force_on_tool[1].abs(),
        "{r:?} vs {:?}",
        c.force_on_tool
    );
    // Quadratic rate at the end of the last sub-increment.
    let last: Vec<f64> = sol
        .log
        .iter()
        .filter(|l| l.sub_increment == sol.log.last().unwrap().sub_increment)
        .map(|l| l.residual_norm)
        .collect();
    let k = last.len();
    assert!(k >= 3, "{last:?}");
    let (r0, r1, r2) = (last[k - 3], last[k - 2], last[k - 1]);
    eprintln!(
        "wedge: active {}, pen {:.3e}, force {:?}, last residuals {last:?}",
        c.n_active, c.max_penetration, c.force_on_tool
    );
    // Quadratic: r_{k+1} = C r_k^2 with about the same C twice (a linear
    // rate would make the second C larger by the factor r0/r1 ~ 500).
    assert!(r1 < 1e-2 * r0, "{last:?}");
    let (c1, c2) = (r1 / (r0 * r0), r2 / (r1 * r1));
    assert!(c2 < 10.0 * c1, "not quadratic: {last:?}");
}

/// A tool driven through the fixed bottom cannot be followed: the step
/// fails cleanly (an error naming the sub-increment), no panic.
#[test]
fn impossible_push_fails_cleanly() {
    let m = grid(4, 4, W, H, 0.0, 1);
    let presc = rollers(&m);
    let mut tool = flat_tool(H, 0.5, 1.2, 100.0 * (MAT.lambda + 2.0 * MAT.mu));
    tool.spacing = 0.25;
    let f_old = vec![Mat2::identity(); m.tris.len()];
    let p = StepProblem::new(&m.x, &m.tris, &f_old, MAT, &presc).with_options(NewtonOptions {
        max_cuts: 3,
        ..Default::default()
    });
    let t = std::time::Instant::now();
    let err = solve_step(&p.with_contact(Some(&tool)), &mut Reuse::default()).unwrap_err();
    eprintln!("{err} ({:.2} s)", t.elapsed().as_secs_f64());
    match err {
        pfem::mechanics::newton::SolveError::NotConverged { cuts, .. } => assert_eq!(cuts, 3),
        e => panic!("unexpected error {e}"),
    }
}

/// An L-shaped tool whose reflex vertex meets the block's top-right corner:
/// the corner particle is in the vertex region (tangent eps I), the top row
/// and the right column in edge regions; Newton converges quadratically.
#[test]
fn reflex_vertex_region_in_a_step() {
    let m = block();
    let presc = rollers(&m);
    let eps = 100.0 * (MAT.lambda + 2.0 * MAT.mu);
    let polygon = vec![
        [-0.5, 1.0],
        [1.0, 1.0],
        [1.0, -0.5],
        [1.5, -0.5],
        [1.5, 1.5],
        [-0.5, 1.5],
    ];
    let tool = StepContact {
        path: ToolPath {
            polygon,
            translate: [-0.04, -0.04],
            rotate: 0.0,
            about: [0.0, 0.0],
            keys: Vec::new(),
        },
        t0: 0.0,
        t1: 1.0,
        eps,
        spacing: 0.1,
        k_stab: 0.0,
        friction: 0.0,
        body: None,
        corners: false,
    };
    let sol = solve(&m, &presc, Some(&tool));
    let c = sol.contact.as_ref().unwrap();
    let corner = m.x.iter().position(|p| *p == [W, H]).unwrap();
    let xc = [W + sol.u[corner][0], H + sol.u[corner][1]];
    let g = gap(&c.polygon, xc).expect("corner in contact");
    assert_eq!(g.region, pfem::mechanics::contact::Region::Vertex(1));
    // The top row and the right column.
    assert_eq!(c.n_active, 21);
    // Mirror-symmetric about x = y (mesh, rollers, tool): the force too.
    assert!(
        c.force_on_tool[0] > 0.0 && (c.force_on_tool[0] - c.force_on_tool[1]).abs() < 1e-8 * c.force_on_tool[1],
        "{:?}",
        c.force_on_tool
    );
    let last: Vec<f64> = sol
        .log
        .iter()
        .filter(|l| l.sub_increment == sol.log.last().unwrap().sub_increment)
        .map(|l| l.residual_norm)
        .collect();
    eprintln!(
        "reflex: active {}, pen {:.3e}, force {:?}, corner gap {:.3e}, residuals {last:?}",
        c.n_active, c.max_penetration, c.force_on_tool, g.g
    );
    // Consistent tangent: a few iterations per sub-increment, and the last
    // one gains many orders of magnitude (a wrong vertex tangent would
    // converge linearly).
    assert!(last.len() <= 5 && last.len() >= 2, "{last:?}");
    assert!(last[last.len() - 1] < 1e-6 * last[last.len() - 2], "{last:?}");
    let per_sub = sol.log.len() as f64 / sol.sub_increments as f64;
    assert!(per_sub <= 5.0, "{per_sub} iterations per sub-increment");
}
