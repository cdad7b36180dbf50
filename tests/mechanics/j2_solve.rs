//! J2 plasticity inside the Newton solve (`newton::solve_step` with
//! `Material::J2`, docs/method.md §12.4): homogeneous plane-strain states
//! against the closed forms, the history carried exactly over load steps on
//! one mesh, one step = many steps on a proportional path, the history
//! restored when a sub-increment is cut, and quadratic convergence of
//! Newton in the plastic range, for the linear and the F-bar triangle.

use crate::support::{add, grid, nodes_where, tangent_fd_error, Mesh};
use pfem::mechanics::newton::{
    solve_step, ElementKind, GaussHistory, Merit, NewtonOptions, Prescribed, Reuse, StepProblem, StepSolution,
};
use pfem::mechanics::plasticity::J2;
use pfem::{Mat2, Point};

const MU: f64 = 925.0;
const LAMBDA: f64 = 2160.0;

fn perfect() -> J2 {
    J2::new(MU, LAMBDA, 20.0)
}

/// Every boundary node of the unit square prescribed to `x = F X` at the
/// end of the step, given the step-start positions `xi` and the reference
/// positions `x0`.
fn affine_boundary(m: &Mesh, xi: &[Point], f_end: &Mat2) -> Vec<Prescribed> {
    let on_b = nodes_where(&m.x, |q| q[0] == 0.0 || q[1] == 0.0 || q[0] == 1.0 || q[1] == 1.0);
    let mut p = Vec::new();
    for n in on_b {
        let x0 = m.x[n as usize];
        for c in 0..2 {
            let target = f_end[(c, 0)] * x0[0] + f_end[(c, 1)] * x0[1];
            p.push(Prescribed {
                node: n,
                comp: c as u8,
                increment: target - xi[n as usize][c],
            });
        }
    }
    p
}

/// Runs `steps` load steps of the path `f_at(t)` (t = k / steps) on mesh
/// `m`, carrying positions, `F_old` and the history exactly (same mesh).
/// Returns the last solution.
fn run_path(
    m: &Mesh,
    model: J2,
    element: ElementKind,
    steps: usize,
    f_at: impl Fn(f64) -> Mat2,
    options: NewtonOptions,
) -> (StepSolution, Vec<Vec<f64>>) {
    let mut xi = m.x.clone();
    let mut f_old = vec![Mat2::identity(); m.tris.len()];
    let mut hist = vec![GaussHistory::VIRGIN; m.tris.len()];
    let mut reuse = Reuse::default();
    let mut last = None;
    let mut logs = Vec::new();
    for k in 1..=steps {
        let presc = affine_boundary(m, &xi, &f_at(k as f64 / steps as f64));
        let p = StepProblem::new(&xi, &m.tris, &f_old, model, &presc)
            .with_history(Some(&hist))
            .with_element(element)
            .with_options(options);
        let sol = solve_step(&p, &mut reuse).unwrap_or_else(|e| panic!("step {k}: {e}"));
        logs.push(sol.log.iter().map(|l| l.residual_norm).collect());
        xi = add(&xi, &sol.u);
        f_old = sol.gauss_f.clone();
        hist = sol.history.clone();
        last = Some(sol);
    }
    (last.unwrap(), logs)
}

fn tight() -> NewtonOptions {
    NewtonOptions {
        tol_rel: 1e-13,
        ..NewtonOptions::default()
    }
}

