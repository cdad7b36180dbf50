//! Contact of a piece with itself (docs/method.md §7 (self-contact),
//! `PieceContact::with_self_contact`): a U whose two arms face each other
//! across a closed kerf (one piece, joined below the kerf by a bridge
//! particle of two triangles of fixed particles) carries, when one arm is pressed into the
//! other, equal and opposite contact forces on the two arms, and the force
//! on the loaded-only-by-contact arm equals its supports' reactions; no
//! particle penetrates beyond what the contact resists; without
//! self-contact the arm passes into the other. Pulled apart, or a block
//! stretched, the term never acts: the neighbours along a boundary make no
//! contact and the solution is that without the term.

use crate::contact_pieces::largest_depth;
use crate::support::{add, fix, grid, nodes_where, tight, MAT};
use pfem::mechanics::contact::DEFAULT_PENALTY_FACTOR;
use pfem::mechanics::newton::{solve_step, Prescribed, Reuse, StepProblem};
use pfem::mechanics::piece_contact::PieceContact;
use pfem::{Mat2, Point};

const H: f64 = 1.0 / 8.0;

/// Arm A on `[0, 1]^2` and arm B on `[1, 2] x [0, 1]` (8 x 8 cells each),
/// their faces on `x = 1` coincident but not shared (a kerf of zero width),
/// joined only through a particle at `(1, -h)` below: the bridge triangles
/// A's `(1 - h, 0)`, `(1, -h)`, A's `(1, 0)` and B's `(1, 0)`, `(1, -h)`,
/// B's `(1 + h, 0)` (all fixed: they carry nothing). One node-connected
/// piece. Returns the
/// positions, triangles and A's particle count (B's particles follow, the
/// bridge particle last).
fn u_shape() -> (Vec<Point>, Vec<[u32; 3]>, usize) {
    let a = grid(8, 8, 1.0, 1.0, 0.0, 1);
    let na = a.x.len();
    let mut x = a.x.clone();
    x.extend(a.x.iter().map(|p| [p[0] + 1.0, p[1]]));
    let mut tris = a.tris.clone();
    tris.extend(a.tris.iter().map(|t| t.map(|i| i + na as u32)));
    let bridge = x.len() as u32;
    x.push([1.0, -H]);
    let a_foot = nodes_where(&x[..na], |p| p == [1.0 - H, 0.0]);
    let a_root = nodes_where(&x[..na], |p| p == [1.0, 0.0]);
    let b_root = nodes_where(&x[na..2 * na], |p| p == [1.0, 0.0])[0] + na as u32;
    let b_foot = nodes_where(&x[na..2 * na], |p| p == [1.0 + H, 0.0])[0] + na as u32;
    tris.push([a_foot[0], bridge, a_root[0]]);
    tris.push([b_root, bridge, b_foot]);
    (x, tris, na)
}

/// Both arms' bottoms and the bridge fixed; A's left side moved by `d` along x.
fn pushed(x: &[Point], na: usize, d: f64) -> Vec<Prescribed> {
    let bottom = nodes_where(x, |p| p[1] <= 0.0);
    let mut p = fix(&bottom, 0, 0.0);
    p.extend(fix(&bottom, 1, 0.0));
    let left = nodes_where(&x[..na], |p| p[0] == 0.0 && p[1] > 0.0);
    p.extend(fix(&left, 0, d));
    p
}

/// A named mesh with its prescribed motion.
type Case<'a> = (&'a str, &'a [Point], &'a [[u32; 3]], Vec<Prescribed>);

fn sum(f: &[Point]) -> Point {
    f.iter().fold([0.0; 2], |s, q| [s[0] + q[0], s[1] + q[1]])
}

