//! Validation of a parsed scene: ranges and cross-key rules, one
//! [`SceneError::Invalid`] naming the key for the first problem found.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::particles::{self, MAX_PARTICLES};
use super::{Bc, NamedSet, Num, ParticleSpec, Scene, SceneError, Selector, Shape, Tool, DEFAULT_TRIANGLE, MAX_STEPS};
use crate::Point;

/// Largest `alpha_shape.alpha`: `4 alpha^2` (the critical `lambda_C`) and
/// `2 alpha` (the critical stretch) are then finite (`4e300`).
pub const MAX_ALPHA: f64 = 1e150;
/// Smallest `alpha_shape.alpha`: `4 alpha^2` is then a normal number, not 0.
pub const MIN_ALPHA: f64 = 1e-150;

/// The one rule of `alpha_shape.alpha` (and of `pfem detect --alpha`):
/// finite, between [`MIN_ALPHA`] and [`MAX_ALPHA`]. (`r = alpha h_min` must also be
/// finite and > 0; `pfem init` checks that, when `h_min` is known.)
pub fn alpha_rule(a: f64) -> Result<(), String> {
    if !a.is_finite() {
        Err(format!("must be a finite number, got {}", Num(a)))
    } else if a <= 0.0 {
        Err(format!("must be > 0, got {}", Num(a)))
    } else if a > MAX_ALPHA {
        Err(format!(
            "must be <= {} (so that the critical lambda_C = 4 alpha^2 is finite), got {}",
            Num(MAX_ALPHA),
            Num(a)
        ))
    } else if a < MIN_ALPHA {
        Err(format!(
            "must be >= {} (so that the critical lambda_C = 4 alpha^2 is not 0), got {}",
            Num(MIN_ALPHA),
            Num(a)
        ))
    } else {
        Ok(())
    }
}

/// The one rule of `solver.tol` (and of `pfem solve --tol`): in (0, 1).
pub fn tol_rule(t: f64) -> Result<(), String> {
    if !t.is_finite() {
        Err(format!("must be a finite number, got {}", Num(t)))
    } else if t <= 0.0 {
        Err(format!("must be > 0, got {}", Num(t)))
    } else if t >= 1.0 {
        Err(format!("must be < 1, got {}", Num(t)))
    } else {
        Ok(())
    }
}

/// The one rule of `solver.max_iter` (and of `pfem solve --max-iter`): >= 1.
pub fn max_iter_rule(m: u32) -> Result<(), String> {
    if m < 1 {
        Err("must be >= 1, got 0".into())
    } else {
        Ok(())
    }
}

/// The one rule of `solver.max_cuts` (and of `pfem solve --max-cuts`): <= 60.
pub fn max_cuts_rule(c: u32) -> Result<(), String> {
    if c > 60 {
        Err(format!("must be <= 60, got {c}"))
    } else {
        Ok(())
    }
}

/// The one rule of `solver.growth`: in `[1, 10]`.
pub fn growth_rule(g: f64) -> Result<(), String> {
    if !(1.0..=10.0).contains(&g) {
        Err(format!("must be in [1, 10] (1: no growth), got {}", Num(g)))
    } else {
        Ok(())
    }
}

/// The one rule of `solver.min_fraction`: in `[0, 1)`.
pub fn min_fraction_rule(f: f64) -> Result<(), String> {
    if !(0.0..1.0).contains(&f) {
        Err(format!("must be in [0, 1) (0: no limit), got {}", Num(f)))
    } else {
        Ok(())
    }
}

struct Check<'a> {
    origin: &'a str,
}

impl Check<'_> {
    fn err(&self, key: impl Into<String>, message: impl Into<String>) -> SceneError {
        SceneError::Invalid {
            origin: self.origin.to_string(),
            key: key.into(),
            message: message.into(),
        }
    }

    fn finite(&self, key: &str, v: f64) -> Result<(), SceneError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.err(key, format!("must be a finite number, got {}", Num(v))))
        }
    }

    fn rule(&self, key: &str, r: Result<(), String>) -> Result<(), SceneError> {
        r.map_err(|m| self.err(key, m))
    }

    fn positive(&self, key: &str, v: f64) -> Result<(), SceneError> {
        self.finite(key, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(self.err(key, format!("must be > 0, got {}", Num(v))))
        }
    }

    fn point(&self, key: &str, p: Point) -> Result<(), SceneError> {
        for (i, v) in p.iter().enumerate() {
            if !v.is_finite() {
                return Err(self.err(
                    format!("{key}[{i}]"),
                    format!("must be a finite number, got {}", Num(*v)),
                ));
            }
        }
        Ok(())
    }

    fn required(&self, shape: Shape, key: &str, v: Option<f64>) -> Result<f64, SceneError> {
        v.ok_or_else(|| {
            self.err(
                format!("particles.{key}"),
                format!("missing (required for shape = \"{}\")", shape.as_str()),
            )
        })
    }
}

fn cross(o: Point, a: Point, b: Point) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Signed area of a polygon (positive when counter-clockwise).
pub fn signed_area(poly: &[Point]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0
}