/// Isochoric plane-strain stretch `F = diag(l, 1/l)` imposed on the whole
/// boundary of a jittered mesh: the state is homogeneous, elastic until
/// `2 sqrt 2 mu ln l = sqrt(2/3) yield_stress`, then the in-plane stress
/// difference is `2k`, `k = yield_stress / sqrt 3` (perfect plasticity),
/// with `sigma_xx + sigma_yy = 0 = sigma_33` and `e = sqrt(2/3)(2 sqrt 2 ln l - sqrt(2/3) yield_stress / mu) / 2`.
/// 1 step and 20 steps agree (proportional path) to 1e-10, for both triangles.
#[test]
fn homogeneous_isochoric_stretch_closed_form_and_one_step_equals_many() {
    let m = grid(4, 4, 1.0, 1.0, 0.2, 5);
    let model = perfect();
    let k = model.yield_stress / 3f64.sqrt();
    let lnl = 0.05;
    let f_at = |t: f64| Mat2::new((t * lnl).exp(), 0.0, 0.0, (-t * lnl).exp());
    for element in [ElementKind::Linear, ElementKind::FBar] {
        let (one, _) = run_path(&m, model, element, 1, f_at, tight());
        let (many, _) = run_path(&m, model, element, 20, f_at, tight());
        let e_expect = (2.0f64 / 3.0).sqrt()
            * (2.0 * 2f64.sqrt() * MU * lnl - (2.0f64 / 3.0).sqrt() * model.yield_stress)
            / (2.0 * MU);
        for s in [&one, &many] {
            for t in 0..m.tris.len() {
                let sg = s.cauchy[t];
                assert!(
                    (sg[(0, 0)] - sg[(1, 1)] - 2.0 * k).abs() < 1e-9 * k,
                    "{element:?}: {sg}"
                );
                assert!((sg[(0, 0)] + sg[(1, 1)]).abs() < 1e-9 * k);
                assert!(sg[(0, 1)].abs() < 1e-9 * k && s.cauchy_33[t].abs() < 1e-9 * k);
                assert!((s.history[t].eps_p - e_expect).abs() < 1e-9 * e_expect);
                let f = f_at(1.0);
                assert!((s.gauss_f[t] - f).norm() < 1e-10);
            }
        }
        for t in 0..m.tris.len() {
            assert!((one.cauchy[t] - many.cauchy[t]).norm() < 1e-10 * k);
            let (a, b) = (one.history[t], many.history[t]);
            assert!((a.eps_p - b.eps_p).abs() < 1e-10 * a.eps_p);
            for c in 0..4 {
                assert!((a.be[c] - b.be[c]).abs() < 1e-10, "{a:?} {b:?}");
            }
        }
        // Stored elastic energy: W_e = mu (eps_1^2 + eps_2^2) with the
        // elastic log strains at the yield surface, |s| = 2 mu sqrt 2 eps = sqrt(2/3) yield_stress.
        let eps_e = (2.0f64 / 3.0).sqrt() * model.yield_stress / (2.0 * MU * 2f64.sqrt());
        let w = MU * 2.0 * eps_e * eps_e;
        assert!((many.energy - w).abs() < 1e-9 * w, "{} vs {w}", many.energy);
        eprintln!(
            "{element:?}: sigma_xx - sigma_yy = {:.12} (2k = {:.12}), e = {:.6e}",
            many.cauchy[0][(0, 0)] - many.cauchy[0][(1, 1)],
            2.0 * k,
            many.history[0].eps_p
        );
    }
}

/// The block of the flat punch, half model by symmetry: `[0, w] x [-d, 0]`
/// with the punch's half-width `b = 1` on `0 <= x <= 1` of the top.
#[derive(Clone, Copy, Debug)]
struct Block {
    w: f64,
    d: f64,
}

const BLOCK: Block = Block { w: 5.0, d: 4.0 };

/// The uniform punch mesh: `n` cells per `b` on the block, cells split along
/// alternating diagonals.
fn punch_mesh_uniform(n: usize, block: Block) -> Mesh {
    let (nx, ny) = (
        (block.w * n as f64).round() as usize,
        (block.d * n as f64).round() as usize,
    );
    let mut m = grid(nx, ny, block.w, block.d, 0.0, 1);
    m.x.iter_mut().for_each(|q| q[1] -= block.d);
    m
}

fn punch_mesh(n: usize) -> Mesh {
    punch_mesh_uniform(n, BLOCK)
}

