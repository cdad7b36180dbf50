//! Contact between the pieces of a mesh (docs/method.md §7 (contact between pieces),
//! `pfem::mechanics::piece_contact`): two blocks of different spacings
//! pressed together carry equal and opposite forces equal to the applied
//! load, penetrate each other only where the contact resists, by about the
//! penalty's gap `q h / eps`, and the
//! assembled tangent (whose pattern holds the couplings between the blocks)
//! matches finite differences of the residual.

use crate::support::{add, fix, grid, nodes_where, tangent_fd_error, tight, MAT};
use pfem::mechanics::contact::DEFAULT_PENALTY_FACTOR;
use pfem::mechanics::newton::{solve_step, Prescribed, Reuse, StepProblem};
use pfem::mechanics::piece_contact::PieceContact;
use pfem::{Mat2, Point};

/// Block A on `[0, 1]^2` (8 x 8 cells) and block B on `[0, 1] x [1, 1.5]`
/// (7 x 4 cells, so its particles are not above A's), one mesh of two
/// pieces touching along `y = 1`.
fn two_blocks() -> (Vec<Point>, Vec<[u32; 3]>, usize) {
    let a = grid(8, 8, 1.0, 1.0, 0.0, 1);
    let b = grid(7, 4, 1.0, 0.5, 0.0, 1);
    let na = a.x.len();
    let mut x = a.x.clone();
    x.extend(b.x.iter().map(|p| [p[0], p[1] + 1.0]));
    let mut tris = a.tris.clone();
    tris.extend(b.tris.iter().map(|t| t.map(|i| i + na as u32)));
    (x, tris, na)
}

/// A's bottom on rollers, both left sides on rollers (`u_x = 0` at `x = 0`),
/// B's top moved down by `d`: plane-strain compression of the two blocks
/// through their frictionless interface.
fn pressed(x: &[Point], na: usize, d: f64) -> Vec<Prescribed> {
    let a_bottom = nodes_where(&x[..na], |p| p[1] == 0.0);
    let left: Vec<u32> = nodes_where(x, |p| p[0] == 0.0);
    let b_top: Vec<u32> = nodes_where(&x[na..], |p| p[1] == 1.5)
        .into_iter()
        .map(|i| i + na as u32)
        .collect();
    let mut p = fix(&a_bottom, 1, 0.0);
    p.extend(fix(&left, 0, 0.0));
    p.extend(fix(&b_top, 1, -d));
    p
}

