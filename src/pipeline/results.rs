//! The results table of a run: one row per state, computed from that
//! state's own datasets and its stored scene only ([`row`]), so a run folder,
//! the project outputs of a stage pipeline and an archive of the same run give
//! the same table by construction. `pfem results` prints it (JSON, CSV or an
//! aligned table), and every line of `summary.jsonl` holds its step's row
//! (key `results`).
//!
//! **The columns** ([`columns`]), in this order:
//!
//! | column | unit | value |
//! |---|---|---|
//! | `step` | - | `/@step` |
//! | `load_factor` | - | `t = step / steps.count`: the fraction of every prescribed motion (displace, affine, tool) applied at the step's end ([`crate::scene::sets`]) |
//! | `time` | s | `step * dt` of a dynamic scene (`solver.dynamics = "bossak"`, docs/method.md §13); null when quasi-static |
//! | `P.ux`, `P.uy` | mm | the displacement `[[bc]]` entry `k` prescribes at `t` ([`entry_displacement`]; null for a component the entry leaves free) |
//! | `P.rx`, `P.ry` | N/mm | `/solution/bc_reaction[k]`: the reaction summed over the entry's set |
//! | `energy` | N mm/mm | stored energy of the body at the step's end ([`stored_energy`]; for J2 the elastic energy, [`stored_elastic_energy_j2`]) |
//! | `tool.fx`, `tool.fy` | N/mm | force of the body on the tool, `-sum_i /contact/force[i]` (null without a `[tool]`) |
//! | `max_penetration` | mm | `max_i /contact/gap[i]` (null without a `[tool]`) |
//! | `lost`, `gained` | - | rows of `/boundary/lost`, `/boundary/gained`: segments lost / gained at the step's detection |
//! | `pieces` | - | distinct values of `/mesh/piece` |
//! | `free` | - | rows of `/mesh/free`: particles in no triangle |
//! | `newton_iterations` | - | rows of `/solution/newton` with iteration >= 1: the Newton iterations of every sub-increment, failed attempts included, without the predictor rows (iteration 0) |
//! | `max_eps_p` | - | J2 scenes only (`material.model = "j2"`; the column is absent otherwise): `max_e /gauss/eps_p[e]`, the largest equivalent plastic strain at a Gauss point (0 at step 0) |
//!
//! with one group of four `P.*` columns per `[[bc]]` entry `k` in scene
//! order, `P` its `name` or `bc<k>` (0-based). A value that does not exist is
//! null (as is a non-finite one).
//!
//! **Step 0** (the output of `init`): `load_factor` 0 and every prescribed
//! component 0 (each kind of entry prescribes 0 at `t = 0`). The init state
//! has `F = I` at every particle and `x = X0`, so the stored energy is 0 and,
//! without a body force, the body is in equilibrium with zero reactions:
//! `energy` and `P.rx`, `P.ry` are 0 when the state shows exactly that (every
//! `F` the identity, `x = X0`; a zero `loads.body_force` for the reactions),
//! null otherwise. The tool columns, `lost`, `gained`, `pieces`, `free` and
//! `newton_iterations` are null at step 0 (no contact, boundary, mesh or
//! solve has been computed). A state of `detect` or `mesh` has no solution
//! and is refused: give the output of `solve` or `project`.

use serde_json::Value;

use super::loaded::sets_of;
use crate::mechanics::material::NeoHooke;
use crate::scene::sets::entry_displacement;
use crate::scene::Scene;
use crate::state::layout::{boundary, contact, gauss, mesh, particles, solution, Stage};
use crate::state::State;
use crate::{Mat2, Point};

/// One cell of the table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell {
    Int(i64),
    Float(f64),
    Null,
}

impl Cell {
    fn float(v: Option<f64>) -> Cell {
        match v {
            Some(v) if v.is_finite() => Cell::Float(v),
            _ => Cell::Null,
        }
    }
    fn count(v: Option<usize>) -> Cell {
        v.map_or(Cell::Null, |v| Cell::Int(v as i64))
    }

    /// The JSON value (floats keep every digit; null for [`Cell::Null`]).
    pub fn to_json(self) -> Value {
        match self {
            Cell::Int(v) => Value::from(v),
            Cell::Float(v) => Value::from(v),
            Cell::Null => Value::Null,
        }
    }