/// A punch mesh graded towards the punch corner `(b, 0)`: a quadtree of
/// squares, `h0` the size of the coarsest ones (it divides `w`, `d` and
/// `b`), a square split while it is larger than `h0 / 2^levels` and closer
/// to the corner than `beta` times its size, then split further until
/// neighbours differ by at most a factor 2 (2:1 balance). A square with no
/// hanging node is cut along a diagonal, one with hanging nodes (the
/// midpoints of the edges it shares with smaller squares) is fanned from
/// its centre: every triangle is a right isosceles one (angles 45, 45, 90
/// degrees) whatever the grading. Cell sizes then grow like `r / beta`
/// with the distance `r` from the corner, geometric in `r`.
fn punch_mesh_graded(h0: f64, levels: u32, beta: f64, block: Block) -> Mesh {
    use std::collections::{BTreeSet, HashMap};
    let unit = h0 / f64::from(1u32 << levels);
    let s0 = 1i64 << levels;
    let (ni, nj) = ((block.w / h0).round() as i64, (block.d / h0).round() as i64);
    let corner = [1.0 / unit, block.d / unit]; // the corner in integer units, y up from the bottom
                                               // Leaves (i, j, s): lower-left corner and size in units.
    let mut leaves: BTreeSet<(i64, i64, i64)> = BTreeSet::new();
    for j in 0..nj {
        for i in 0..ni {
            leaves.insert((i * s0, j * s0, s0));
        }
    }
    let dist = |&(i, j, s): &(i64, i64, i64)| {
        let dx = (corner[0] - corner[0].clamp(i as f64, (i + s) as f64)).abs();
        let dy = (corner[1] - corner[1].clamp(j as f64, (j + s) as f64)).abs();
        dx.hypot(dy)
    };
    let split = |leaves: &mut BTreeSet<(i64, i64, i64)>, c: (i64, i64, i64)| {
        let (i, j, s) = c;
        leaves.remove(&c);
        let h = s / 2;
        for (di, dj) in [(0, 0), (h, 0), (0, h), (h, h)] {
            leaves.insert((i + di, j + dj, h));
        }
    };
    loop {
        let todo: Vec<_> = leaves
            .iter()
            .copied()
            .filter(|c| c.2 > 1 && dist(c) < beta * c.2 as f64)
            .collect();
        if todo.is_empty() {
            break;
        }
        todo.into_iter().for_each(|c| split(&mut leaves, c));
    }
    let corners = |leaves: &BTreeSet<(i64, i64, i64)>| {
        let mut v = BTreeSet::new();
        for &(i, j, s) in leaves {
            for p in [(i, j), (i + s, j), (i, j + s), (i + s, j + s)] {
                v.insert(p);
            }
        }
        v
    };
    loop {
        let v = corners(&leaves);
        let todo: Vec<_> = leaves
            .iter()
            .copied()
            .filter(|&(i, j, s)| {
                let q = s / 4;
                s >= 4
                    && [
                        (q, 0),
                        (3 * q, 0),
                        (q, s),
                        (3 * q, s),
                        (0, q),
                        (0, 3 * q),
                        (s, q),
                        (s, 3 * q),
                    ]
                    .iter()
                    .any(|&(a, b)| v.contains(&(i + a, j + b)))
            })
            .collect();
        if todo.is_empty() {
            break;
        }
        todo.into_iter().for_each(|c| split(&mut leaves, c));
    }
    let v = corners(&leaves);
    let mut x = Vec::new();
    let mut id: HashMap<(i64, i64), u32> = HashMap::new();
    let mut node = |p: (i64, i64), x: &mut Vec<Point>| {
        *id.entry(p).or_insert_with(|| {
            x.push([p.0 as f64 * unit, p.1 as f64 * unit - block.d]);
            (x.len() - 1) as u32
        })
    };
    let mut tris = Vec::new();
    for &(i, j, s) in &leaves {
        let h = s / 2;
        // The square's boundary counter-clockwise, with the hanging midpoints.
        let mut ring = Vec::new();
        for (c, m) in [
            ((i, j), (i + h, j)),
            ((i + s, j), (i + s, j + h)),
            ((i + s, j + s), (i + h, j + s)),
            ((i, j + s), (i, j + h)),
        ] {
            ring.push(c);
            if s >= 2 && v.contains(&m) {
                ring.push(m);
            }
        }
        if ring.len() == 4 {
            let r: Vec<u32> = ring.iter().map(|&p| node(p, &mut x)).collect();
            if ((i + j) / s) % 2 == 0 {
                tris.push([r[0], r[1], r[2]]);
                tris.push([r[0], r[2], r[3]]);
            } else {
                tris.push([r[0], r[1], r[3]]);
                tris.push([r[1], r[2], r[3]]);
            }
        } else {
            let c = node((i + h, j + h), &mut x);
            let r: Vec<u32> = ring.iter().map(|&p| node(p, &mut x)).collect();
            for k in 0..r.len() {
                tris.push([c, r[k], r[(k + 1) % r.len()]]);
            }
        }
    }
    Mesh { x, tris }
}

