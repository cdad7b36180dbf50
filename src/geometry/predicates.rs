//! Every exact geometric predicate of pfem, in one place.
//!
//! * [`orient2d`] and [`incircle`] are Shewchuk's adaptive exact predicates
//!   (the `robust` crate; this file is its only user). [`incircle_fast`] is
//!   the sign of [`incircle`], faster at the ties of axis-aligned lattices.
//! * [`convex_interiors_overlap`] and [`strictly_in_triangle`] (the tool's cut of the
//!   mesh, docs/method.md §3) use the signs of [`orient2d`] only.
//! * [`circumradius_le`], [`strictly_in_diametral_circle`] and [`edge_le_2r`] are
//!   the alpha-shape tests of docs/method.md §2. Each evaluates a polynomial sign in `f64`
//!   with a forward error bound (a "floating-point filter"); when the bound cannot
//!   decide the sign (near or at a tie), the same polynomial is evaluated exactly
//!   with big integers built from the inputs' mantissas and exponents, so the
//!   answer is always the exact answer for the given `f64` inputs.
//!
//! The radius `r` is an `f64` input like the coordinates: `r = alpha * h_min` is
//! rounded once by the caller, and "ties" mean exact equality with that `f64`.
//!
//! # Range where the predicates are exact
//!
//! [`coordinate_in_exact_range`]: a coordinate must be finite and either zero or
//! of magnitude in `[EXACT_MIN, EXACT_MAX] = [2^-142, 2^201]`
//! (about `[1.8e-43, 3.2e60]`). These are the bounds under which Shewchuk's
//! predicates (used by `robust` and by `spade` for the triangulation) can neither
//! overflow nor underflow. Our own filtered predicates are exact for all finite
//! inputs (the filter checks its own intermediates for overflow/underflow and
//! falls back to exact integer arithmetic), so the binding bound is Shewchuk's.
//! `r` must be finite and positive.

use num_bigint::{BigInt, Sign};
use std::cmp::Ordering;

use crate::Point;

/// Smallest allowed nonzero coordinate magnitude, `2^-142`.
pub const EXACT_MIN: f64 = 1.793662034335766e-43;
/// Largest allowed coordinate magnitude, `2^201`.
pub const EXACT_MAX: f64 = 3.2138760885179806e60;

/// Unit roundoff of `f64`, `u = 2^-53`.
const U: f64 = f64::EPSILON * 0.5;
/// Filter intermediates must lie in `[TINY, HUGE]` (or be exact zeros) for the
/// error bounds to hold: far from the subnormal range and from overflow.
const TINY: f64 = 1.0e-270; // ~2^-897
const HUGE: f64 = 1.0e270;

/// True if `c` is a coordinate value for which all predicates here are exact:
/// finite, and zero or with `EXACT_MIN <= |c| <= EXACT_MAX`.
pub fn coordinate_in_exact_range(c: f64) -> bool {
    c.is_finite() && (c == 0.0 || (c.abs() >= EXACT_MIN && c.abs() <= EXACT_MAX))
}

/// True if both coordinates of `p` are in the exact range.
pub fn point_in_exact_range(p: Point) -> bool {
    coordinate_in_exact_range(p[0]) && coordinate_in_exact_range(p[1])
}

fn coord(p: Point) -> robust::Coord<f64> {
    robust::Coord { x: p[0], y: p[1] }
}

/// Exact orientation: `> 0` if `a, b, c` are counter-clockwise, `< 0` if
/// clockwise, `0` if collinear. The value approximates twice the signed area
/// `(b - a) x (c - a)`; only its sign is exact.
pub fn orient2d(a: Point, b: Point, c: Point) -> f64 {
    robust::orient2d(coord(a), coord(b), coord(c))
}

/// Exact in-circle test: `> 0` if `d` is strictly inside the circle through the
/// counter-clockwise `a, b, c`, `< 0` outside, `0` on it.
pub fn incircle(a: Point, b: Point, c: Point, d: Point) -> f64 {
    robust::incircle(coord(a), coord(b), coord(c), coord(d))
}