/// The largest depth of a particle of one block inside a triangle of the
/// other (distance to that block's nearest boundary edge), by brute force.
pub(crate) fn largest_depth(x: &[Point], tris: &[[u32; 3]], na: usize) -> f64 {
    let block = |i: u32| (i as usize) < na;
    let orient = |a: Point, b: Point, p: Point| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    let mut edges: Vec<[u32; 2]> = Vec::new();
    for t in tris {
        for k in 0..3 {
            let (a, b) = (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]));
            edges.push([a, b]);
        }
    }
    edges.sort_unstable();
    let boundary: Vec<[u32; 2]> = edges
        .iter()
        .enumerate()
        .filter(|(i, e)| (*i == 0 || edges[i - 1] != **e) && edges.get(i + 1) != Some(e))
        .map(|(_, e)| *e)
        .collect();
    let mut worst: f64 = 0.0;
    for (i, &p) in x.iter().enumerate() {
        let inside = tris.iter().any(|t| {
            block(t[0]) != block(i as u32) && {
                let [a, b, c] = t.map(|k| x[k as usize]);
                orient(a, b, p) > 0.0 && orient(b, c, p) > 0.0 && orient(c, a, p) > 0.0
            }
        });
        if !inside {
            continue;
        }
        let d = boundary
            .iter()
            .filter(|e| block(e[0]) != block(i as u32))
            .map(|e| {
                let (a, b) = (x[e[0] as usize], x[e[1] as usize]);
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                let s = (((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
                (a[0] + s * ex - p[0]).hypot(a[1] + s * ey - p[1])
            })
            .fold(f64::INFINITY, f64::min);
        worst = worst.max(d);
    }
    worst
}

/// Equal and opposite forces equal to the applied load, no penetration
/// beyond the penalty's gap, and without the contact B passes into A.
#[test]
fn two_blocks_pressed_together_carry_the_load() {
    let (x, tris, na) = two_blocks();
    let f_old = vec![Mat2::identity(); tris.len()];
    let eps = DEFAULT_PENALTY_FACTOR * (MAT.lambda + 2.0 * MAT.mu);
    let h = 1.0 / 7.0;
    let pc = PieceContact::new(&x, &tris, eps, h, &vec![[0.0; 2]; x.len()]);
    assert!(!pc.pairs.is_empty());
    assert!(pc
        .pairs
        .iter()
        .all(|q| ((q[0] as usize) < na) != ((q[1] as usize) < na)));
    let d = 0.01;
    let presc = pressed(&x, na, d);
    let p = StepProblem::new(&x, &tris, &f_old, MAT, &presc)
        .with_options(tight())
        .with_pieces(Some(&pc));
    let sol = solve_step(&p, &mut Reuse::default()).expect("the pressed blocks converge");
    let xe = add(&x, &sol.u);
    // The applied load: the reactions on B's top (y) and on A's bottom.
    let load_b: f64 = (na..x.len())
        .filter(|&i| x[i][1] == 1.5)
        .map(|i| sol.reactions[i][1])
        .sum();
    let load_a: f64 = (0..na).filter(|&i| x[i][1] == 0.0).map(|i| sol.reactions[i][1]).sum();
    // The contact forces on each block.
    let st = pc.state(&xe);
    let on_a: Point = st.force[..na].iter().fold([0.0; 2], |s, f| [s[0] + f[0], s[1] + f[1]]);
    let on_b: Point = st.force[na..].iter().fold([0.0; 2], |s, f| [s[0] + f[0], s[1] + f[1]]);
    eprintln!(
        "load on B's top {load_b:.6}, on A's bottom {load_a:.6}; contact on A {on_a:?}, on B {on_b:?}; {} active, gap {:.3e}",
        st.n_active, st.max_penetration
    );
    assert!(load_b < -10.0, "B is pressed down: {load_b}");
    let tol = 1e-8 * load_b.abs();
    assert!(
        (on_a[0] + on_b[0]).abs() < tol && (on_a[1] + on_b[1]).abs() < tol,
        "equal and opposite"
    );
    assert!(
        (on_b[1] + load_b).abs() < tol,
        "B: contact {} vs load {load_b}",
        on_b[1]
    );
    assert!(
        (on_a[1] + load_a).abs() < tol,
        "A: contact {} vs load {load_a}",
        on_a[1]
    );
    // Frictionless: the forces follow the segments' normals, which the
    // deformation tilts slightly (the two meshes do not match), so the
    // tangential resultant is small, and the rollers on A's left carry it.
    let rx_a: f64 = (0..na).map(|i| sol.reactions[i][0]).sum();
    assert!(
        (on_a[0] + rx_a).abs() < tol,
        "A in equilibrium along x: {} vs {rx_a}",
        on_a[0]
    );
    assert!(on_a[0].abs() < 2e-3 * load_b.abs(), "tangential force {}", on_a[0]);
    // The gap of a particle carrying the mean pressure q over its spacing h is q h / eps.
    let q = load_b.abs() / 1.0;
    let expected = q * h / eps;
    let depth = largest_depth(&xe, &tris, na);
    eprintln!(
        "largest depth {depth:.3e}, contact gap {:.3e}, expected q h / eps = {expected:.3e}",
        st.max_penetration
    );
    // Every particle inside the other block is one the contact resists:
    // the deepest is the largest active gap (measured 8.77e-6).
    assert!(
        (depth - st.max_penetration).abs() <= 1e-9 * depth,
        "an unresisted particle: {depth}"
    );
    // The pressure is uniform only on average: the two meshes do not match
    // and both blocks' particles act, so a particle's share of the load
    // varies (measured 1.30 q h / eps at the largest).
    assert!(
        depth <= 1.5 * expected,
        "depth {depth} above 1.5 times the penalty's gap {expected}"
    );
    assert!(st.max_penetration > 0.5 * expected);
    assert!(st.n_active >= 8);
    // Without the contact, B's bottom passes into A (the two move as one
    // would without interaction): the same step leaves B deep in A.
    let p0 = StepProblem::new(&x, &tris, &f_old, MAT, &presc).with_options(tight());
    let free = solve_step(&p0, &mut Reuse::default()).unwrap();
    assert!(largest_depth(&add(&x, &free.u), &tris, na) > 100.0 * expected);
}

/// The assembled tangent of the solve (`newton::system_at`) with the pairs
/// between the blocks against central differences of the assembled
/// residual, at a state where B has entered A by about a tenth of a spacing.
#[test]
fn assembled_tangent_with_piece_contact_matches_finite_differences() {
    let (x, tris, na) = two_blocks();
    let f_old = vec![Mat2::identity(); tris.len()];
    let eps = 50.0 * (MAT.lambda + 2.0 * MAT.mu);
    let pc = PieceContact::new(&x, &tris, eps, 1.0 / 7.0, &vec![[0.0; 2]; x.len()]);
    let presc = pressed(&x, na, 0.0);
    let p = StepProblem::new(&x, &tris, &f_old, MAT, &presc).with_pieces(Some(&pc));
    let mut rng = pfem::testing::Rng(5);
    let xs: Vec<Point> = x
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let down = if i >= na { 0.012 } else { 0.0 };
            [q[0] + 1e-3 * rng.s(), q[1] - down + 1e-3 * rng.s()]
        })
        .collect();
    let active = pc.state(&xs).n_active;
    assert!(active >= 6, "{active} active pairs");
    // The couplings between the blocks: FD entries between a dof of one and a
    // dof of the other (only the contact makes them).
    let mut fd_entries = Vec::new();
    let check = tangent_fd_error(&p, &xs, |i, d, fd| fd_entries.push((i, d, fd)));
    let (worst, kscale) = (check.worst, check.kscale);
    let coupled = fd_entries
        .iter()
        .filter(|&&(i, d, fd)| ((i / 2) < na) != ((d / 2) < na) && fd.abs() > 1e-6 * kscale)
        .count();
    eprintln!(
        "pieces: assembled tangent vs FD: max error / max entry {worst:.1e}, {coupled} couplings between the blocks"
    );
    assert!(coupled > 0, "the contact couples the blocks");
    assert!(worst < 1e-6, "{worst}");
}