fn punch_bc(m: &Mesh, block: Block, depth_inc: f64) -> (Vec<Prescribed>, Vec<u32>) {
    let eps = 1e-9;
    let mut p = Vec::new();
    let punch = nodes_where(&m.x, |q| q[1].abs() < eps && q[0] <= 1.0 + eps);
    for n in nodes_where(&m.x, |q| q[0].abs() < eps || (q[0] - block.w).abs() < eps) {
        p.push(Prescribed {
            node: n,
            comp: 0,
            increment: 0.0,
        });
    }
    for n in nodes_where(&m.x, |q| (q[1] + block.d).abs() < eps) {
        p.push(Prescribed {
            node: n,
            comp: 1,
            increment: 0.0,
        });
    }
    for &n in &punch {
        p.push(Prescribed {
            node: n,
            comp: 1,
            increment: -depth_inc,
        });
    }
    (p, punch)
}

/// One punch run, per step.
struct PunchRun {
    /// Punch force (the vertical reactions of the punch nodes) over the
    /// current half-width, / (2 + pi) k.
    ratio: Vec<f64>,
    /// The same force over the half-width plus half the first free edge
    /// beyond the corner (the corner node's reaction gathers the traction
    /// of half that edge), / (2 + pi) k.
    ratio_tributary: Vec<f64>,
    /// Newton iterations per step.
    iterations: Vec<usize>,
    /// Residual norms of the last step's last sub-increment.
    last_log: Vec<f64>,
}

fn punch_on(m: &Mesh, block: Block, element: ElementKind, steps: usize, depth: f64) -> PunchRun {
    punch_with(m, block, element, steps, depth, Merit::Residual)
}

/// [`punch_on`] with the line search's merit `merit`.
fn punch_with(m: &Mesh, block: Block, element: ElementKind, steps: usize, depth: f64, merit: Merit) -> PunchRun {
    let model = J2::new(MU, LAMBDA, 0.2);
    let k = model.yield_stress / 3f64.sqrt();
    let limit = (2.0 + std::f64::consts::PI) * k;
    let eps = 1e-9;
    // The first free node of the top beyond the punch.
    let next_free = nodes_where(&m.x, |q| q[1].abs() < eps && q[0] > 1.0 + eps)
        .into_iter()
        .min_by(|&a, &b| m.x[a as usize][0].total_cmp(&m.x[b as usize][0]))
        .unwrap();
    let mut xi = m.x.clone();
    let mut f_old = vec![Mat2::identity(); m.tris.len()];
    let mut hist = vec![GaussHistory::VIRGIN; m.tris.len()];
    let mut reuse = Reuse::default();
    let mut run = PunchRun {
        ratio: Vec::new(),
        ratio_tributary: Vec::new(),
        iterations: Vec::new(),
        last_log: Vec::new(),
    };
    let (presc, punch) = punch_bc(m, block, depth / steps as f64);
    for step in 1..=steps {
        let p = StepProblem::new(&xi, &m.tris, &f_old, model, &presc)
            .with_history(Some(&hist))
            .with_element(element)
            .with_options(NewtonOptions {
                merit,
                ..Default::default()
            });
        let sol = solve_step(&p, &mut reuse).unwrap_or_else(|e| panic!("{element:?} step {step}: {e}"));
        let force: f64 = punch.iter().map(|&i| -sol.reactions[i as usize][1]).sum();
        xi = add(&xi, &sol.u);
        let corner = punch
            .iter()
            .copied()
            .max_by(|&a, &b| xi[a as usize][0].total_cmp(&xi[b as usize][0]))
            .unwrap();
        let width = xi[corner as usize][0];
        let edge = xi[next_free as usize][0] - width;
        run.ratio.push(force / width / limit);
        run.ratio_tributary.push(force / (width + 0.5 * edge) / limit);
        run.iterations.push(sol.log.len());
        let last_sub = sol.log.last().unwrap().sub_increment;
        run.last_log = sol
            .log
            .iter()
            .filter(|l| l.sub_increment == last_sub)
            .map(|l| l.residual_norm)
            .collect();
        f_old = sol.gauss_f.clone();
        hist = sol.history.clone();
    }
    run
}