/// The sign of [`incircle`], exact, faster at the ties of axis-aligned
/// lattices: Shewchuk's static filter (stage A of his adaptive `incircle`,
/// error bound `(10 + 96 eps) eps * permanent`, `eps = 2^-53`) decides most
/// calls; when it cannot, four points forming an axis-parallel rectangle (two
/// x values and two y values, each shared by exactly two of the points) are
/// exactly co-circular, so `0` is returned without the exact expansion
/// arithmetic that the adaptive predicate needs to prove a zero (the cells of
/// square grids, and the mirror-symmetric quadruples of a particle ring, are
/// such rectangles). Anything else goes to [`incircle`].
#[inline]
pub fn incircle_fast(a: Point, b: Point, c: Point, d: Point) -> f64 {
    const EPS: f64 = f64::EPSILON * 0.5;
    const ERR_A: f64 = (10.0 + 96.0 * EPS) * EPS;
    let (adx, ady) = (a[0] - d[0], a[1] - d[1]);
    let (bdx, bdy) = (b[0] - d[0], b[1] - d[1]);
    let (cdx, cdy) = (c[0] - d[0], c[1] - d[1]);
    let (bdxcdy, cdxbdy) = (bdx * cdy, cdx * bdy);
    let alift = adx * adx + ady * ady;
    let (cdxady, adxcdy) = (cdx * ady, adx * cdy);
    let blift = bdx * bdx + bdy * bdy;
    let (adxbdy, bdxady) = (adx * bdy, bdx * ady);
    let clift = cdx * cdx + cdy * cdy;
    let det = alift * (bdxcdy - cdxbdy) + blift * (cdxady - adxcdy) + clift * (adxbdy - bdxady);
    let permanent = (bdxcdy.abs() + cdxbdy.abs()) * alift
        + (cdxady.abs() + adxcdy.abs()) * blift
        + (adxbdy.abs() + bdxady.abs()) * clift;
    let err = ERR_A * permanent;
    if det > err || -det > err {
        return det;
    }
    let p = [a, b, c, d];
    let rect = (0..4).all(|i| {
        let sx = (0..4).filter(|&j| j != i && p[j][0] == p[i][0]).count();
        let sy = (0..4).filter(|&j| j != i && p[j][1] == p[i][1]).count();
        sx == 1 && sy == 1
    });
    if rect {
        0.0
    } else {
        incircle(a, b, c, d)
    }
}

#[inline]
fn ok(v: f64) -> bool {
    let a = v.abs();
    (TINY..=HUGE).contains(&a)
}

/// Circumradius test `R(a, b, c) <= r`, exact.
///
/// With `o = (b - a) x (c - a)` (twice the signed area),
/// `R^2 = |ab|^2 |bc|^2 |ca|^2 / (4 o^2)`, so for `o != 0`
/// `R <= r  <=>  |ab|^2 |bc|^2 |ca|^2 <= 4 r^2 o^2` (a degree-6 polynomial
/// inequality). Collinear (or coincident) points have `R = infinity`: `false`.
/// `r` must be finite and `>= 0`.
pub fn circumradius_le(a: Point, b: Point, c: Point, r: f64) -> bool {
    match circumradius_filter(a, b, c, r) {
        Some(ans) => ans,
        None => circumradius_exact(a, b, c, r),
    }
}

