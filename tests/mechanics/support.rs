//! Mesh builders and helpers of the `mechanics` tests.

use pfem::mechanics::element::ElementKind;
use pfem::mechanics::material::NeoHooke;
use pfem::mechanics::newton::{solve_step, NewtonOptions, Prescribed, Reuse, StepProblem, StepSolution};
use pfem::testing::Rng;
use pfem::{Mat2, Point};

pub const MAT: NeoHooke = NeoHooke {
    mu: 925.0,
    lambda: 2160.0,
};

pub struct Mesh {
    pub x: Vec<Point>,
    pub tris: Vec<[u32; 3]>,
}

/// Structured grid on [0,w]x[0,h], nx by ny cells, each cell split in two
/// triangles (alternating diagonals), counter-clockwise. `perturb` moves
/// interior nodes randomly by up to `perturb` times the cell size (seeded).
pub fn grid(nx: usize, ny: usize, w: f64, h: f64, perturb: f64, seed: u64) -> Mesh {
    let mut rng = Rng(seed);
    let (dx, dy) = (w / nx as f64, h / ny as f64);
    let mut x = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            let mut p = [i as f64 * dx, j as f64 * dy];
            if i > 0 && i < nx && j > 0 && j < ny {
                p[0] += perturb * dx * rng.s();
                p[1] += perturb * dy * rng.s();
            }
            x.push(p);
        }
    }
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut tris = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if (i + j) % 2 == 0 {
                tris.push([a, b, c]);
                tris.push([a, c, d]);
            } else {
                tris.push([a, b, d]);
                tris.push([b, c, d]);
            }
        }
    }
    Mesh { x, tris }
}

/// Annulus a <= r <= r_out, full circle: `nr` radial layers (geometric
/// grading, cells of aspect ~1 when nt ~ 2 pi nr / ln(r_out/a)), `nt` sectors.
pub fn polar(a: f64, r_out: f64, nr: usize, nt: usize) -> Mesh {
    let mut x = Vec::new();
    for i in 0..=nr {
        let r = a * (r_out / a).powf(i as f64 / nr as f64);
        for j in 0..nt {
            let t = 2.0 * std::f64::consts::PI * j as f64 / nt as f64;
            x.push([r * t.cos(), r * t.sin()]);
        }
    }
    let id = |i: usize, j: usize| (i * nt + (j % nt)) as u32;
    let mut tris = Vec::new();
    for i in 0..nr {
        for j in 0..nt {
            let (p00, p10, p11, p01) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if (i + j) % 2 == 0 {
                tris.push([p00, p10, p11]);
                tris.push([p00, p11, p01]);
            } else {
                tris.push([p00, p10, p01]);
                tris.push([p10, p11, p01]);
            }
        }
    }
    Mesh { x, tris }
}

pub fn nodes_where(x: &[Point], f: impl Fn(Point) -> bool) -> Vec<u32> {
    (0..x.len() as u32).filter(|&i| f(x[i as usize])).collect()
}

pub fn fix(nodes: &[u32], comp: u8, inc: f64) -> Vec<Prescribed> {
    nodes
        .iter()
        .map(|&n| Prescribed {
            node: n,
            comp,
            increment: inc,
        })
        .collect()
}

pub fn tight() -> NewtonOptions {
    NewtonOptions {
        tol_rel: 1e-13,
        ..NewtonOptions::default()
    }
}

pub fn problem<'a>(
    xi: &'a [Point],
    tris: &'a [[u32; 3]],
    f_old: &'a [Mat2],
    presc: &'a [Prescribed],
    options: NewtonOptions,
) -> StepProblem<'a> {
    StepProblem::new(xi, tris, f_old, MAT, presc).with_options(options)
}

pub fn add(x: &[Point], u: &[Point]) -> Vec<Point> {
    x.iter().zip(u).map(|(a, b)| [a[0] + b[0], a[1] + b[1]]).collect()
}

pub fn rel(a: &Mat2, b: &Mat2) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

/// Plane-strain neo-Hooke Cauchy stress for F = diag(a, s).
pub fn sigma_diag(a: f64, s: f64) -> (f64, f64) {
    let j = a * s;
    let p = 0.5 * MAT.lambda * (j * j - 1.0);
    ((MAT.mu * (a * a - 1.0) + p) / j, (MAT.mu * (s * s - 1.0) + p) / j)
}