/// Prandtl's limit pressure `(2 + pi) k` of a rigid flat punch on a
/// perfectly plastic half-space (smooth punch; the rough one has the same
/// limit), `k = yield_stress / sqrt 3`, on meshes graded towards the punch
/// corner (`punch_mesh_graded`: corner cells `h_c = 2^-L b`, sizes growing
/// like the distance from the corner), the punch pushed to `0.004 b` in 4
/// steps: the F-bar triangle approaches the limit from above as `h_c`
/// halves, the plain linear triangle is above it on every mesh. Also:
/// Newton ends quadratically in the plastic range (the residual ratios of
/// the last iterations).
///
/// Why grading: the punch force is the sum of the punch nodes' vertical
/// reactions, and the corner node's reaction gathers the traction of half
/// the first free edge beyond the corner as well, so the discrete punch is
/// about `h_c / 2` wider than `b`: on uniform meshes (`h_c = h`) that is the
/// whole first-order error (8 cells per b: p / (2 + pi) k = 1.0690 over `b`,
/// 1.0061 over `b + h/2`). The block's size (`10b x 8b` instead of `5b x 4b`:
/// -0.06 %) and the depth (the plateau is reached by `0.002 b`; beyond, p
/// rises by about 1.2 % per `0.01 b` of depth as the surface next to the
/// punch heaves) are small next to it. Measured in docs/method.md §12.4.
///
/// Measured (release, 2026-12-22), p / (2 + pi) k after the 4 steps, L = 2,
/// 3, 4, 5, 6: F-bar 1.1240, 1.0668, 1.0393, 1.0251, 1.0178 (fitted rate
/// 0.83 over L = 2..4, 0.70 over 2..6: the error tends to about +0.9 %, the
/// depth's rise and F-bar's own error), plain 1.1482, 1.0918, 1.0632,
/// 1.0505, 1.0393. CI runs `L` = 2, 3, 4 (3.6 s CPU in release);
/// `PFEM_STRESS=long` adds 5 and 6 and checks the 3 % (21 s CPU in release,
/// `cargo test --release --test mechanics prandtl`).
#[test]
fn prandtl_punch_limit_pressure() {
    let (steps, depth) = (4, 0.004);
    let long = std::env::var("PFEM_STRESS").map(|v| v == "long").unwrap_or(false);
    let levels: &[u32] = if long { &[2, 3, 4, 5, 6] } else { &[2, 3, 4] };
    let mut fbar_err = Vec::new();
    let mut plain_err = Vec::new();
    for &level in levels {
        let m = punch_mesh_graded(1.0, level, 2.0, BLOCK);
        let mut line = format!(
            "punch, corner cell 2^-{level} b ({} nodes, {} triangles):",
            m.x.len(),
            m.tris.len()
        );
        for element in [ElementKind::FBar, ElementKind::Linear] {
            let r = punch_on(&m, BLOCK, element, steps, depth);
            let last = *r.ratio.last().unwrap();
            line += &format!(
                "\n  {element:?} p/((2+pi)k) = {last:.4} (steps: {:?}; over b + e/2: {:?}; iterations {:?}; last residuals {:?})",
                r.ratio.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>(),
                r.ratio_tributary.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>(),
                r.iterations,
                r.last_log.iter().map(|v| format!("{v:.1e}")).collect::<Vec<_>>()
            );
            if element == ElementKind::FBar {
                fbar_err.push(last - 1.0);
                // Superlinear convergence at the end: of the last iterations
                // above the round-off floor, ln e_{k+1} / ln e_k (e = ||R|| /
                // ||R_0||) above 1.4 once (2 for e_{k+1} = e_k^2; a linear
                // rate 0.1 gives at most 1.33 below e = 1e-2).
                let e: Vec<f64> = r.last_log.iter().map(|v| v / r.last_log[0]).collect();
                let orders: Vec<f64> = e
                    .windows(2)
                    .filter(|w| w[0] < 1e-2 && w[1] > 1e-14)
                    .map(|w| w[1].ln() / w[0].ln())
                    .collect();
                line += &format!(" orders {orders:?}");
                assert!(orders.iter().any(|&q| q > 1.4), "no superlinear step: {e:?}");
            } else {
                plain_err.push(last - 1.0);
            }
        }
        eprintln!("{line}");
    }
    // The rate: least-squares slope of ln(error) against ln(h_c).
    let pts: Vec<(f64, f64)> = levels
        .iter()
        .zip(&fbar_err)
        .map(|(&l, &e)| (-(l as f64) * 2f64.ln(), e.abs().ln()))
        .collect();
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let rate =
        pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
    eprintln!("F-bar error p/p_limit - 1: {fbar_err:?}, fitted rate {rate:.3}; plain: {plain_err:?}");
    // From above, falling under refinement; the plain triangle above F-bar.
    assert!(fbar_err.iter().all(|&e| e > 0.0), "{fbar_err:?}");
    assert!(fbar_err.windows(2).all(|w| w[1] < 0.8 * w[0]), "{fbar_err:?}");
    assert!(
        fbar_err.iter().zip(&plain_err).all(|(f, p)| p > f),
        "{fbar_err:?} {plain_err:?}"
    );
    assert!(rate > 0.6, "{rate}");
    assert!(fbar_err[2] < 0.045, "{fbar_err:?}");
    if long {
        assert!(fbar_err[3] < 0.03 && fbar_err[4] < 0.03, "{fbar_err:?}");
    }
}