/// The floating-point filter of [`circumradius_le`]: `Some(answer)` when the
/// error bound decides, `None` otherwise.
///
/// Error analysis (u = 2^-53, every computed difference `fl(b-a) = (b-a)(1+d)`,
/// `|d| <= u`): a squared length `fl(dx^2 + dy^2)` has relative error
/// `<= (1+u)^4 - 1 < 4.01u`; the product of three `< 14.2u` (bound used: 16u).
/// `o = t1 - t2`, `t1 = dx1*dy2`, `t2 = dy1*dx2`: absolute error
/// `<= 4.1u (|t1| + |t2|)` (bound used: 5u). The right side `4 r^2 o^2` is
/// evaluated on `|o| -/+ err` with a further relative slack of 8u. All
/// intermediates must be exact zeros or lie in `[1e-270, 1e270]`, so that
/// neither overflow nor underflow spoils the bounds; otherwise: `None`.
fn circumradius_filter(a: Point, b: Point, c: Point, r: f64) -> Option<bool> {
    let abx = b[0] - a[0];
    let aby = b[1] - a[1];
    let bcx = c[0] - b[0];
    let bcy = c[1] - b[1];
    let cax = a[0] - c[0];
    let cay = a[1] - c[1];
    let l1 = abx * abx + aby * aby;
    let l2 = bcx * bcx + bcy * bcy;
    let l3 = cax * cax + cay * cay;
    if !(ok(l1) && ok(l2) && ok(l3)) {
        return None;
    }
    let l12 = l1 * l2;
    let p = l12 * l3;
    if !(ok(l12) && ok(p)) {
        return None;
    }
    // o = (b-a) x (c-a) = abx * (-cay) - aby * (-cax)
    let t1 = abx * (-cay);
    let t2 = aby * (-cax);
    if !((abx == 0.0 || cay == 0.0 || ok(t1)) && (aby == 0.0 || cax == 0.0 || ok(t2))) {
        return None;
    }
    let o = (t1 - t2).abs();
    let err_o = 5.0 * U * (t1.abs() + t2.abs());
    if o <= err_o {
        return None; // sign of the area not certain (near-collinear)
    }
    if !(r.is_finite() && r >= 0.0) {
        return None;
    }
    if r == 0.0 {
        return Some(false); // p > 0 here, so R > 0 = r
    }
    let r2 = r * r;
    if !ok(r2) {
        return None;
    }
    let olo = o - err_o;
    let ohi = o + err_o;
    let rhs_lo = 4.0 * r2 * (olo * olo) * (1.0 - 8.0 * U);
    let rhs_hi = 4.0 * r2 * (ohi * ohi) * (1.0 + 8.0 * U);
    if !(ok(rhs_lo) && ok(rhs_hi) && ok(olo * olo)) {
        return None;
    }
    let p_lo = p * (1.0 - 16.0 * U);
    let p_hi = p * (1.0 + 16.0 * U);
    if p_hi < rhs_lo {
        Some(true)
    } else if p_lo > rhs_hi {
        Some(false)
    } else {
        None
    }
}

/// Exact evaluation of [`circumradius_le`] with big integers.
pub fn circumradius_exact(a: Point, b: Point, c: Point, r: f64) -> bool {
    let [ax, ay, bx, by, cx, cy, rr] = to_common_integers([a[0], a[1], b[0], b[1], c[0], c[1], r]);
    let abx = &bx - &ax;
    let aby = &by - &ay;
    let bcx = &cx - &bx;
    let bcy = &cy - &by;
    let cax = &ax - &cx;
    let cay = &ay - &cy;
    let o = &abx * (-&cay) + &aby * &cax;
    if o.sign() == Sign::NoSign {
        return false;
    }
    let l1 = &abx * &abx + &aby * &aby;
    let l2 = &bcx * &bcx + &bcy * &bcy;
    let l3 = &cax * &cax + &cay * &cay;
    let lhs = l1 * l2 * l3;
    let rhs = BigInt::from(4) * &rr * &rr * &o * &o;
    lhs <= rhs
}

/// True if `p` lies strictly inside the circle with diameter `ab` (its
/// "diametral circle"), exact: `(a - p) . (b - p) < 0` (Thales). Points on the
/// circle are not inside.
pub fn strictly_in_diametral_circle(a: Point, b: Point, p: Point) -> bool {
    let ux = a[0] - p[0];
    let uy = a[1] - p[1];
    let vx = b[0] - p[0];
    let vy = b[1] - p[1];
    let p1 = ux * vx;
    let p2 = uy * vy;
    // a product is usable if it is an exact zero (a zero factor) or far from
    // underflow/overflow
    let filter_ok = (ux == 0.0 || vx == 0.0 || ok(p1)) && (uy == 0.0 || vy == 0.0 || ok(p2));
    if filter_ok {
        let dot = p1 + p2;
        // each product: relative error <= 3u (two differences, one product);
        // the sum adds u of the result.
        let err = 4.1 * U * (p1.abs() + p2.abs());
        if dot < -err {
            return true;
        }
        if dot > err {
            return false;
        }
        if err == 0.0 {
            // both products are exact zeros, so the dot product is exactly 0
            return false;
        }
    }
    let [ax, ay, bx, by, px, py] = to_common_integers([a[0], a[1], b[0], b[1], p[0], p[1]]);
    let dot = (&ax - &px) * (&bx - &px) + (&ay - &py) * (&by - &py);
    dot.sign() == Sign::Minus
}