/// Lateral stretch `a` with sigma_xx(diag(a, s)) = 0 (scalar Newton).
pub fn lateral_stretch(s: f64) -> f64 {
    let (mu, l) = (MAT.mu, MAT.lambda);
    // tau_xx = mu (a^2 - 1) + l/2 (a^2 s^2 - 1) = 0: solve in a.
    let mut a = 1.0;
    for _ in 0..100 {
        let g = mu * (a * a - 1.0) + 0.5 * l * (a * a * s * s - 1.0);
        let dg = 2.0 * mu * a + l * a * s * s;
        let da = g / dg;
        a -= da;
        if da.abs() < 1e-16 * a {
            break;
        }
    }
    a
}

/// A plate with a hole (radii 1 and 4, `nr` rings) pulled on its outer
/// circle by the increment `s (x, -0.3 y)` every step: a smooth,
/// non-homogeneous load path.
pub fn plate_problem(nr: usize, s: f64) -> (Mesh, Vec<Prescribed>) {
    let m = polar(1.0, 4.0, nr, (4.5 * nr as f64).round() as usize);
    let mut p = Vec::new();
    for n in nodes_where(&m.x, |q| (q[0].hypot(q[1]) - 4.0).abs() < 1e-9) {
        let q = m.x[n as usize];
        p.push(Prescribed {
            node: n,
            comp: 0,
            increment: s * q[0],
        });
        p.push(Prescribed {
            node: n,
            comp: 1,
            increment: -0.3 * s * q[1],
        });
    }
    (m, p)
}

/// `steps` load steps of [`plate_problem`]`(nr, stretch)` on its fixed mesh
/// (positions moved, `F_old` the previous step's Gauss-point `F`) with
/// `options` and `element`; from step 2 on, the predicted start from the
/// previous increments when `predictor`.
pub fn plate_path(
    nr: usize,
    stretch: f64,
    steps: usize,
    options: NewtonOptions,
    element: ElementKind,
    predictor: bool,
) -> Vec<StepSolution> {
    let (m, presc) = plate_problem(nr, stretch);
    let mut x = m.x.clone();
    let mut f_old = vec![Mat2::identity(); m.tris.len()];
    let mut out: Vec<StepSolution> = Vec::new();
    let mut reuse = Reuse::default();
    for _ in 0..steps {
        let (u1, u2) = match out.len() {
            _ if !predictor => (None, None),
            0 => (None, None),
            1 => (Some(out[0].u.clone()), None),
            k => (Some(out[k - 1].u.clone()), Some(out[k - 2].u.clone())),
        };
        let p = problem(&x, &m.tris, &f_old, &presc, options)
            .with_element(element)
            .with_previous(u1.as_deref(), u2.as_deref());
        let sol = solve_step(&p, &mut reuse).unwrap_or_else(|e| panic!("{e}"));
        x = add(&x, &sol.u);
        f_old = sol.gauss_f.clone();
        out.push(sol);
    }
    out
}

/// What [`tangent_fd_error`] measured.
pub struct TangentCheck {
    /// The largest `|fd - K|` over the largest `|K|` entry.
    pub worst: f64,
    /// The largest `|K|` entry.
    pub kscale: f64,
    /// Entries in the assembly pattern.
    pub nnz: usize,
}

/// The assembled tangent of `p` at the positions `x` against central
/// differences (step 1e-7) of its residual, over the free dofs; `each(i, d,
/// fd)` sees the difference `fd` of the residual's dof `i` for the perturbed
/// dof `d` (both mesh dofs `2 node + comp`).
pub fn tangent_fd_error(p: &StepProblem, x: &[Point], mut each: impl FnMut(usize, usize, f64)) -> TangentCheck {
    use pfem::mechanics::newton::{system_at, NO_EQUATION};
    let sys = system_at(p, x).unwrap();
    let n_eq = sys.eq.iter().filter(|&&e| e != NO_EQUATION).count();
    let mut k = vec![vec![0.0; n_eq]; n_eq];
    for &(r, c, v) in &sys.entries {
        k[r][c] += v;
    }
    let kscale = sys.entries.iter().map(|e| e.2.abs()).fold(0.0, f64::max);
    let h = 1e-7;
    let mut worst = 0.0f64;
    for (d, &ed) in sys.eq.iter().enumerate() {
        if ed == NO_EQUATION {
            continue;
        }
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[d / 2][d % 2] += h;
        xm[d / 2][d % 2] -= h;
        let (rp, rm) = (system_at(p, &xp).unwrap().residual, system_at(p, &xm).unwrap().residual);
        for (i, &ei) in sys.eq.iter().enumerate() {
            if ei == NO_EQUATION {
                continue;
            }
            let fd = (rp[i] - rm[i]) / (2.0 * h);
            worst = worst.max((fd - k[ei as usize][ed as usize]).abs() / kscale);
            each(i, d, fd);
        }
    }
    TangentCheck {
        worst,
        kscale,
        nnz: sys.nnz,
    }
}