/// Whether closed segments `ab` and `cd` intersect (including touching).
fn segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool {
    let d1 = cross(c, d, a);
    let d2 = cross(c, d, b);
    let d3 = cross(a, b, c);
    let d4 = cross(a, b, d);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0)) {
        return true;
    }
    let on = |p: Point, q: Point, r: Point| {
        cross(p, q, r) == 0.0
            && r[0] >= p[0].min(q[0])
            && r[0] <= p[0].max(q[0])
            && r[1] >= p[1].min(q[1])
            && r[1] <= p[1].max(q[1])
    };
    on(c, d, a) || on(c, d, b) || on(a, b, c) || on(a, b, d)
}

/// First pair of non-adjacent edges `(i, j)` of a closed polygon that touch or
/// cross (edge `i` runs from vertex `i` to `i+1`), or `None` for a simple polygon.
pub fn self_intersection(poly: &[Point]) -> Option<(usize, usize)> {
    let n = poly.len();
    for i in 0..n {
        for j in i + 1..n {
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                continue;
            }
            if segments_intersect(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]) {
                return Some((i, j));
            }
        }
    }
    None
}

impl Scene {
    /// Check ranges and cross-key rules (called by the parsers; call it again
    /// after changing a field, e.g. for a command-line override). With
    /// `base_dir`, `particles.file` must exist relative to it.
    pub fn validate(&self, origin: &str, base_dir: Option<&Path>) -> Result<(), SceneError> {
        let c = Check { origin };
        if self.name.trim().is_empty() {
            return Err(c.err("name", "must not be empty"));
        }
        self.validate_particles(&c, base_dir)?;

        let m = &self.material;
        c.positive("material.mu", m.mu)?;
        c.finite("material.lambda", m.lambda)?;
        // The material's one rule (mechanics::material::NeoHooke): for lambda < 0
        // the volumetric energy lambda/4 (J^2 - 1) is unbounded below as J grows.
        if m.lambda < 0.0 {
            return Err(c.err(
                "material.lambda",
                format!(
                    "must be >= 0 (for lambda < 0 the volumetric energy lambda/4 (J^2 - 1) has no lower bound), got {}",
                    Num(m.lambda)
                ),
            ));
        }

        self.validate_j2(&c)?;

        c.rule("alpha_shape.alpha", alpha_rule(self.alpha_shape.alpha))?;

        if self.steps.count < 1 {
            return Err(c.err("steps.count", "must be >= 1, got 0"));
        }
        if self.steps.count > MAX_STEPS {
            return Err(c.err(
                "steps.count",
                format!("must be <= {MAX_STEPS}, got {}", self.steps.count),
            ));
        }

        c.point("loads.body_force", self.loads.body_force)?;

        let mut seen = BTreeSet::new();
        for (i, f) in self.output.fields.iter().enumerate() {
            if !seen.insert(*f) {
                return Err(c.err(format!("output.fields[{i}]"), "listed twice"));
            }
        }

        let s = &self.solver;
        c.rule("solver.tol", tol_rule(s.tol))?;
        c.rule("solver.max_iter", max_iter_rule(s.max_iter))?;
        c.rule("solver.max_cuts", max_cuts_rule(s.max_cuts))?;

        self.validate_dynamics(&c)?;
        c.rule("solver.growth", growth_rule(s.growth))?;
        c.rule("solver.min_fraction", min_fraction_rule(s.min_fraction))?;

        if let Some(t) = &self.tool {
            validate_tool(&c, t)?;
            if t.release_material && self.solver.dynamics != super::DynamicsMode::Bossak {
                return Err(c.err(
                    "tool.release_material",
                    "is only for a dynamic solve: set solver.dynamics = \"bossak\" (a quasi-static free particle has no velocity)",
                ));
            }
        }

        for (i, bc) in self.bc.iter().enumerate() {
            self.validate_bc(&c, i, bc)?;
        }
        self.validate_bc_names(&c)?;
        Ok(())
    }

    /// The J2 keys of `[material]` (docs/method.md §12): only with
    /// `model = "j2"`, which requires `yield_stress > 0`; `hardening >= 0`,
    /// `saturation_stress >= yield_stress` (no softening: the consistency
    /// equation would lose its unique root), `saturation_exponent >= 0`, all
    /// finite (the rules of `mechanics::plasticity::J2::validate`).
    fn validate_j2(&self, c: &Check) -> Result<(), SceneError> {
        use super::MaterialModel;
        let m = &self.material;
        if m.model != MaterialModel::J2 {
            if let Some((name, _)) = m.j2_keys().into_iter().find(|(_, v)| v.is_some()) {
                return Err(c.err(
                    format!("material.{name}"),
                    format!(
                        "is a key of the J2 model: set material.model = \"j2\" (the model \"{}\" has no yield stress)",
                        m.model.as_str()
                    ),
                ));
            }
            return Ok(());
        }
        let Some(y) = m.yield_stress else {
            return Err(c.err(
                "material.yield_stress",
                "missing (required for material.model = \"j2\"; the initial yield stress, MPa)",
            ));
        };
        c.positive("material.yield_stress", y)?;
        if let Some(h) = m.hardening {
            c.finite("material.hardening", h)?;
            if h < 0.0 {
                return Err(c.err(
                    "material.hardening",
                    format!("must be >= 0 (no softening), got {}", Num(h)),
                ));
            }
        }
        if let Some(s) = m.saturation_stress {
            c.finite("material.saturation_stress", s)?;
            if s < y {
                return Err(c.err(
                    "material.saturation_stress",
                    format!(
                        "must be >= material.yield_stress = {} (no softening), got {}",
                        Num(y),
                        Num(s)
                    ),
                ));
            }
        }
        if let Some(e) = m.saturation_exponent {
            c.finite("material.saturation_exponent", e)?;
            if e < 0.0 {
                return Err(c.err("material.saturation_exponent", format!("must be >= 0, got {}", Num(e))));
            }
        }
        Ok(())
    }