/// Exact test `|b - a| <= 2 r`, i.e. `|ab|^2 <= 4 r^2`.
pub fn edge_le_2r(a: Point, b: Point, r: f64) -> bool {
    let dx = b[0] - a[0];
    let dy = b[1] - a[1];
    let l = dx * dx + dy * dy;
    let rhs = 4.0 * r * r;
    if ok(l) && ok(rhs) {
        if l * (1.0 + 5.0 * U) < rhs * (1.0 - 2.0 * U) {
            return true;
        }
        if l * (1.0 - 5.0 * U) > rhs * (1.0 + 2.0 * U) {
            return false;
        }
    }
    let [ax, ay, bx, by, rr] = to_common_integers([a[0], a[1], b[0], b[1], r]);
    let dx = &bx - &ax;
    let dy = &by - &ay;
    let l = &dx * &dx + &dy * &dy;
    let rhs = BigInt::from(4) * &rr * &rr;
    l.cmp(&rhs) != Ordering::Greater
}

/// Exact test: do the open interiors of two convex polygons `p` and `q`
/// (counter-clockwise, vertices listed once) intersect, i.e. is their
/// intersection of positive area (docs/method.md §3, the tool's cut)?
///
/// Separating-axis theorem for convex polygons: two closed convex polygons
/// have disjoint interiors if and only if a line through one of their edges
/// has the other polygon in its closed outer half-plane. For the edge
/// `a -> b` of a counter-clockwise polygon the inside is `orient2d(a, b, v) > 0`,
/// so the polygons are separated by that edge when
/// `orient2d(a, b, v) <= 0` for every vertex `v` of the other. Only signs of
/// [`orient2d`] are used, so the answer is exact for the given `f64` inputs;
/// touching (a shared edge, a vertex on an edge, a vertex on a vertex) is not
/// an overlap. A polygon with fewer than three vertices, or with no vertex
/// turning left (zero area), has an empty interior: `false`. Collinear
/// vertices along an edge are allowed.
pub fn convex_interiors_overlap(p: &[Point], q: &[Point]) -> bool {
    let has_area = |poly: &[Point]| {
        let n = poly.len();
        n >= 3 && (0..n).any(|i| orient2d(poly[i], poly[(i + 1) % n], poly[(i + 2) % n]) > 0.0)
    };
    if !has_area(p) || !has_area(q) {
        return false;
    }
    let separated_by_an_edge_of = |a: &[Point], b: &[Point]| {
        (0..a.len()).any(|i| {
            let (s, t) = (a[i], a[(i + 1) % a.len()]);
            s != t && b.iter().all(|&v| orient2d(s, t, v) <= 0.0)
        })
    };
    !(separated_by_an_edge_of(p, q) || separated_by_an_edge_of(q, p))
}

/// Exact test: is `p` strictly inside the triangle `a, b, c` (either
/// orientation; never for a degenerate triangle)? The three [`orient2d`]
/// signs of `p` against the edges are all that of the triangle.
pub fn strictly_in_triangle(a: Point, b: Point, c: Point, p: Point) -> bool {
    let s = orient2d(a, b, c);
    if s == 0.0 {
        return false;
    }
    let same = |o: f64| (o > 0.0) == (s > 0.0) && o != 0.0;
    same(orient2d(a, b, p)) && same(orient2d(b, c, p)) && same(orient2d(c, a, p))
}

/// `(signed mantissa, exponent)` with `x = m * 2^e` exactly (finite `x`).
fn decompose(x: f64) -> (i64, i32) {
    let bits = x.to_bits();
    let neg = bits >> 63 == 1;
    let exp = ((bits >> 52) & 0x7ff) as i32;
    let frac = (bits & ((1u64 << 52) - 1)) as i64;
    let (m, e) = if exp == 0 {
        (frac, -1074)
    } else {
        (frac | (1i64 << 52), exp - 1075)
    };
    (if neg { -m } else { m }, e)
}