    /// The CSV field: integers as integers, floats in Rust's shortest
    /// round-trip form (`{:?}`: `0.25`, `1.0`, `1e-10`), empty for null.
    pub fn to_csv(self) -> String {
        match self {
            Cell::Int(v) => v.to_string(),
            Cell::Float(v) => format!("{v:?}"),
            Cell::Null => String::new(),
        }
    }

    /// The cell of the human table: 6 significant digits (exponent form below
    /// 1e-4 and from 1e6 on), `-` for null.
    pub fn to_human(self) -> String {
        match self {
            Cell::Int(v) => v.to_string(),
            Cell::Float(v) => {
                let r = format!("{v:.5e}").parse::<f64>().unwrap_or(v);
                if r == 0.0 || (1e-4..1e6).contains(&r.abs()) {
                    r.to_string()
                } else {
                    format!("{r:e}")
                }
            }
            Cell::Null => "-".into(),
        }
    }
}

/// The prescribed displacement and the reaction of one `[[bc]]` entry.
#[derive(Clone, Debug, PartialEq)]
pub struct BcRow {
    /// The entry's column prefix: its `name` or `bc<k>`.
    pub label: String,
    /// Whether the entry has a `name` in the scene.
    pub named: bool,
    /// Whether the entry prescribes motion (`displace`, `affine`), not `fix`.
    pub moving: bool,
    pub u: [Option<f64>; 2],
    pub r: [Option<f64>; 2],
}

/// One row of the results table (see the module docs for each value).
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub step: i64,
    pub load_factor: f64,
    pub time: Option<f64>,
    pub bc: Vec<BcRow>,
    pub energy: Option<f64>,
    pub tool_force: Option<Point>,
    pub max_penetration: Option<f64>,
    pub lost: Option<usize>,
    pub gained: Option<usize>,
    pub pieces: Option<usize>,
    pub free: Option<usize>,
    pub newton_iterations: Option<usize>,
    /// J2 only (`None` for neo-Hooke: no column): the largest `/gauss/eps_p`.
    pub max_eps_p: Option<Option<f64>>,
}

/// The column names of a scene's table, in order (see the module docs).
pub fn columns(scene: &Scene) -> Vec<String> {
    let mut c: Vec<String> = ["step", "load_factor", "time"].map(String::from).to_vec();
    for (k, bc) in scene.bc.iter().enumerate() {
        let p = bc.label(k);
        c.extend(["ux", "uy", "rx", "ry"].map(|s| format!("{p}.{s}")));
    }
    c.extend(
        [
            "energy",
            "tool.fx",
            "tool.fy",
            "max_penetration",
            "lost",
            "gained",
            "pieces",
            "free",
            "newton_iterations",
        ]
        .map(String::from),
    );
    if scene.material.model == crate::scene::MaterialModel::J2 {
        c.push("max_eps_p".into());
    }
    c
}

impl Row {
    /// The cells in the order of [`columns`].
    pub fn cells(&self) -> Vec<Cell> {
        let mut c = vec![
            Cell::Int(self.step),
            Cell::float(Some(self.load_factor)),
            Cell::float(self.time),
        ];
        for b in &self.bc {
            c.extend([b.u[0], b.u[1], b.r[0], b.r[1]].map(Cell::float));
        }
        c.push(Cell::float(self.energy));
        c.push(Cell::float(self.tool_force.map(|f| f[0])));
        c.push(Cell::float(self.tool_force.map(|f| f[1])));
        c.push(Cell::float(self.max_penetration));
        c.extend([self.lost, self.gained, self.pieces, self.free, self.newton_iterations].map(Cell::count));
        if let Some(m) = self.max_eps_p {
            c.push(Cell::float(m));
        }
        c
    }

    /// The row as a JSON object `{column: value}` (serde_json's map: keys
    /// sorted, as every line of `summary.jsonl`); [`json_array`] keeps the
    /// column order.
    pub fn to_json(&self, columns: &[String]) -> Value {
        Value::Object(
            columns
                .iter()
                .cloned()
                .zip(self.cells().into_iter().map(Cell::to_json))
                .collect(),
        )
    }