/// Arm A pressed into arm B: the contact forces on A and B are equal and
/// opposite, B (loaded by the contact only) carries them into its supports
/// (the contact force on B plus B's reactions is zero to 1e-8), no particle
/// is deeper in the other arm than the contact resists, and without the
/// term A passes into B.
#[test]
fn u_pressed_together_carries_the_load() {
    let (x, tris, na) = u_shape();
    let f_old = vec![Mat2::identity(); tris.len()];
    let eps = DEFAULT_PENALTY_FACTOR * (MAT.lambda + 2.0 * MAT.mu);
    let still = vec![[0.0; 2]; x.len()];
    assert!(
        PieceContact::new(&x, &tris, eps, H, &still).pairs.is_empty(),
        "one piece: no pairs between pieces"
    );
    let pc = PieceContact::with_self_contact(&x, &tris, eps, H, &still, &still);
    let in_a = |i: u32| (i as usize) < na;
    let across = pc.pairs.iter().filter(|q| in_a(q[0]) != in_a(q[1])).count();
    assert!(across >= 16, "{across} pairs across the kerf");
    let d = 0.01;
    let presc = pushed(&x, na, d);
    let p = StepProblem::new(&x, &tris, &f_old, MAT, &presc)
        .with_options(tight())
        .with_pieces(Some(&pc));
    let sol = solve_step(&p, &mut Reuse::default()).expect("the pressed U converges");
    let xe = add(&x, &sol.u);
    let st = pc.state(&xe);
    let on_a = sum(&st.force[..na]);
    let on_b = sum(&st.force[na..2 * na]);
    let react_b = sum(&sol.reactions[na..2 * na]);
    let load = sum(&sol.reactions[..na])[0];
    eprintln!(
        "U: load on A's side {load:.6}, contact on A {on_a:?}, on B {on_b:?}, B's reactions {react_b:?}; {} active, gap {:.3e}",
        st.n_active, st.max_penetration
    );
    assert!(on_b[0] > 1.0, "B is pushed along +x: {on_b:?}");
    let tol = 1e-8 * on_b[0];
    assert!(
        (on_a[0] + on_b[0]).abs() < tol && (on_a[1] + on_b[1]).abs() < tol,
        "equal and opposite"
    );
    assert!(
        (on_b[0] + react_b[0]).abs() < tol && (on_b[1] + react_b[1]).abs() < tol,
        "B carries the contact force into its supports: {on_b:?} vs {react_b:?}"
    );
    // No particle of one arm inside the other beyond what the contact
    // resists: the deepest is the largest active gap, and no particle
    // carries more than the whole contact force.
    let depth = largest_depth(&xe, &tris[..tris.len() - 2], na);
    assert!(
        depth > 0.0 && (depth - st.max_penetration).abs() <= 1e-9 * depth,
        "depth {depth}"
    );
    assert!(depth <= on_b[0].hypot(on_b[1]) / eps, "depth {depth}");
    assert!(st.n_active >= 4, "{} active", st.n_active);
    // Without self-contact A passes into B.
    let p0 = StepProblem::new(&x, &tris, &f_old, MAT, &presc).with_options(tight());
    let free = solve_step(&p0, &mut Reuse::default()).unwrap();
    let depth0 = largest_depth(&add(&x, &free.u), &tris[..tris.len() - 2], na);
    eprintln!("U: largest depth {depth:.3e} with self-contact, {depth0:.3e} without");
    assert!(depth0 > 100.0 * depth);
}

/// Neighbours along a boundary never make contact: the U pulled apart (A's
/// side moved away from B) and a block stretched, with the reach widened by
/// a predicted travel so that many pairs of one piece are candidates: no
/// pair is active at the solution and the displacements are those of the
/// solve without the term (to 1e-9 of the largest: the term's
/// sub-increments take another path to the same elastic solution).
#[test]
fn a_boundary_in_tension_makes_no_contact() {
    let eps = DEFAULT_PENALTY_FACTOR * (MAT.lambda + 2.0 * MAT.mu);
    let (ux, utris, na) = u_shape();
    let block = grid(8, 4, 2.0, 1.0, 0.0, 1);
    let stretch = |x: &[Point]| {
        let left = nodes_where(x, |p| p[0] == 0.0);
        let right = nodes_where(x, |p| p[0] == 2.0);
        let mut p = fix(&left, 0, 0.0);
        p.extend(fix(&left[..1], 1, 0.0));
        p.extend(fix(&right, 0, 0.05));
        p
    };
    let cases: [Case; 2] = [
        ("U pulled apart", &ux, &utris, pushed(&ux, na, -0.02)),
        ("block stretched", &block.x, &block.tris, stretch(&block.x)),
    ];
    for (name, x, tris, presc) in cases {
        let f_old = vec![Mat2::identity(); tris.len()];
        // A predicted travel alternating in sign from particle to particle,
        // across the kerf (the U) or the block's height (the block), so
        // that the swept reach takes in pairs of one piece.
        let amp = if name == "U pulled apart" { [H, 0.0] } else { [0.0, 0.6] };
        let travel: Vec<Point> = (0..x.len())
            .map(|i| if i % 2 == 0 { amp } else { [-amp[0], -amp[1]] })
            .collect();
        let pc = PieceContact::with_self_contact(x, tris, eps, H, &travel, &travel);
        assert!(pc.pairs.len() > 20, "{name}: {} pairs", pc.pairs.len());
        let with = StepProblem::new(x, tris, &f_old, MAT, &presc)
            .with_options(tight())
            .with_pieces(Some(&pc));
        let a = solve_step(&with, &mut Reuse::default()).expect(name);
        let without = StepProblem::new(x, tris, &f_old, MAT, &presc).with_options(tight());
        let b = solve_step(&without, &mut Reuse::default()).expect(name);
        let xe = add(x, &a.u);
        let st = pc.state(&xe);
        assert_eq!(st.n_active, 0, "{name}");
        assert!(st.force.iter().all(|f| f[0] == 0.0 && f[1] == 0.0), "{name}");
        let scale = b.u.iter().map(|u| u[0].hypot(u[1])).fold(0.0, f64::max);
        let diff =
            a.u.iter()
                .zip(&b.u)
                .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
                .fold(0.0, f64::max);
        eprintln!(
            "{name}: {} candidate pairs, none active; |u - u_without| {diff:.1e} of {scale:.1e}",
            pc.pairs.len()
        );
        assert!(scale > 0.0 && diff <= 1e-9 * scale, "{name}: {diff} of {scale}");
    }
}