/// Scales finite `f64`s by a common power of two `2^-e_min` so that all become
/// integers, exactly. Every polynomial test here is homogeneous, so its sign is
/// unchanged by the common scale.
fn to_common_integers<const N: usize>(v: [f64; N]) -> [BigInt; N] {
    let parts = v.map(|x| {
        assert!(x.is_finite(), "exact predicate on a non-finite value {x}");
        decompose(x)
    });
    let emin = parts
        .iter()
        .filter(|(m, _)| *m != 0)
        .map(|(_, e)| *e)
        .min()
        .unwrap_or(0);
    parts.map(|(m, e)| {
        if m == 0 {
            BigInt::from(0)
        } else {
            BigInt::from(m) << ((e - emin) as usize)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;

    /// Exact rational reference for R <= r via the big-integer path only.
    fn next_up(x: f64) -> f64 {
        f64::from_bits(x.to_bits() + 1)
    }
    fn next_down(x: f64) -> f64 {
        f64::from_bits(x.to_bits() - 1)
    }

    #[test]
    fn decompose_roundtrip() {
        for &x in &[1.0, -2.5, 0.1, 1e-300, 5e-324, -1.7e308, 3.0] {
            let (m, e) = decompose(x);
            // m * 2^e == x: check via f64 (exact for these ranges using powi in two steps)
            let back = (m as f64) * 2f64.powi(e / 2) * 2f64.powi(e - e / 2);
            assert_eq!(back, x, "{x}");
        }
    }

    #[test]
    fn circumradius_ties_are_exact() {
        // 3-4-5 right triangle: R = 2.5 exactly.
        let (a, b, c) = ([0.0, 0.0], [4.0, 0.0], [0.0, 3.0]);
        assert!(circumradius_le(a, b, c, 2.5));
        assert!(circumradius_le(b, c, a, 2.5));
        assert!(circumradius_le(a, c, b, 2.5)); // orientation does not matter
        assert!(!circumradius_le(a, b, c, next_down(2.5)));
        assert!(circumradius_le(a, b, c, next_up(2.5)));
        assert!(circumradius_exact(a, b, c, 2.5));
        assert!(!circumradius_exact(a, b, c, next_down(2.5)));
        // diamond around a hole of a unit grid: R = 1
        assert!(circumradius_le([1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], 1.0));
        assert!(!circumradius_le([1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], next_down(1.0)));
        // translated far away and scaled by a power of two: still exact
        let s = 1024.0;
        let t = 1.0e6;
        let tr = |p: Point| [p[0] * s + t, p[1] * s - t];
        assert!(circumradius_le(tr(a), tr(b), tr(c), 2.5 * s));
        assert!(!circumradius_le(tr(a), tr(b), tr(c), next_down(2.5 * s)));
    }

    #[test]
    fn circumradius_collinear_and_tiny() {
        assert!(!circumradius_le([0.0, 0.0], [1.0, 1.0], [2.0, 2.0], 1e300));
        // tiny coordinates: filter rejects, exact decides
        let e = 1e-40;
        let (a, b, c) = ([0.0, 0.0], [4.0 * e, 0.0], [0.0, 3.0 * e]);
        assert!(circumradius_le(a, b, c, 2.5 * e + 1e-55));
        assert!(!circumradius_le(a, b, c, 2.4 * e));
        // huge coordinates
        let e = 1e60;
        let (a, b, c) = ([0.0, 0.0], [4.0 * e, 0.0], [0.0, 3.0 * e]);
        assert!(circumradius_le(a, b, c, 2.6 * e));
        assert!(!circumradius_le(a, b, c, 2.4 * e));
    }

    #[test]
    fn circumradius_filter_agrees_with_exact_on_random() {
        let mut s = 0x1234_5678_9abc_def0u64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..20000 {
            let a = [rnd(), rnd()];
            let b = [rnd(), rnd()];
            let c = [rnd(), rnd()];
            let r = rnd() * 2.0;
            assert_eq!(circumradius_le(a, b, c, r), circumradius_exact(a, b, c, r));
            let p = [rnd(), rnd()];
            let dot = (a[0] - p[0]) * (b[0] - p[0]) + (a[1] - p[1]) * (b[1] - p[1]);
            if dot.abs() > 1e-12 {
                assert_eq!(strictly_in_diametral_circle(a, b, p), dot < 0.0);
            }
            let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            if (l - 2.0 * r).abs() > 1e-12 {
                assert_eq!(edge_le_2r(a, b, r), l <= 2.0 * r);
            }
        }
    }

    #[test]
    fn circumradius_float_vs_closed_form() {
        // R = abc / (4 area) in floating point, away from ties
        let (a, b, c) = ([0.0, 0.0], [1.0, 0.0], [0.3, 0.7]);
        let la = 1.0f64;
        let lb = (0.3f64 * 0.3 + 0.49).sqrt();
        let lc = (0.49f64 + 0.49).sqrt();
        let rr = la * lb * lc / (4.0 * 0.5 * 0.7);
        assert!(circumradius_le(a, b, c, rr * (1.0 + 1e-12)));
        assert!(!circumradius_le(a, b, c, rr * (1.0 - 1e-12)));
    }

    #[test]
    fn diametral_circle_boundary_is_not_inside() {
        // Right angle at p: p on the circle with diameter ab.
        assert!(!strictly_in_diametral_circle([4.0, 0.0], [0.0, 3.0], [0.0, 0.0]));
        assert!(strictly_in_diametral_circle([4.0, 0.0], [0.0, 3.0], [0.1, 0.1]));
        assert!(!strictly_in_diametral_circle([4.0, 0.0], [0.0, 3.0], [-0.1, 0.0]));
        // endpoints are on the circle
        assert!(!strictly_in_diametral_circle([1.0, 0.0], [3.0, 0.0], [1.0, 0.0]));
        // tiny nudges decided exactly
        assert!(strictly_in_diametral_circle(
            [-1.0, 0.0],
            [1.0, 0.0],
            [0.0, next_down(1.0)]
        ));
        assert!(!strictly_in_diametral_circle([-1.0, 0.0], [1.0, 0.0], [0.0, 1.0]));
        assert!(!strictly_in_diametral_circle([-1e-42, 0.0], [1e-42, 0.0], [0.0, 1e-42]));
        assert!(strictly_in_diametral_circle(
            [-1e-42, 0.0],
            [1e-42, 0.0],
            [0.0, 0.9e-42]
        ));
    }

    #[test]
    fn edge_le_2r_ties() {
        assert!(edge_le_2r([0.0, 0.0], [2.0, 0.0], 1.0));
        assert!(!edge_le_2r([0.0, 0.0], [2.0, 0.0], next_down(1.0)));
        assert!(edge_le_2r([0.0, 0.0], [3.0, 4.0], 2.5));
        assert!(!edge_le_2r([0.0, 0.0], [3.0, 4.0], next_down(2.5)));
        assert!(edge_le_2r([0.0, 0.0], [3e-41, 4e-41], 2.5e-41 * (1.0 + 1e-15)));
    }

    #[test]
    fn orient_and_incircle_signs() {
        assert!(orient2d([0.0, 0.0], [1.0, 0.0], [0.0, 1.0]) > 0.0);
        assert!(orient2d([0.0, 0.0], [0.0, 1.0], [1.0, 0.0]) < 0.0);
        assert_eq!(orient2d([0.0, 0.0], [1.0, 1.0], [2.0, 2.0]), 0.0);
        assert_eq!(incircle([0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]), 0.0);
        assert!(incircle([0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 0.5]) > 0.0);
    }

    #[test]
    fn incircle_fast_has_the_sign_of_incircle() {
        let mut rng = Rng(3);
        let mut u = || rng.f();
        let sign = |x: f64| (x > 0.0) as i32 - (x < 0.0) as i32;
        for k in 0..20000 {
            // random, rounded-rectangle, near-co-circular and lattice quadruples
            let q: [Point; 4] = match k % 4 {
                0 => [[u(), u()], [u(), u()], [u(), u()], [u(), u()]],
                1 => {
                    let (x0, x1, y0, y1) = (u(), u(), u(), u());
                    let mut q = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
                    if k % 8 == 1 {
                        q[2][0] = x1 + f64::EPSILON * x1; // one ulp off: no tie
                    }
                    q
                }
                2 => {
                    let t = [u(), u(), u(), u()].map(|t| t * std::f64::consts::TAU);
                    let (cx, cy, r) = (u(), u(), 0.5 + u());
                    t.map(|t| [cx + r * t.cos(), cy + r * t.sin()])
                }
                _ => [0, 1, 2, 3].map(|_| [(u() * 4.0).floor() * 0.1, (u() * 4.0).floor() * 0.1]),
            };
            assert_eq!(
                sign(incircle_fast(q[0], q[1], q[2], q[3])),
                sign(incircle(q[0], q[1], q[2], q[3])),
                "{q:?}"
            );
        }
    }

    #[test]
    fn exact_range() {
        assert!(coordinate_in_exact_range(0.0));
        assert!(coordinate_in_exact_range(-1.0e60));
        assert!(coordinate_in_exact_range(EXACT_MAX));
        assert!(!coordinate_in_exact_range(next_up(EXACT_MAX)));
        assert!(coordinate_in_exact_range(EXACT_MIN));
        assert!(!coordinate_in_exact_range(next_down(EXACT_MIN)));
        assert!(!coordinate_in_exact_range(f64::NAN));
        assert!(!coordinate_in_exact_range(f64::INFINITY));
        assert_eq!(EXACT_MIN, 2f64.powi(-142));
        assert_eq!(EXACT_MAX, 2f64.powi(201));
    }
}