    /// The reaction the progress line of `pfem run` shows: of the first entry
    /// with a `name`; without names, of the first entry that prescribes
    /// motion (`displace` or `affine`: the load), else of the first entry.
    /// `None` for a scene without `[[bc]]` or a row without reactions.
    pub fn main_reaction(&self) -> Option<(&str, Point)> {
        let b = self
            .bc
            .iter()
            .find(|b| b.named)
            .or_else(|| self.bc.iter().find(|b| b.moving))
            .or(self.bc.first())?;
        Some((&b.label, [b.r[0]?, b.r[1]?]))
    }
}

/// Stored energy of the body at the step's end (N mm per mm of thickness):
///
/// `E = sum_e A_X,e W(F_e)`, `A_X,e = A_xi,e / det F_old,e`,
///
/// `W` the neo-Hooke energy density per unit reference area
/// ([`NeoHooke::energy`], docs/method.md §4, eqs. 9–10), `F_e` = `/gauss/F`
/// of triangle `e`, `A_xi,e` its area at the step's START positions
/// `/solution/xi` and `F_old,e` = `/gauss/F_old`. `A_X,e` is the triangle's
/// area in the reference configuration as the solver weights it (the area
/// its material had at `X0` under `F_old`; `A_xi / det F_old` = `a / det F`
/// with `a` its area at the end). So `E` is `/solution@energy` up to
/// round-off; for a homogeneous deformation it is `A(X0) W(F)`
/// (the tests check both). `Err` names the triangle whose `F` is not admissible.
pub fn stored_energy(
    material: NeoHooke,
    xi: &[Point],
    tris: &[[u32; 3]],
    f: &[Mat2],
    f_old: &[Mat2],
) -> Result<f64, String> {
    if f.len() != tris.len() || f_old.len() != tris.len() {
        return Err(format!(
            "/gauss/F has {} rows and /gauss/F_old {}, but /mesh/triangles has {}",
            f.len(),
            f_old.len(),
            tris.len()
        ));
    }
    sum_over_reference_areas(xi, tris, f_old, |k| {
        material
            .energy(&f[k])
            .map_err(|err| format!("/gauss/F: triangle {k}: {err}"))
    })
}

/// `sum_e A_X,e w(e)` with `A_X,e = A_xi,e / det F_old,e` (the reference
/// area of triangle `e` from its step-start area), summed in triangle order;
/// the first `Err` of `w` ends it.
fn sum_over_reference_areas(
    xi: &[Point],
    tris: &[[u32; 3]],
    f_old: &[Mat2],
    mut w: impl FnMut(usize) -> Result<f64, String>,
) -> Result<f64, String> {
    let mut e = 0.0;
    for (k, t) in tris.iter().enumerate() {
        let [a, b, c] = t.map(|v| xi[v as usize]);
        let area_xi = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]));
        let wk = w(k)?;
        e += area_xi / f_old[k].determinant() * wk;
    }
    Ok(e)
}

/// Stored elastic energy of a J2 body at the step's end (N mm per mm):
///
/// `E = sum_e A_X,e W_e(b_e,e)`, `A_X,e = A_xi,e / det F_old,e` as in
/// [`stored_energy`], with the elastic energy of docs/method.md §12.1 in the
/// logarithm `L = log b_e` (`/gauss/be`, rows `xx, xy, yy, zz`):
/// `W_e = mu sum_A eps_A^2 + lambda/4 (J_e^2 - 1) - lambda/2 ln J_e`,
/// `eps_A = l_A / 2` the principal log stretches, so
/// `sum_A eps_A^2 = (L_xx^2 + 2 L_xy^2 + L_yy^2 + L_zz^2)/4` and
/// `ln J_e = tr L / 2`. Plastic flow is isochoric, so the reference area of
/// the material is the one of the neo-Hooke case. This is what the solver
/// reports as `/solution@energy` for J2 (the dissipated work is not in it).
pub fn stored_elastic_energy_j2(
    mu: f64,
    lambda: f64,
    xi: &[Point],
    tris: &[[u32; 3]],
    be: &[[f64; 4]],
    f_old: &[Mat2],
) -> Result<f64, String> {
    if be.len() != tris.len() || f_old.len() != tris.len() {
        return Err(format!(
            "/gauss/be has {} rows and /gauss/F_old {}, but /mesh/triangles has {}",
            be.len(),
            f_old.len(),
            tris.len()
        ));
    }
    sum_over_reference_areas(xi, tris, f_old, |k| {
        let l = crate::mechanics::projection::sym_log(&be[k]);
        if !l.iter().all(|v| v.is_finite()) {
            return Err(format!("/gauss/be: triangle {k}: not symmetric positive definite"));
        }
        let sq = 0.25 * (l[0] * l[0] + 2.0 * l[1] * l[1] + l[2] * l[2] + l[3] * l[3]);
        let ln_j = 0.5 * (l[0] + l[2] + l[3]);
        Ok(mu * sq + 0.25 * lambda * (2.0 * ln_j).exp_m1() - 0.5 * lambda * ln_j)
    })
}