/// The energy line search (`Merit::Energy`, docs/method.md §4.4) on the
/// Prandtl punch of [`prandtl_punch_limit_pressure`] with F-bar: the same
/// punch pressure after every step to 0.5 % and after the last to 1e-4, in
/// fewer Newton iterations than the residual-norm search, whose steps of
/// 1/8..1/32 while Gauss points cross the yield surface cost most of its
/// iterations. Not to round-off: a step that does not converge in
/// `max_iter` is cut into sub-increments, and a plastic step taken in two
/// increments follows another loading path than in one (the backward-Euler
/// return map's error); the residual search cuts steps the energy search
/// does in one (measured, L = 4, first step: 0.95229 cut, 0.95088 not).
/// Measured (release, 2026-12-22): Newton iterations over the 4 steps,
/// residual against energy search, L = 3: 92 against 63, L = 4: 150 against
/// 82, L = 5 (`PFEM_STRESS=long`): 447 against 98.
#[test]
fn energy_line_search_on_the_prandtl_punch() {
    let long = std::env::var("PFEM_STRESS").map(|v| v == "long").unwrap_or(false);
    let levels: &[u32] = if long { &[3, 4, 5] } else { &[3, 4] };
    for &level in levels {
        let m = punch_mesh_graded(1.0, level, 2.0, BLOCK);
        let r = punch_with(&m, BLOCK, ElementKind::FBar, 4, 0.004, Merit::Residual);
        let e = punch_with(&m, BLOCK, ElementKind::FBar, 4, 0.004, Merit::Energy);
        let (ir, ie) = (r.iterations.iter().sum::<usize>(), e.iterations.iter().sum::<usize>());
        eprintln!(
            "L = {level}: iterations per step residual {:?} ({ir}), energy {:?} ({ie}); p/((2+pi)k) {:?} vs {:?}",
            r.iterations, e.iterations, r.ratio, e.ratio
        );
        for (a, b) in r.ratio.iter().zip(&e.ratio) {
            assert!(
                (a - b).abs() <= 5e-3 * a.abs(),
                "L = {level}: {:?} vs {:?}",
                r.ratio,
                e.ratio
            );
        }
        let (a, b) = (r.ratio.last().unwrap(), e.ratio.last().unwrap());
        assert!((a - b).abs() <= 1e-4 * a.abs(), "L = {level}: {a} vs {b}");
        assert!(ie < ir, "L = {level}: energy {ie} iterations, residual {ir}");
    }
}