    /// The dynamics keys: `material.density`, `steps.dt` or
    /// `steps.duration` (exactly one), `solver.spectral_radius` and
    /// `loads.initial_velocity` with `solver.dynamics = "bossak"`; none of
    /// the time keys without it.
    fn validate_dynamics(&self, c: &Check) -> Result<(), SceneError> {
        use super::DynamicsMode;
        let dynamic = self.solver.dynamics == DynamicsMode::Bossak;
        let only = |key: &str| {
            c.err(
                key,
                "is only for a dynamic solve: set solver.dynamics = \"bossak\" (the default \"quasi-static\" has no time)",
            )
        };
        if let Some(d) = self.material.density {
            c.positive("material.density", d)?;
        }
        for (key, v) in [("steps.dt", self.steps.dt), ("steps.duration", self.steps.duration)] {
            if let Some(v) = v {
                if !dynamic {
                    return Err(only(key));
                }
                c.positive(key, v)?;
            }
        }
        if let Some(r) = self.solver.spectral_radius {
            if !dynamic {
                return Err(only("solver.spectral_radius"));
            }
            c.finite("solver.spectral_radius", r)?;
            if !(0.5..=1.0).contains(&r) {
                return Err(c.err(
                    "solver.spectral_radius",
                    format!(
                        "must be in [0.5, 1] (the Bossak scheme's range; 1 = no damping), got {}",
                        Num(r)
                    ),
                ));
            }
        }
        c.point("loads.initial_velocity", self.loads.initial_velocity)?;
        if self.loads.initial_velocity != [0.0, 0.0] && !dynamic {
            return Err(only("loads.initial_velocity"));
        }
        if dynamic {
            if self.material.density.is_none() {
                return Err(c.err(
                    "material.density",
                    "missing (required for solver.dynamics = \"bossak\"; t/mm^3 with N, mm, MPa, s)",
                ));
            }
            match (self.steps.dt, self.steps.duration) {
                (None, None) => return Err(c.err(
                    "steps.dt",
                    "missing: give steps.dt (the time step, s) or steps.duration (s) for solver.dynamics = \"bossak\"",
                )),
                (Some(_), Some(_)) => {
                    return Err(c.err(
                        "steps.duration",
                        "give steps.dt or steps.duration, not both (duration = count * dt)",
                    ))
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// `[particles]`: only the keys the shape uses, a finite origin, the
    /// shape's own checks, and at most [`MAX_PARTICLES`] planned particles.
    fn validate_particles(&self, c: &Check, base_dir: Option<&Path>) -> Result<(), SceneError> {
        let p = &self.particles;
        let shape = p.shape;
        let sname = shape.as_str();
        let used: &[&str] = match shape {
            Shape::Rectangle => &["width", "height", "spacing", "lattice"],
            Shape::PlateWithHole => &["width", "height", "hole_radius", "spacing", "lattice"],
            Shape::Annulus => &["inner_radius", "outer_radius", "spacing"],
            Shape::Triangle => &["vertices", "spacing"],
            Shape::File => &["file", "expected_area"],
        };
        let present = [
            ("width", p.width.is_some()),
            ("height", p.height.is_some()),
            ("hole_radius", p.hole_radius.is_some()),
            ("inner_radius", p.inner_radius.is_some()),
            ("outer_radius", p.outer_radius.is_some()),
            ("spacing", p.spacing.is_some()),
            ("lattice", p.lattice.is_some()),
            ("vertices", p.vertices.is_some()),
            ("file", p.file.is_some()),
            ("expected_area", p.expected_area.is_some()),
        ];
        for (k, is) in present {
            if is && !used.contains(&k) {
                return Err(c.err(
                    format!("particles.{k}"),
                    format!(
                        "not used by shape = \"{sname}\" (remove it; this shape takes: {})",
                        used.join(", ")
                    ),
                ));
            }
        }
        c.point("particles.origin", p.origin)?;
        let count = match shape {
            Shape::Rectangle | Shape::PlateWithHole => check_rectangle(c, p)?,
            Shape::Annulus => check_annulus(c, p)?,
            Shape::Triangle => check_triangle(c, p)?,
            Shape::File => check_file(c, p, base_dir)?,
        };
        if count > MAX_PARTICLES {
            return Err(c.err(
                "particles.spacing",
                format!("too small: it would make about {count} particles, more than the limit {MAX_PARTICLES}"),
            ));
        }
        Ok(())
    }

    /// `bc[i].on`: a named set the shape has, an ordered finite box, or
    /// non-empty ids without repeats.
    fn validate_on(&self, c: &Check, i: usize, bc: &Bc) -> Result<(), SceneError> {
        let key = |k: &str| format!("bc[{i}].{k}");
        match &bc.on {
            Selector::Named(n) => {
                let shape = self.particles.shape;
                let ok = match n {
                    NamedSet::Hole => shape == Shape::PlateWithHole,
                    NamedSet::Inner | NamedSet::Outer => shape == Shape::Annulus,
                    _ => true,
                };
                if !ok {
                    return Err(c.err(
                        key("on"),
                        format!(
                            "set \"{}\" does not exist for shape = \"{}\" ({})",
                            n.as_str(),
                            shape.as_str(),
                            if *n == NamedSet::Hole {
                                "only plate_with_hole has a hole"
                            } else {
                                "inner/outer belong to annulus"
                            }
                        ),
                    ));
                }
            }
            Selector::Box(b) => {
                for (j, v) in b.iter().enumerate() {
                    if !v.is_finite() {
                        return Err(c.err(
                            format!("bc[{i}].on.box[{j}]"),
                            format!("must be a finite number, got {}", Num(*v)),
                        ));
                    }
                }
                if b[0] > b[2] || b[1] > b[3] {
                    return Err(c.err(
                        format!("bc[{i}].on.box"),
                        format!(
                            "must be [xmin, ymin, xmax, ymax] with xmin <= xmax and ymin <= ymax, got [{}, {}, {}, {}]",
                            Num(b[0]),
                            Num(b[1]),
                            Num(b[2]),
                            Num(b[3])
                        ),
                    ));
                }
            }
            Selector::Ids(ids) => {
                if ids.is_empty() {
                    return Err(c.err(format!("bc[{i}].on.ids"), "must not be empty"));
                }
                let mut seen = BTreeSet::new();
                for id in ids {
                    if !seen.insert(*id) {
                        return Err(c.err(format!("bc[{i}].on.ids"), format!("lists particle {id} twice")));
                    }
                }
            }
        }
        Ok(())
    }

    /// `bc[i].name`: a simple identifier `[A-Za-z_][A-Za-z0-9_-]*` (no `.`:
    /// it is the prefix of the entry's `name.ux`, ... columns in `pfem
    /// results`), not `tool` (the tool's columns are `tool.fx`, `tool.fy`),
    /// unique, and not the default prefix `bc<j>` of another entry.
    fn validate_bc_names(&self, c: &Check) -> Result<(), SceneError> {
        for (i, bc) in self.bc.iter().enumerate() {
            let Some(name) = &bc.name else { continue };
            let key = format!("bc[{i}].name");
            let mut chars = name.chars();
            let first_ok = chars.next().is_some_and(|ch| ch.is_ascii_alphabetic() || ch == '_');
            let rest_ok = chars.all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-');
            if name.is_empty() {
                return Err(c.err(key, "must not be empty"));
            }
            if !(first_ok && rest_ok) {
                return Err(c.err(
                    key,
                    format!(
                        "{name:?} is not a simple name: a letter or '_', then letters, digits, '_' or '-' (no '.': it is the prefix of the columns {name}.ux, {name}.ry, ... of pfem results)"
                    ),
                ));
            }
            if name == "tool" {
                return Err(c.err(
                    key,
                    "\"tool\" is reserved (the tool's columns of pfem results are tool.fx, tool.fy)",
                ));
            }
            if let Some(j) = self.bc[..i].iter().position(|b| b.name.as_deref() == Some(name)) {
                return Err(c.err(key, format!("{name:?} is already the name of bc[{j}]")));
            }
            if let Some(j) = name
                .strip_prefix("bc")
                .and_then(|d| d.parse::<usize>().ok())
                .filter(|&j| j != i && j < self.bc.len() && self.bc[j].name.is_none() && format!("bc{j}") == *name)
            {
                return Err(c.err(
                    key,
                    format!("{name:?} is the column prefix of the unnamed bc[{j}]: choose another name, or name bc[{j}] too"),
                ));
            }
        }
        Ok(())
    }

    /// `bc[i]`: its selector, then exactly one of fix, displace, affine with
    /// valid values (`about` only with affine).
    fn validate_bc(&self, c: &Check, i: usize, bc: &Bc) -> Result<(), SceneError> {
        let key = |k: &str| format!("bc[{i}].{k}");
        self.validate_on(c, i, bc)?;
        let given: Vec<&str> = [
            ("fix", bc.fix.is_some()),
            ("displace", bc.displace.is_some()),
            ("affine", bc.affine.is_some()),
        ]
        .iter()
        .filter(|(_, g)| *g)
        .map(|(k, _)| *k)
        .collect();
        if given.len() != 1 {
            return Err(c.err(
                format!("bc[{i}]"),
                if given.is_empty() {
                    "needs exactly one of fix, displace, affine (none given)".to_string()
                } else {
                    format!(
                        "needs exactly one of fix, displace, affine (got {})",
                        given.join(" and ")
                    )
                },
            ));
        }
        if bc.about.is_some() && bc.affine.is_none() {
            return Err(c.err(key("about"), "only used with affine"));
        }
        if let Some(f) = &bc.fix {
            if f.is_empty() {
                return Err(c.err(key("fix"), "must list at least one of \"ux\", \"uy\""));
            }
            if f.len() == 2 && f[0] == f[1] {
                return Err(c.err(key("fix"), "lists a component twice"));
            }
        }
        if let Some(d) = &bc.displace {
            if d.ux.is_none() && d.uy.is_none() {
                return Err(c.err(key("displace"), "must give ux and/or uy"));
            }
            if let Some(v) = d.ux {
                c.finite(&key("displace.ux"), v)?;
            }
            if let Some(v) = d.uy {
                c.finite(&key("displace.uy"), v)?;
            }
        }
        if let Some(a) = bc.affine {
            for (r, row) in a.iter().enumerate() {
                for (s, v) in row.iter().enumerate() {
                    if !v.is_finite() {
                        return Err(c.err(
                            format!("bc[{i}].affine[{r}][{s}]"),
                            format!("must be a finite number, got {}", Num(*v)),
                        ));
                    }
                }
            }
            let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
            // An overflow to inf - inf = NaN is refused too.
            if det.is_nan() || det <= 0.0 {
                return Err(c.err(
                    key("affine"),
                    format!("det A must be > 0 (an orientation-preserving map), got {}", Num(det)),
                ));
            }
            if let Some(p) = bc.about {
                c.point(&key("about"), p)?;
            }
        }
        Ok(())
    }
}

/// `[tool]`: at least 3 finite vertices of a simple, counter-clockwise polygon;
/// finite motion; a positive penalty if given.
fn validate_tool(c: &Check, t: &Tool) -> Result<(), SceneError> {
    if t.polygon.len() < 3 {
        return Err(c.err("tool.polygon", format!("needs >= 3 vertices, got {}", t.polygon.len())));
    }
    for (i, p) in t.polygon.iter().enumerate() {
        c.point(&format!("tool.polygon[{i}]"), *p)?;
    }
    if let Some((i, j)) = self_intersection(&t.polygon) {
        return Err(c.err(
            "tool.polygon",
            format!(
                "is not simple: edge {i} (vertex {i} to {}) meets edge {j}",
                (i + 1) % t.polygon.len()
            ),
        ));
    }
    let area = signed_area(&t.polygon);
    if area <= 0.0 {
        return Err(c.err(
            "tool.polygon",
            if area < 0.0 {
                "must be counter-clockwise (it is clockwise: reverse the vertex order)".to_string()
            } else {
                "has zero area".to_string()
            },
        ));
    }
    c.point("tool.translate", t.translate)?;
    c.finite("tool.rotate_deg", t.rotate_deg)?;
    c.point("tool.about", t.about)?;
    // Every position of a vertex over the run is about + s translate +
    // R (vertex - about), s in [0, 1], R a rotation: bounded by this sum.
    let norm = |p: Point| p[0].hypot(p[1]);
    for (i, p) in t.polygon.iter().enumerate() {
        let bound = norm([p[0] - t.about[0], p[1] - t.about[1]]) + norm(t.about) + norm(t.translate);
        if !bound.is_finite() {
            return Err(c.err(
                format!("tool.polygon[{i}]"),
                "leaves the finite numbers over the run (|vertex - about| + |about| + |translate| overflows)",
            ));
        }
    }
    if let Some(k) = t.penalty {
        c.positive("tool.penalty", k)?;
    }
    if let Some(f) = t.friction {
        c.finite("tool.friction", f)?;
        if f < 0.0 {
            return Err(c.err("tool.friction", format!("must be >= 0, got {}", Num(f))));
        }
    }
    if t.contact_pieces && !t.keep_apart {
        return Err(c.err(
            "tool.contact_pieces",
            "needs tool.keep_apart = true (without it the pieces that touch are meshed into one)",
        ));
    }
    validate_cutting_corners(c, t)?;
    if t.self_contact && !t.contact_pieces {
        return Err(c.err(
            "tool.self_contact",
            "needs tool.contact_pieces = true (self-contact is the contact between pieces within one piece)",
        ));
    }
    validate_keyframes(c, t)?;
    Ok(())
}

/// `tool.cutting_corners`: needs `tool.cut`; each index a vertex of the
/// polygon, convex (turning left: a reflex vertex has no tip to cut with),
/// listed once.
fn validate_cutting_corners(c: &Check, t: &Tool) -> Result<(), SceneError> {
    if t.cutting_corners.is_empty() {
        return Ok(());
    }
    if !t.cut {
        return Err(c.err(
            "tool.cutting_corners",
            "needs tool.cut = true (the corners' paths are part of the tool's cut of the mesh)",
        ));
    }
    let m = t.polygon.len();
    for (k, &i) in t.cutting_corners.iter().enumerate() {
        let key = format!("tool.cutting_corners[{k}]");
        if i >= m {
            return Err(c.err(
                key,
                format!(
                    "vertex {i} is not in tool.polygon (it has {m} vertices: 0 to {})",
                    m - 1
                ),
            ));
        }
        let (u, v, w) = (t.polygon[(i + m - 1) % m], t.polygon[i], t.polygon[(i + 1) % m]);
        if (v[0] - u[0]) * (w[1] - v[1]) - (v[1] - u[1]) * (w[0] - v[0]) <= 0.0 {
            return Err(c.err(
                key,
                format!("vertex {i} of tool.polygon is not a convex corner (the polygon does not turn left there)"),
            ));
        }
        if t.cutting_corners[..k].contains(&i) {
            return Err(c.err(key, format!("vertex {i} is listed twice")));
        }
    }
    Ok(())
}

/// `[[tool.keyframe]]`: with keys, `translate` and `rotate_deg` are zero (the
/// path is the keys); each key's `t` is finite, in `(0, 1]` and larger than
/// the previous one; its motion is finite and keeps every vertex finite.
fn validate_keyframes(c: &Check, t: &Tool) -> Result<(), SceneError> {
    if t.keyframes.is_empty() {
        return Ok(());
    }
    if t.translate != [0.0, 0.0] {
        return Err(c.err(
            "tool.translate",
            "must be absent with [[tool.keyframe]] (the keyframes give the translation)",
        ));
    }
    if t.rotate_deg != 0.0 {
        return Err(c.err(
            "tool.rotate_deg",
            "must be absent with [[tool.keyframe]] (the keyframes give the rotation)",
        ));
    }
    let norm = |p: Point| p[0].hypot(p[1]);
    let mut prev = 0.0;
    for (k, key) in t.keyframes.iter().enumerate() {
        let name = |f: &str| format!("tool.keyframe[{k}].{f}");
        c.finite(&name("t"), key.t)?;
        if !(key.t > 0.0 && key.t <= 1.0) {
            return Err(c.err(
                name("t"),
                format!(
                    "must be in (0, 1] (a load factor of the run; t = 0 is the polygon as given), got {}",
                    Num(key.t)
                ),
            ));
        }
        if key.t <= prev {
            return Err(c.err(
                name("t"),
                format!(
                    "must be larger than the previous key's t = {}, got {}",
                    Num(prev),
                    Num(key.t)
                ),
            ));
        }
        prev = key.t;
        c.point(&name("translate"), key.translate)?;
        c.finite(&name("rotate_deg"), key.rotate_deg)?;
        for (i, p) in t.polygon.iter().enumerate() {
            let bound = norm([p[0] - t.about[0], p[1] - t.about[1]]) + norm(t.about) + norm(key.translate);
            if !bound.is_finite() {
                return Err(c.err(
                    name("translate"),
                    format!("moves tool.polygon[{i}] out of the finite numbers"),
                ));
            }
        }
    }
    Ok(())
}

/// The planned particle count ([`particles::planned_count`]); its errors are
/// about `particles.spacing`. Each shape's check calls it at the same place
/// in its order of checks, so a scene with several problems always reports
/// the same first one.
fn planned(c: &Check, p: &ParticleSpec) -> Result<u64, SceneError> {
    particles::planned_count(p).map_err(|m| c.err("particles.spacing", m))
}

/// rectangle, plate_with_hole: positive sizes, whole cells, then the hole fits
/// with a ligament of at least one spacing and a ring of at least 4 particles.
fn check_rectangle(c: &Check, p: &ParticleSpec) -> Result<u64, SceneError> {
    let shape = p.shape;
    let w = c.required(shape, "width", p.width)?;
    let h = c.required(shape, "height", p.height)?;
    let s = c.required(shape, "spacing", p.spacing)?;
    c.positive("particles.width", w)?;
    c.positive("particles.height", h)?;
    c.positive("particles.spacing", s)?;
    let count = planned(c, p)?;
    if shape == Shape::PlateWithHole {
        let r = c.required(shape, "hole_radius", p.hole_radius)?;
        c.positive("particles.hole_radius", r)?;
        let half = w.min(h) / 2.0;
        if r >= half {
            return Err(c.err(
                "particles.hole_radius",
                format!("must be < min(width, height)/2 = {}, got {}", Num(half), Num(r)),
            ));
        }
        if r + s > half * (1.0 + 1e-9) {
            return Err(c.err(
                "particles.hole_radius",
                format!(
                    "leaves a ligament of {} between hole and edge, less than one spacing ({}); use hole_radius <= {}",
                    Num(half - r),
                    Num(s),
                    Num(half - s)
                ),
            ));
        }
        if r < s {
            return Err(c.err(
                "particles.hole_radius",
                format!(
                    "must be >= spacing ({}) so the hole's ring has at least 4 particles, got {}",
                    Num(s),
                    Num(r)
                ),
            ));
        }
    }
    Ok(count)
}

/// annulus: positive radii, `spacing <= inner_radius < outer_radius`, whole rings.
fn check_annulus(c: &Check, p: &ParticleSpec) -> Result<u64, SceneError> {
    let shape = p.shape;
    let ri = c.required(shape, "inner_radius", p.inner_radius)?;
    let ro = c.required(shape, "outer_radius", p.outer_radius)?;
    let s = c.required(shape, "spacing", p.spacing)?;
    c.positive("particles.inner_radius", ri)?;
    c.positive("particles.outer_radius", ro)?;
    c.positive("particles.spacing", s)?;
    if ri >= ro {
        return Err(c.err(
            "particles.inner_radius",
            format!("must be < outer_radius ({}), got {}", Num(ro), Num(ri)),
        ));
    }
    if ri < s {
        return Err(c.err(
            "particles.inner_radius",
            format!(
                "must be >= spacing ({}) so the inner ring has at least 4 particles, got {}",
                Num(s),
                Num(ri)
            ),
        ));
    }
    planned(c, p)
}

/// triangle: finite, non-collinear vertices; a positive spacing if given.
fn check_triangle(c: &Check, p: &ParticleSpec) -> Result<u64, SceneError> {
    let v = p.vertices.unwrap_or(DEFAULT_TRIANGLE);
    for (i, q) in v.iter().enumerate() {
        c.point(&format!("particles.vertices[{i}]"), *q)?;
    }
    let area = cross(v[0], v[1], v[2]) / 2.0;
    let scale = (0..3)
        .map(|i| particles::dist(v[i], v[(i + 1) % 3]))
        .fold(0.0, f64::max);
    if area.abs() / scale <= 1e-12 * scale {
        return Err(c.err("particles.vertices", "are collinear (zero area)"));
    }
    if let Some(s) = p.spacing {
        c.positive("particles.spacing", s)?;
    }
    planned(c, p)
}

/// file: a non-empty path that (with `base_dir`) names an existing file.
fn check_file(c: &Check, p: &ParticleSpec, base_dir: Option<&Path>) -> Result<u64, SceneError> {
    let file = p
        .file
        .as_deref()
        .ok_or_else(|| c.err("particles.file", "missing (required for shape = \"file\")"))?;
    if file.trim().is_empty() {
        return Err(c.err("particles.file", "must not be empty"));
    }
    if let Some(base_dir) = base_dir {
        let full: PathBuf = base_dir.join(file);
        particles::regular_file(&full).map_err(|m| c.err("particles.file", format!("{m}: {}", full.display())))?;
    }
    if let Some(a) = p.expected_area {
        c.positive("particles.expected_area", a)?;
    }
    planned(c, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_helpers() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert_eq!(signed_area(&sq), 1.0);
        assert_eq!(self_intersection(&sq), None);
        let bow = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]];
        assert!(self_intersection(&bow).is_some());
    }

    /// `tool.contact_pieces` needs `tool.keep_apart`; `tool.release_material`
    /// a dynamic solve; a value that is not a boolean is refused by name.
    #[test]
    fn tool_contact_pieces_and_release_material() {
        let base =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/contact_scenes/press.toml")).unwrap();
        let parse = |tool: &str, extra: &str| {
            let text: String = base
                .lines()
                .map(|l| {
                    if l.starts_with("[tool]") {
                        format!("{l}\n{tool}\n")
                    } else {
                        format!("{l}\n")
                    }
                })
                .collect();
            Scene::from_str(&format!("{text}\n{extra}"), "s.toml", std::path::Path::new("."))
        };
        let t = parse("keep_apart = true\ncontact_pieces = true", "")
            .unwrap_or_else(|e| panic!("{e}"))
            .tool
            .unwrap();
        assert!(t.contact_pieces && t.keep_apart && !t.release_material);
        let e = parse("contact_pieces = true", "").unwrap_err().to_string();
        assert!(e.contains("tool.contact_pieces") && e.contains("keep_apart"), "{e}");
        let e = parse("contact_pieces = 1", "").unwrap_err().to_string();
        assert!(e.contains("contact_pieces"), "{e}");
        let e = parse("release_material = true", "").unwrap_err().to_string();
        assert!(e.contains("tool.release_material") && e.contains("bossak"), "{e}");
        let e = parse("release_material = \"yes\"", "").unwrap_err().to_string();
        assert!(e.contains("release_material"), "{e}");
        let plain = parse("", "").unwrap().tool.unwrap();
        assert!(!plain.contact_pieces && !plain.release_material && !plain.self_contact);
        let t = parse("keep_apart = true\ncontact_pieces = true\nself_contact = true", "")
            .unwrap_or_else(|e| panic!("{e}"))
            .tool
            .unwrap();
        assert!(t.self_contact);
        let e = parse("keep_apart = true\nself_contact = true", "")
            .unwrap_err()
            .to_string();
        assert!(e.contains("tool.self_contact") && e.contains("contact_pieces"), "{e}");
        let e = parse("keep_apart = true\ncontact_pieces = true\nself_contact = 2", "")
            .unwrap_err()
            .to_string();
        assert!(e.contains("self_contact"), "{e}");
    }

    /// `tool.cutting_corners`: convex vertices of the polygon, each once,
    /// with `tool.cut`; every other list is refused by name and index.
    #[test]
    fn tool_cutting_corners() {
        let base =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/contact_scenes/press.toml")).unwrap();
        // A notched tool: vertex 2 turns right (reflex).
        let notched = "polygon = [[-5.0, 10.0], [15.0, 10.0], [5.0, 12.0], [15.0, 15.0], [-5.0, 15.0]]";
        let parse = |keys: &str| {
            let text: String = base
                .lines()
                .map(|l| {
                    if l.starts_with("polygon") {
                        format!("{notched}\n{keys}\n")
                    } else {
                        format!("{l}\n")
                    }
                })
                .collect();
            Scene::from_str(&text, "s.toml", std::path::Path::new("."))
        };
        let t = parse("cut = true\ncutting_corners = [0, 1]")
            .unwrap_or_else(|e| panic!("{e}"))
            .tool
            .unwrap();
        assert_eq!(t.cutting_corners, vec![0, 1]);
        assert!(parse("").unwrap().tool.unwrap().cutting_corners.is_empty());
        for (keys, want) in [
            ("cutting_corners = [0]", "needs tool.cut"),
            (
                "cut = true\ncutting_corners = [5]",
                "tool.cutting_corners[0]: vertex 5 is not in tool.polygon",
            ),
            (
                "cut = true\ncutting_corners = [0, 2]",
                "tool.cutting_corners[1]: vertex 2 of tool.polygon is not a convex",
            ),
            (
                "cut = true\ncutting_corners = [1, 1]",
                "tool.cutting_corners[1]: vertex 1 is listed twice",
            ),
            ("cut = true\ncutting_corners = [-1]", "cutting_corners"),
        ] {
            let e = parse(keys).unwrap_err().to_string();
            assert!(e.contains(want), "{keys}: {e}");
        }
    }

    /// `solver.f_mean`: `linear` by default and then not stored (the scene
    /// text and its hash stay as before the key), `polar` stored; another
    /// value is refused by name with the two choices.
    #[test]
    fn solver_f_mean() {
        let base =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/contact_scenes/press.toml")).unwrap();
        let with = |v: &str| {
            Scene::from_str(
                &format!("{base}\n[solver]\nf_mean = {v}\n"),
                "s.toml",
                std::path::Path::new("."),
            )
        };
        let plain = Scene::from_str(&base, "s.toml", std::path::Path::new(".")).unwrap();
        assert_eq!(plain.solver.f_mean, crate::scene::FMean::Linear);
        assert!(!plain.to_toml().contains("f_mean"));
        let lin = with("\"linear\"").unwrap();
        assert_eq!(lin.to_toml(), plain.to_toml());
        let polar = with("\"polar\"").unwrap();
        assert_eq!(polar.solver.f_mean, crate::scene::FMean::Polar);
        assert!(polar.to_toml().contains("f_mean = \"polar\""), "{}", polar.to_toml());
        let e = with("\"log\"").unwrap_err().to_string();
        assert!(
            e.contains("f_mean") && e.contains("linear") && e.contains("polar"),
            "{e}"
        );
    }

    /// `[[tool.keyframe]]` and `tool.friction`: the accepted form, and one
    /// error per rule naming its key.
    #[test]
    fn tool_keyframes_and_friction() {
        let base =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/contact_scenes/press.toml")).unwrap();
        // press.toml's [tool] has translate; keyframes replace it.
        let strip = |t: &str| {
            t.lines()
                .filter(|l| !l.starts_with("translate") && !l.starts_with("rotate_deg"))
                .collect::<Vec<_>>()
                .join("\n")
        };
        let parse = |extra: &str, keep: bool| {
            let text = if keep { base.clone() } else { strip(&base) };
            Scene::from_str(&format!("{text}\n{extra}"), "s.toml", std::path::Path::new("."))
        };
        let ok = "friction = 0.2\n[[tool.keyframe]]\nt = 0.5\ntranslate = [0.0, -0.1]\n[[tool.keyframe]]\nt = 1.0\ntranslate = [0.5, -0.1]\nrotate_deg = 3.0\n";
        // friction belongs to [tool]: put it before the keyframe tables.
        let sc = parse(ok, false).unwrap_or_else(|e| panic!("{e}"));
        let t = sc.tool.unwrap();
        assert_eq!(t.friction, Some(0.2));
        assert_eq!(t.keyframes.len(), 2);
        assert_eq!(t.keyframes[1].rotate_deg, 3.0);
        let err = |extra: &str, keep: bool| parse(extra, keep).unwrap_err().to_string();
        let e = err("[[tool.keyframe]]\nt = 0.5\n", true);
        assert!(e.contains("tool.translate") && e.contains("keyframe"), "{e}");
        let e = err("[[tool.keyframe]]\nt = 0.0\n", false);
        assert!(e.contains("tool.keyframe[0].t") && e.contains("(0, 1]"), "{e}");
        let e = err("[[tool.keyframe]]\nt = 1.5\n", false);
        assert!(e.contains("tool.keyframe[0].t"), "{e}");
        let e = err("[[tool.keyframe]]\nt = 0.5\n[[tool.keyframe]]\nt = 0.5\n", false);
        assert!(
            e.contains("tool.keyframe[1].t") && e.contains("larger than the previous"),
            "{e}"
        );
        let e = err("[[tool.keyframe]]\nt = 0.5\nrotate = 1.0\n", false);
        assert!(e.contains("rotate"), "{e}");
        let e = err("friction = -0.1\n", false);
        assert!(e.contains("tool.friction") && e.contains(">= 0"), "{e}");
    }
}