/// Whether every tensor is exactly the identity.
fn all_identity(f: &[Mat2]) -> bool {
    f.iter().all(|m| *m == Mat2::identity())
}

/// The row of one state (a step file, a stage output of `solve` or
/// `project`, or step 0's init state) with its parsed stored scene. `Err`
/// names the dataset that is missing or inconsistent (the caller adds the file).
pub fn row(st: &State, scene: &Scene) -> Result<Row, String> {
    let stage = st.attr_str("/", "stage").and_then(Stage::parse);
    let step = st.attr_i64("/", "step").ok_or("root attribute 'step' missing")?;
    let solved = match stage {
        Some(Stage::Init) => false,
        Some(Stage::Solve | Stage::Project) => true,
        Some(s) => {
            return Err(format!(
                "the output of '{s}' (step {step}) has no solution yet: give the output of solve or project (or a run folder)"
            ))
        }
        None => return Err("root attribute 'stage' is not a stage name".into()),
    };
    let count = scene.steps.count;
    if step < 0 || step as u64 > count as u64 {
        return Err(format!("step {step} is outside 0..={count} (steps.count)"));
    }
    let t = step as f64 / count as f64;
    let x0 = st.field(particles::X0, 0)?;
    let n = x0.len();
    let sets = sets_of(st, scene, n).map_err(|e| e.to_string())?;
    let material = NeoHooke {
        mu: scene.material.mu,
        lambda: scene.material.lambda,
    };
    let nb = scene.bc.len();
    let j2 = scene.material.model == crate::scene::MaterialModel::J2;
    let (reactions, energy) = if solved {
        let r = st.field(solution::BC_REACTION, 0)?;
        if r.len() != 2 * nb {
            return Err(format!(
                "{}: {} values, expected 2 per [[bc]] entry ({nb} entries)",
                solution::BC_REACTION.path,
                r.len()
            ));
        }
        let xi = st.field(solution::XI, 0)?;
        if xi.len() != n {
            return Err(format!("{}: {} rows, expected {n}", solution::XI.path, xi.len()));
        }
        let tris = st.field(mesh::TRIANGLES, n)?;
        let f = st.field(gauss::F, 0)?;
        let f_old = st.field(gauss::F_OLD, 0)?;
        let e = if j2 {
            let be = st.field(gauss::BE, 0)?;
            stored_elastic_energy_j2(scene.material.mu, scene.material.lambda, &xi, &tris, &be, &f_old)?
        } else {
            stored_energy(material, &xi, &tris, &f, &f_old)?
        };
        (r.chunks(2).map(|c| [Some(c[0]), Some(c[1])]).collect(), Some(e))
    } else {
        let rest = all_identity(&st.field(particles::F, 0)?) && st.field(particles::X, 0)? == x0;
        let r = (rest && scene.loads.body_force == [0.0, 0.0]).then_some(0.0);
        (vec![[r, r]; nb], rest.then_some(0.0))
    };
    let bc = scene
        .bc
        .iter()
        .enumerate()
        .zip(reactions)
        .map(|((k, b), r)| BcRow {
            label: b.label(k),
            named: b.name.is_some(),
            moving: b.fix.is_none(),
            u: entry_displacement(b, &sets.per_bc[k], &x0, t),
            r,
        })
        .collect();
    let (tool_force, max_penetration) = match (&scene.tool, solved) {
        (Some(_), true) => {
            let f = st.field(contact::FORCE, 0)?;
            let gap = st.field(contact::GAP, 0)?;
            let mut sum = [0.0, 0.0];
            for p in &f {
                sum[0] -= p[0];
                sum[1] -= p[1];
            }
            (Some(sum), Some(gap.iter().copied().fold(0.0, f64::max)))
        }
        _ => (None, None),
    };
    let (lost, gained, pieces, free, newton_iterations) = if solved {
        let rows = |p: &str| st.rows(p).ok_or_else(|| format!("{p}: missing"));
        let mut piece = st.field(mesh::PIECE, 0)?;
        piece.sort_unstable();
        piece.dedup();
        let newton = st.field(solution::NEWTON, 0)?;
        if newton.len() % 5 != 0 {
            return Err(format!(
                "{}: {} values, expected rows of 5",
                solution::NEWTON.path,
                newton.len()
            ));
        }
        (
            Some(rows(boundary::LOST.path)?),
            Some(rows(boundary::GAINED.path)?),
            Some(piece.len()),
            Some(rows(mesh::FREE.path)?),
            Some(newton.chunks(5).filter(|r| r[1] >= 1.0).count()),
        )
    } else {
        (None, None, None, None, None)
    };
    Ok(Row {
        step,
        load_factor: t,
        // A dynamic scene: time = step * dt (= load factor * duration),
        // docs/method.md §13; quasi-static: no time.
        time: match (scene.solver.dynamics, scene.steps.time_step()) {
            (crate::scene::DynamicsMode::Bossak, Some(dt)) => Some(step as f64 * dt),
            _ => None,
        },
        bc,
        energy,
        tool_force,
        max_penetration,
        lost,
        gained,
        pieces,
        free,
        newton_iterations,
        max_eps_p: match (j2, solved) {
            (false, _) => None,
            (true, false) => Some(Some(0.0)),
            (true, true) => {
                let e = st.field(gauss::EPS_P, 0)?;
                Some(e.iter().copied().reduce(f64::max))
            }
        },
    })
}