/// The graded punch mesh: every triangle right isosceles and
/// counter-clockwise, the areas summing to the block's, every edge shared
/// by two triangles or on the block's boundary (a conforming mesh: no
/// hanging node), the corner cell `2^-levels`.
#[test]
fn graded_punch_mesh_is_conforming() {
    use std::collections::HashMap;
    for levels in [0, 3, 6] {
        let m = punch_mesh_graded(1.0, levels, 2.0, BLOCK);
        let mut area = 0.0;
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &m.tris {
            let p: Vec<Point> = t.iter().map(|&i| m.x[i as usize]).collect();
            let a = 0.5 * ((p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]));
            assert!(a > 0.0, "{t:?}");
            area += a;
            let mut l: Vec<f64> = (0..3)
                .map(|e| {
                    let (u, v) = (p[e], p[(e + 1) % 3]);
                    (u[0] - v[0]).hypot(u[1] - v[1])
                })
                .collect();
            l.sort_by(f64::total_cmp);
            assert!(
                (l[0] - l[1]).abs() < 1e-12 && (l[2] - l[0] * 2f64.sqrt()).abs() < 1e-12,
                "{l:?}"
            );
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        assert!((area - BLOCK.w * BLOCK.d).abs() < 1e-9, "{area}");
        let on_boundary = |q: Point| {
            q[0].abs() < 1e-12 || (q[0] - BLOCK.w).abs() < 1e-12 || q[1].abs() < 1e-12 || (q[1] + BLOCK.d).abs() < 1e-12
        };
        for (&(a, b), &c) in &edges {
            let (p, q) = (m.x[a as usize], m.x[b as usize]);
            let mid = [(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0];
            let boundary = on_boundary(p) && on_boundary(q) && on_boundary(mid);
            assert_eq!(c, if boundary { 1 } else { 2 }, "edge {p:?} {q:?}");
        }
        let first_free =
            m.x.iter()
                .filter(|q| q[1].abs() < 1e-12 && q[0] > 1.0 + 1e-12)
                .map(|q| q[0])
                .fold(f64::INFINITY, f64::min);
        assert!(
            (first_free - 1.0 - 0.5f64.powi(levels as i32)).abs() < 1e-12,
            "{first_free}"
        );
    }
}

/// The assembled tangent of the solve (`newton::system_at`) against central
/// differences of the assembled residual, at a plastic trial state of the
/// punch (elements yielding, unloading and elastic), for the linear and the
/// F-bar triangle (whose pattern holds the patch couplings).
#[test]
fn assembled_tangent_matches_finite_differences() {
    let m = punch_mesh(1);
    let model = J2::new(MU, LAMBDA, 0.2);
    for element in [ElementKind::Linear, ElementKind::FBar] {
        // A plastic history from a first step, then a trial state of the second.
        let (presc, _) = punch_bc(&m, BLOCK, 0.004);
        let f_old = vec![Mat2::identity(); m.tris.len()];
        let hist0 = vec![GaussHistory::VIRGIN; m.tris.len()];
        let p = StepProblem::new(&m.x, &m.tris, &f_old, model, &presc)
            .with_history(Some(&hist0))
            .with_element(element);
        let sol = solve_step(&p, &mut Reuse::default()).unwrap();
        let xi = add(&m.x, &sol.u);
        let hist = sol.history.clone();
        assert!(hist.iter().filter(|h| h.eps_p > 0.0).count() >= 4);
        let (presc, _) = punch_bc(&m, BLOCK, 0.004);
        let p = StepProblem::new(&xi, &m.tris, &sol.gauss_f, model, &presc)
            .with_history(Some(&hist))
            .with_element(element);
        let mut rng = pfem::testing::Rng(3);
        let x: Vec<Point> = xi
            .iter()
            .zip(&sol.u)
            .map(|(q, u)| [q[0] + 0.9 * u[0] + 1e-4 * rng.s(), q[1] + 0.9 * u[1] + 1e-4 * rng.s()])
            .collect();
        let check = tangent_fd_error(&p, &x, |_, _, _| {});
        let worst = check.worst;
        eprintln!(
            "{element:?}: assembled tangent vs FD of the residual: max error / max entry {worst:.1e} ({} entries in the pattern)",
            check.nnz
        );
        assert!(worst < 1e-6, "{element:?}: {worst}");
    }
}