/// The table as a JSON array of objects, one per row, keys in column order
/// (written by hand: serde_json's map would sort them).
pub fn json_array(columns: &[String], rows: &[Row]) -> String {
    let mut out = String::from("[");
    for (i, r) in rows.iter().enumerate() {
        out.push_str(if i == 0 { "\n  {" } else { ",\n  {" });
        for (j, (c, v)) in columns.iter().zip(r.cells()).enumerate() {
            if j > 0 {
                out.push_str(", ");
            }
            out.push_str(&Value::from(c.as_str()).to_string());
            out.push_str(": ");
            out.push_str(&v.to_json().to_string());
        }
        out.push('}');
    }
    out.push_str(if rows.is_empty() { "]\n" } else { "\n]\n" });
    out
}

/// The table as CSV: a header line and one line per row ([`Cell::to_csv`]).
/// Column names hold no comma or quote (a bc name is a simple identifier).
pub fn csv(columns: &[String], rows: &[Row]) -> String {
    let mut out = columns.join(",");
    out.push('\n');
    for r in rows {
        let cells: Vec<String> = r.cells().into_iter().map(Cell::to_csv).collect();
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out
}

/// The table for a terminal: right-aligned columns ([`Cell::to_human`]).
pub fn human(columns: &[String], rows: &[Row]) -> String {
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| r.cells().into_iter().map(Cell::to_human).collect())
        .collect();
    let width: Vec<usize> = columns
        .iter()
        .enumerate()
        .map(|(j, c)| cells.iter().map(|r| r[j].len()).chain([c.len()]).max().unwrap_or(0))
        .collect();
    let line = |v: &[String]| -> String {
        let parts: Vec<String> = v.iter().zip(&width).map(|(s, w)| format!("{s:>w$}")).collect();
        parts.join("  ") + "\n"
    };
    let mut out = line(columns);
    for r in &cells {
        out.push_str(&line(r));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::loaded::scene_of;
    use crate::pipeline::run::{run, RunOptions};
    use crate::pipeline::run_dir::read_steps;
    use crate::testing::{with_h5, SMALL_SCENE};

    /// The states of `pfem run` of `scene` (with `sets`) in a temporary folder.
    fn run_of(scene: &str, sets: &[&str]) -> Vec<(u32, State)> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.toml");
        std::fs::write(&path, scene).unwrap();
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let opts = RunOptions {
            quiet: true,
            ..Default::default()
        };
        with_h5(|| {
            run(&path, &sets, &dir.path().join("run"), &opts).unwrap();
            read_steps(&dir.path().join("run")).unwrap()
        })
    }

    fn rows_of(steps: &[(u32, State)]) -> Vec<(Row, &State)> {
        steps
            .iter()
            .map(|(_, st)| (row(st, &scene_of(st).unwrap()).unwrap(), st))
            .collect()
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-300)
    }

    /// An affine map on every particle: the deformation is homogeneous,
    /// `F = I + t (A - I)` in every triangle, so the stored energy is
    /// `A(X0) W(F)` with `A(X0)` = width x height, and the affine entry's
    /// displacement is that of the lattice's centroid `(1, 0.5)`.
    #[test]
    fn homogeneous_deformation_has_the_closed_form_energy_and_displacement() {
        let scene = "[particles]\nshape = \"rectangle\"\nwidth = 2.0\nheight = 1.0\nspacing = 0.25\n\
                     [steps]\ncount = 3\n[[bc]]\nname = \"body\"\non = \"all\"\naffine = [[1.3, 0.2], [-0.1, 0.8]]\nabout = [0.5, 0.25]\n";
        let steps = run_of(scene, &[]);
        assert_eq!(steps.len(), 4);
        let mat = NeoHooke {
            mu: 925.0,
            lambda: 2160.0,
        };
        let a = Mat2::new(1.3, 0.2, -0.1, 0.8);
        for (r, st) in rows_of(&steps) {
            let t = r.step as f64 / 3.0;
            assert_eq!(r.load_factor, t);
            let f = Mat2::identity() + (a - Mat2::identity()) * t;
            let want = 2.0 * mat.energy(&f).unwrap();
            let e = r.energy.unwrap();
            assert!(close(e, want, 1e-12), "step {}: {e} vs {want}", r.step);
            if r.step > 0 {
                let stored = st.attr_f64(solution::GROUP, "energy").unwrap();
                assert!(close(e, stored, 1e-12), "{e} vs /solution@energy {stored}");
            }
            let d = [1.0 - 0.5, 0.5 - 0.25];
            let u = [t * (0.3 * d[0] + 0.2 * d[1]), t * (-0.1 * d[0] - 0.2 * d[1])];
            for c in 0..2 {
                assert!(
                    (r.bc[0].u[c].unwrap() - u[c]).abs() <= 1e-15,
                    "{:?} vs {u:?}",
                    r.bc[0].u
                );
            }
            assert_eq!(r.bc[0].label, "body");
        }
    }

    /// The small scene (bottom fixed, top pulled up by 0.8): the top's
    /// displacement is 0.8 t bit for bit, the reactions are the stored ones
    /// and balance (no body force, no tool: bottom + top = 0), the energy is
    /// the solver's, and step 0 is the unloaded body.
    #[test]
    fn rows_of_the_small_run() {
        let steps = run_of(SMALL_SCENE, &[]);
        let scene = scene_of(&steps[0].1).unwrap();
        let cols = columns(&scene);
        assert_eq!(
            cols[..11],
            [
                "step",
                "load_factor",
                "time",
                "bc0.ux",
                "bc0.uy",
                "bc0.rx",
                "bc0.ry",
                "bc1.ux",
                "bc1.uy",
                "bc1.rx",
                "bc1.ry"
            ]
        );
        for (r, st) in rows_of(&steps) {
            assert_eq!(r.cells().len(), cols.len());
            let k = r.step as f64;
            assert_eq!(r.bc[0].u, [Some(0.0), Some(0.0)]);
            assert_eq!(r.bc[1].u, [None, Some(0.8 * (k / 4.0))]);
            assert_eq!(r.time, None);
            assert_eq!((r.tool_force, r.max_penetration), (None, None));
            assert_eq!(r.main_reaction().unwrap().0, "bc1", "the entry that moves");
            if r.step == 0 {
                assert_eq!(r.energy, Some(0.0));
                assert_eq!(r.bc[1].r, [Some(0.0), Some(0.0)]);
                assert_eq!((r.lost, r.pieces, r.newton_iterations), (None, None, None));
                continue;
            }
            let stored = st.f64s(solution::BC_REACTION.path).unwrap();
            assert_eq!(r.bc[1].r, [Some(stored[2]), Some(stored[3])]);
            let (b, t) = (r.bc[0].r[1].unwrap(), r.bc[1].r[1].unwrap());
            assert!(t > 0.0 && (b + t).abs() <= 1e-8 * t, "equilibrium: {b} + {t}");
            let e = r.energy.unwrap();
            assert!(e > 0.0 && close(e, st.attr_f64(solution::GROUP, "energy").unwrap(), 1e-12));
            let newton = st.f64s(solution::NEWTON.path).unwrap();
            let predictors = newton.chunks(5).filter(|r| r[1] == 0.0).count();
            // A step started from the carried increments (docs/method.md §4.6)
            // logs no tangent-predictor row; the others log one per sub-increment.
            let predicted = st.attr_str(solution::GROUP, solution::PREDICTOR) == Some("predicted");
            assert!(predicted || predictors >= 1, "step {}: no predictor row", r.step);
            assert_eq!(r.newton_iterations.unwrap() + predictors, newton.len() / 5);
            assert_eq!(
                (r.lost, r.gained, r.pieces, r.free),
                (Some(0), Some(0), Some(1), Some(0))
            );
        }
    }

    /// With a body force the init state is not in equilibrium: its reactions
    /// are unknown (null), its energy still 0; a detect output is refused.
    #[test]
    fn step_0_with_a_body_force_and_a_detect_output() {
        let steps = run_of(SMALL_SCENE, &["loads.body_force=[0.0, -1.0]", "steps.count=1"]);
        let st0 = &steps[0].1;
        let scene = scene_of(st0).unwrap();
        let r = row(st0, &scene).unwrap();
        assert_eq!(
            (r.energy, r.bc[0].r, r.bc[0].u),
            (Some(0.0), [None, None], [Some(0.0), Some(0.0)])
        );
        let mut d = steps[1].1.clone();
        d.set_attr("/", "stage", crate::state::Attr::Str("detect".into()));
        let e = row(&d, &scene).unwrap_err();
        assert!(e.contains("the output of 'detect' (step 1) has no solution yet"), "{e}");
    }

    #[test]
    fn csv_json_and_human_forms() {
        let steps = run_of(SMALL_SCENE, &["steps.count=2"]);
        let scene = scene_of(&steps[0].1).unwrap();
        let cols = columns(&scene);
        let rows: Vec<Row> = rows_of(&steps).into_iter().map(|(r, _)| r).collect();
        let csv = csv(&cols, &rows);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 4);
        assert_eq!(lines[0], cols.join(","));
        assert!(
            lines[1].starts_with("0,0.0,,0.0,0.0,0.0,0.0,,0.0,0.0,0.0,0.0,,,,"),
            "{}",
            lines[1]
        );
        // Every float field reads back as the same number.
        for (line, r) in lines[1..].iter().zip(&rows) {
            for (field, cell) in line.split(',').zip(r.cells()) {
                match cell {
                    Cell::Float(v) => assert_eq!(field.parse::<f64>().unwrap().to_bits(), v.to_bits()),
                    Cell::Int(v) => assert_eq!(field, v.to_string()),
                    Cell::Null => assert_eq!(field, ""),
                }
            }
        }
        let json: Value = serde_json::from_str(&json_array(&cols, &rows)).unwrap();
        let arr = json.as_array().unwrap();
        assert_eq!(arr.len(), 3);
        for (o, r) in arr.iter().zip(&rows) {
            assert_eq!(*o, r.to_json(&cols));
        }
        let text = json_array(&cols, &rows);
        let first = text.lines().nth(1).unwrap();
        let mut at = 0;
        for c in &cols {
            let p = first[at..]
                .find(&format!("\"{c}\":"))
                .unwrap_or_else(|| panic!("{c} out of order"));
            at += p;
        }
        assert_eq!(json_array(&cols, &[]), "[]\n");
        let h = human(&cols, &rows);
        assert_eq!(h.lines().count(), 4);
        let widths: Vec<usize> = h.lines().map(str::len).collect();
        assert!(widths.iter().all(|&w| w == widths[0]), "aligned: {h}");
    }
}
