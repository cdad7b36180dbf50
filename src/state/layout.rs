//! The fixed names of the state file (docs/state-layout.md,
//! `schemas/pfem-state-v5.json`) as typed keys, and typed views of the groups
//! the stages read. A path literal of the layout is written here once; the
//! stages read and write through these names. The [`State`] tree stays the
//! serialisation layer (hash, diff, validate, archive, VTKHDF view): datasets
//! this file does not name still pass through it untouched.

use std::marker::PhantomData;

use super::tree::{Attr, Data, State};
use crate::{Mat2, Point};

/// A dataset of the layout whose rows are of type `T`.
pub struct Key<T> {
    pub path: &'static str,
    _rows: PhantomData<T>,
}

impl<T> Key<T> {
    pub const fn new(path: &'static str) -> Self {
        Key {
            path,
            _rows: PhantomData,
        }
    }
}

impl<T> Clone for Key<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Key<T> {}

/// Index rows of width `W` into the particles (triangles, segments).
pub struct Rows<const W: usize>;

/// Reading a key of a row type from a state; errors name the path.
pub trait Read: Sized {
    type Out;
    fn read(st: &State, path: &str, n: usize) -> Result<Self::Out, String>;
}

impl Read for Point {
    type Out = Vec<Point>;
    fn read(st: &State, path: &str, _: usize) -> Result<Vec<Point>, String> {
        st.points(path)
    }
}
impl Read for Mat2 {
    type Out = Vec<Mat2>;
    fn read(st: &State, path: &str, _: usize) -> Result<Vec<Mat2>, String> {
        st.tensors(path)
    }
}
impl Read for i64 {
    type Out = Vec<i64>;
    fn read(st: &State, path: &str, _: usize) -> Result<Vec<i64>, String> {
        st.i64s(path)
    }
}
impl Read for f64 {
    type Out = Vec<f64>;
    fn read(st: &State, path: &str, _: usize) -> Result<Vec<f64>, String> {
        st.f64s(path)
    }
}
/// Rows of 4 values (a symmetric plane-strain tensor `xx, xy, yy, zz`:
/// `/gauss/be`, `/particles/log_be`).
impl Read for [f64; 4] {
    type Out = Vec<[f64; 4]>;
    fn read(st: &State, path: &str, _: usize) -> Result<Vec<[f64; 4]>, String> {
        match st.get(path) {
            Some(Data::F64(a)) if a.ndim() == 2 && a.shape()[1] == 4 => Ok(a
                .iter()
                .copied()
                .collect::<Vec<f64>>()
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect()),
            Some(d) => Err(format!(
                "{path}: expected N x 4 f64, found {:?} {}",
                d.shape(),
                d.dtype()
            )),
            None => Err(format!("{path}: missing")),
        }
    }
}
impl<const W: usize> Read for Rows<W> {
    type Out = Vec<[u32; W]>;
    /// Rows of indices below `n` (the particle count).
    fn read(st: &State, path: &str, n: usize) -> Result<Vec<[u32; W]>, String> {
        st.index_rows::<W>(path, n)
    }
}

impl State {
    /// The dataset of `key` (index rows checked against `n` particles).
    pub fn field<T: Read>(&self, key: Key<T>, n: usize) -> Result<T::Out, String> {
        T::read(self, key.path, n)
    }
    /// Whether the state holds the dataset of `key`.
    pub fn has_key<T>(&self, key: Key<T>) -> bool {
        self.has(key.path)
    }
}

/// The five stages; a state file's root attribute `stage` names the one that wrote it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    Init,
    Detect,
    Mesh,
    Solve,
    Project,
}

impl Stage {
    pub const ALL: [Stage; 5] = [Stage::Init, Stage::Detect, Stage::Mesh, Stage::Solve, Stage::Project];

    /// The name in the state file, on the command line and in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Stage::Init => "init",
            Stage::Detect => "detect",
            Stage::Mesh => "mesh",
            Stage::Solve => "solve",
            Stage::Project => "project",
        }
    }

    pub fn parse(s: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|st| st.as_str() == s)
    }

    /// The position in the order of a load step (init 0 .. project 4).
    pub fn rank(self) -> usize {
        self as usize
    }

    /// The stage that takes this stage's output.
    pub fn next(self) -> Stage {
        match self {
            Stage::Init | Stage::Project => Stage::Detect,
            Stage::Detect => Stage::Mesh,
            Stage::Mesh => Stage::Solve,
            Stage::Solve => Stage::Project,
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `/particles`: one row per particle.
pub mod particles {
    use super::*;
    pub const GROUP: &str = "/particles";
    pub const ID: Key<i64> = Key::new("/particles/id");
    pub const X0: Key<Point> = Key::new("/particles/X0");
    pub const X: Key<Point> = Key::new("/particles/x");
    pub const F: Key<Mat2> = Key::new("/particles/F");
    /// The previous load step's displacement increment (`/solution/u` of the
    /// step file `detect` read), for the predicted start of `solve`; only
    /// with `solver.predictor = true`.
    pub const U_PREV: Key<Point> = Key::new("/particles/u_prev");
    /// The increment of the step before (the input's `/particles/u_prev`),
    /// for the quadratic predicted start.
    pub const U_PREV2: Key<Point> = Key::new("/particles/u_prev2");
    /// Velocity at the end of the last solved step (dynamic solves only,
    /// docs/method.md §13); carried across remeshing with the particles.
    pub const V: Key<Point> = Key::new("/particles/v");
    /// Acceleration at the end of the last solved step (dynamic solves only).
    pub const A: Key<Point> = Key::new("/particles/a");
    /// J2 only (docs/method.md §12.5): `log b_e` projected from the Gauss
    /// points (rows `xx, xy, yy, zz`), the source of the new triangles'
    /// `b_e` in the next step (`b_e = exp` of its interpolation).
    pub const LOG_BE: Key<[f64; 4]> = Key::new("/particles/log_be");
    /// J2 only: the equivalent plastic strain projected from the Gauss points.
    pub const EPS_P: Key<f64> = Key::new("/particles/eps_p");
    /// Attribute of [`GROUP`]: the first sub-increment (fraction of the
    /// step) of the next step, with `solver.growth > 1` only.
    pub const NEXT_FRACTION: &str = "next_sub_increment";
    /// Attribute of [`GROUP`]: `h_min` of the reference set, fixed at init.
    pub const H_MIN_REFERENCE: &str = "h_min_reference";
}

/// `/boundary`: the detected alpha shape.
pub mod boundary {
    use super::*;
    pub const GROUP: &str = "/boundary";
    pub const SEGMENTS: Key<Rows<2>> = Key::new("/boundary/segments");
    pub const KIND: Key<i64> = Key::new("/boundary/kind");
    pub const STRETCH: Key<f64> = Key::new("/boundary/stretch");
    pub const CONTINUUM_STRETCH: Key<f64> = Key::new("/boundary/continuum_stretch");
    pub const ON_BOUNDARY: &str = "/boundary/on_boundary";
    pub const LOST: Key<i64> = Key::new("/boundary/lost");
    pub const LOST_STRETCH: Key<f64> = Key::new("/boundary/lost_stretch");
    pub const GAINED: Key<i64> = Key::new("/boundary/gained");
    pub const GAINED_STRETCH: Key<f64> = Key::new("/boundary/gained_stretch");
    /// Scenes with `tool.keep_apart` only: per particle, its label in the
    /// mesh the step starts from (the previous step's pieces; a free
    /// particle a label of its own), docs/method.md §7 (pieces stay apart).
    pub const PIECE_BEFORE: Key<i64> = Key::new("/boundary/piece_before");
    /// Dynamic scenes with `tool.release_material` only, between detect and
    /// mesh (mesh removes it): per particle, the velocity of the material
    /// around it in the mesh the step starts from (docs/method.md §13 (released particles)).
    pub const V_MATERIAL: Key<Point> = Key::new("/boundary/v_material");
    /// Scenes with `tool.self_contact` only, between detect and mesh (mesh
    /// removes it): the pairs of boundary particles of one piece of the mesh
    /// the step starts from that are far apart along its boundary and within
    /// `2 r` of each other (docs/method.md §7 (self-contact)).
    pub const SELF_APART: Key<Rows<2>> = Key::new("/boundary/self_apart");
}

/// `/mesh`: the alpha-complex.
pub mod mesh {
    use super::*;
    pub const GROUP: &str = "/mesh";
    pub const TRIANGLES: Key<Rows<3>> = Key::new("/mesh/triangles");
    pub const PIECE: Key<i64> = Key::new("/mesh/piece");
    pub const AREA: Key<f64> = Key::new("/mesh/area");
    pub const FREE: Key<i64> = Key::new("/mesh/free");
    pub const DANGLING: Key<Rows<2>> = Key::new("/mesh/dangling");
    /// Scenes with a `[tool]` only: the alpha-complex triangles removed
    /// because they overlap the tool at the step's start (docs/method.md §3).
    pub const TOOL_CUT: Key<Rows<3>> = Key::new("/mesh/tool_cut");
    /// Attribute of [`GROUP`] with a `[tool]`: the rows of [`TOOL_CUT`].
    pub const N_TOOL_CUT: &str = "n_tool_cut";
    /// Scenes with `tool.keep_apart` only: the alpha-complex triangles
    /// removed because they would weld pieces of the previous mesh
    /// (docs/method.md §7 (pieces stay apart)), and the attribute of [`GROUP`] with their count.
    pub const KEPT_APART: Key<Rows<3>> = Key::new("/mesh/kept_apart");
    pub const N_KEPT_APART: &str = "n_kept_apart";
}

/// `/solution`: the load step's solve.
pub mod solution {
    use super::*;
    pub const GROUP: &str = "/solution";
    pub const XI: Key<Point> = Key::new("/solution/xi");
    pub const U: Key<Point> = Key::new("/solution/u");
    pub const REACTION: Key<Point> = Key::new("/solution/reaction");
    pub const BC_REACTION: Key<f64> = Key::new("/solution/bc_reaction");
    pub const NEWTON: Key<f64> = Key::new("/solution/newton");
    /// Attributes of [`GROUP`] of a step with a predicted start (docs/method.md §4.6):
    /// `predicted` or `fell back` (the predicted start failed; solved from the tangent predictor).
    pub const PREDICTOR: &str = "predictor";
    /// The scale `s` of the predicted start.
    pub const PREDICTOR_SCALE: &str = "predictor_scale";
    /// The ratio `r` of the quadratic predicted start (absent: linear).
    pub const PREDICTOR_PREVIOUS_RATIO: &str = "predictor_previous_ratio";
    /// `||R_f||` at the predicted start.
    pub const PREDICTED_RESIDUAL: &str = "predicted_residual";
    /// Attribute (dynamic solves only): time at the step's end, `step * dt`.
    pub const TIME: &str = "time";
    /// Attribute (dynamic solves only): kinetic energy at the step's end.
    pub const KINETIC_ENERGY: &str = "kinetic_energy";
    /// Attribute (dynamic solves only): pieces with no path to a support,
    /// moving under their inertia.
    pub const LOOSE_PIECES: &str = "loose_pieces";
}

/// `/gauss`: one row per triangle (its Gauss point).
pub mod gauss {
    use super::*;
    pub const GROUP: &str = "/gauss";
    pub const F: Key<Mat2> = Key::new("/gauss/F");
    pub const F_OLD: Key<Mat2> = Key::new("/gauss/F_old");
    pub const EIG_C: Key<f64> = Key::new("/gauss/eig_C");
    pub const EIG_VEC: Key<f64> = Key::new("/gauss/eig_vec");
    pub const STRESS: Key<Mat2> = Key::new("/gauss/stress");
    /// J2 only (docs/method.md §12.5): `b_e` at the step's end, rows `xx, xy, yy, zz`.
    pub const BE: Key<[f64; 4]> = Key::new("/gauss/be");
    /// J2 only: the equivalent plastic strain at the step's end.
    pub const EPS_P: Key<f64> = Key::new("/gauss/eps_p");
}

/// `/transfer`: the previous mesh and its Gauss-point `F`, for the carry-over.
pub mod transfer {
    use super::*;
    pub const GROUP: &str = "/transfer";
    pub const TRIANGLES: Key<Rows<3>> = Key::new("/transfer/triangles");
    pub const GAUSS_F: Key<Mat2> = Key::new("/transfer/gauss_F");
    /// J2 only: `/gauss/be` on those triangles, carried exactly like `gauss_F`.
    pub const BE: Key<[f64; 4]> = Key::new("/transfer/be");
    /// J2 only: `/gauss/eps_p` on those triangles.
    pub const EPS_P: Key<f64> = Key::new("/transfer/eps_p");
}

/// `/contact`: the rigid tool of the step.
pub mod contact {
    use super::*;
    pub const GROUP: &str = "/contact";
    pub const GAP: Key<f64> = Key::new("/contact/gap");
    pub const FORCE: Key<Point> = Key::new("/contact/force");
    pub const POLYGON: Key<Point> = Key::new("/contact/polygon");
}

/// `/sets/bcK`: the particles of the scene's `[[bc]]` entry `K` (attribute `selector`).
pub fn bc_set(k: usize) -> String {
    format!("/sets/bc{k}")
}

/// `/scene`: the resolved scene as TOML (attribute `toml`).
pub const SCENE: &str = "/scene";

/// The per-particle data every stage reads, read once and checked for equal
/// row counts.
#[derive(Clone, Debug)]
pub struct Particles {
    pub id: Vec<i64>,
    pub x0: Vec<Point>,
    pub x: Vec<Point>,
    pub f: Vec<Mat2>,
}

impl Particles {
    pub fn read(st: &State) -> Result<Particles, String> {
        let x = st.field(particles::X, 0)?;
        let x0 = st.field(particles::X0, 0)?;
        let f = st.field(particles::F, 0)?;
        let id = st.field(particles::ID, 0)?;
        Ok(Particles { id, x0, x, f })
    }
    pub fn write(&self, st: &mut State) {
        st.set_i64(particles::ID.path, &self.id);
        st.set_points(particles::X0.path, &self.x0);
        st.set_points(particles::X.path, &self.x);
        st.set_tensors(particles::F.path, &self.f);
    }
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// `/boundary` as `detect` writes it: the segments of the alpha shape with
/// their stretch, the segments lost and gained since the previous boundary
/// (as particle-id pairs) and the detection's parameters.
#[derive(Clone, Debug)]
pub struct Boundary {
    pub segments: Vec<[u32; 2]>,
    /// 1 for a singular segment (no triangle on either side), 0 otherwise.
    pub kind: Vec<i64>,
    pub stretch: Vec<f64>,
    pub continuum_stretch: Vec<f64>,
    /// Per particle: 1 when on a segment.
    pub on_boundary: Vec<u8>,
    pub lost: Vec<(i64, i64)>,
    pub lost_stretch: Vec<f64>,
    pub gained: Vec<(i64, i64)>,
    pub gained_stretch: Vec<f64>,
    pub alpha: f64,
    pub h_min: f64,
    pub h_min_mode: &'static str,
    pub r: f64,
    pub method: &'static str,
    /// Hash of the positions the boundary was detected on (the staleness check of `mesh`).
    pub x_hash: String,
    pub previous_mesh_area: f64,
}

impl Boundary {
    pub fn write(&self, st: &mut State) {
        let pairs = |v: &[(i64, i64)]| -> Data {
            let flat: Vec<i64> = v.iter().flat_map(|&(a, b)| [a, b]).collect();
            Data::I64(ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&[v.len(), 2]), flat).unwrap())
        };
        st.set_index_rows(boundary::SEGMENTS.path, &self.segments);
        st.set_i64(boundary::KIND.path, &self.kind);
        st.set_f64(boundary::STRETCH.path, &self.stretch);
        st.set_f64(boundary::CONTINUUM_STRETCH.path, &self.continuum_stretch);
        let n = self.on_boundary.len();
        st.set(
            boundary::ON_BOUNDARY,
            Data::U8(ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&[n]), self.on_boundary.clone()).unwrap()),
        );
        st.set(boundary::LOST.path, pairs(&self.lost));
        st.set_f64(boundary::LOST_STRETCH.path, &self.lost_stretch);
        st.set(boundary::GAINED.path, pairs(&self.gained));
        st.set_f64(boundary::GAINED_STRETCH.path, &self.gained_stretch);
        let b = boundary::GROUP;
        st.set_attr(b, "alpha", Attr::F64(self.alpha));
        st.set_attr(b, "h_min", Attr::F64(self.h_min));
        st.set_attr(b, "h_min_mode", Attr::Str(self.h_min_mode.into()));
        st.set_attr(b, "r", Attr::F64(self.r));
        st.set_attr(b, "method", Attr::Str(self.method.into()));
        st.set_attr(b, "x_hash", Attr::Str(self.x_hash.clone()));
        st.set_attr(b, "previous_mesh_area", Attr::F64(self.previous_mesh_area));
    }
}

/// `/mesh` as `mesh` writes it: the alpha-complex with its pieces, free
/// particles, dangling segments and quality figures.
#[derive(Clone, Debug)]
pub struct MeshView {
    pub triangles: Vec<[u32; 3]>,
    /// Edge-connected piece of each triangle.
    pub piece: Vec<i64>,
    pub area: Vec<f64>,
    pub free: Vec<i64>,
    pub dangling: Vec<[u32; 2]>,
    /// `n_triangles`, `n_pieces`, `n_free`, `n_dangling`, `n_slivers`.
    pub counts: [(&'static str, usize); 5],
    /// `min_area`, `max_area`, `min_angle_deg`, `area_total`, `area_before`.
    pub figures: [(&'static str, f64); 5],
    /// With a `[tool]`: the triangles the tool cut off (`/mesh/tool_cut`,
    /// `@n_tool_cut`); `None` writes neither.
    pub tool_cut: Option<Vec<[u32; 3]>>,
}

impl MeshView {
    pub fn write(&self, st: &mut State) {
        st.set_index_rows(mesh::TRIANGLES.path, &self.triangles);
        st.set_i64(mesh::PIECE.path, &self.piece);
        st.set_f64(mesh::AREA.path, &self.area);
        st.set_i64(mesh::FREE.path, &self.free);
        st.set_index_rows(mesh::DANGLING.path, &self.dangling);
        for (k, v) in self.counts {
            st.set_attr(mesh::GROUP, k, Attr::I64(v as i64));
        }
        for (k, v) in self.figures {
            st.set_attr(mesh::GROUP, k, Attr::F64(v));
        }
        if let Some(cut) = &self.tool_cut {
            st.set_index_rows(mesh::TOOL_CUT.path, cut);
            st.set_attr(mesh::GROUP, mesh::N_TOOL_CUT, Attr::I64(cut.len() as i64));
        }
    }
}

/// `/solution` as `solve` writes it: the step's start positions, the
/// displacement, the reactions (per particle and summed per `[[bc]]` entry),
/// the Newton log (rows `sub_increment, iteration, |R|, energy norm, step
/// length`) and how the solve went.
#[derive(Clone, Debug)]
pub struct SolutionView<'a> {
    pub xi: &'a [Point],
    pub u: &'a [Point],
    pub reaction: &'a [Point],
    /// `[[bc]]` entry `k`: row `k`, the x and y sums of its particles' reactions.
    pub bc_reaction: Vec<f64>,
    pub newton: Vec<f64>,
    pub iterations: usize,
    pub sub_increments: u32,
    pub cuts: u32,
    pub factorization: &'static str,
    pub held_pieces: usize,
    pub f_old_source: &'a str,
    pub f_old_carried: usize,
    pub came_apart: bool,
    pub energy: f64,
}

impl SolutionView<'_> {
    pub fn write(&self, st: &mut State) {
        st.set_points(solution::XI.path, self.xi);
        st.set_points(solution::U.path, self.u);
        st.set_points(solution::REACTION.path, self.reaction);
        st.set_f64_2d(solution::BC_REACTION.path, &self.bc_reaction, 2);
        st.set_f64_2d(solution::NEWTON.path, &self.newton, 5);
        let s = solution::GROUP;
        st.set_attr(s, "iterations", Attr::I64(self.iterations as i64));
        st.set_attr(s, "sub_increments", Attr::I64(self.sub_increments as i64));
        st.set_attr(s, "cuts", Attr::I64(self.cuts as i64));
        st.set_attr(s, "factorization", Attr::Str(self.factorization.into()));
        st.set_attr(s, "held_pieces", Attr::I64(self.held_pieces as i64));
        st.set_attr(s, "f_old_source", Attr::Str(self.f_old_source.into()));
        st.set_attr(s, "f_old_carried", Attr::I64(self.f_old_carried as i64));
        st.set_attr(s, "came_apart", Attr::I64(self.came_apart as i64));
        st.set_attr(s, "energy", Attr::F64(self.energy));
    }
}

/// `/gauss` as `solve` writes it, one row per triangle; `eig_vec` and
/// `stress` only when `[output]` asks for them.
#[derive(Clone, Debug)]
pub struct GaussView<'a> {
    pub f: &'a [Mat2],
    pub f_old: &'a [Mat2],
    /// Rows `lambda_1, lambda_2` of `C = F^T F`.
    pub eig_c: Vec<f64>,
    /// Rows: the eigenvector of `lambda_1`.
    pub eig_vec: Option<Vec<f64>>,
    /// Cauchy stress.
    pub stress: Option<&'a [Mat2]>,
    /// J2 only: `b_e` (rows `xx, xy, yy, zz`) and the equivalent plastic
    /// strain at the step's end.
    pub history: Option<(&'a [[f64; 4]], &'a [f64])>,
}

impl GaussView<'_> {
    pub fn write(&self, st: &mut State) {
        st.set_tensors(gauss::F.path, self.f);
        st.set_tensors(gauss::F_OLD.path, self.f_old);
        st.set_f64_2d(gauss::EIG_C.path, &self.eig_c, 2);
        if let Some(v) = &self.eig_vec {
            st.set_f64_2d(gauss::EIG_VEC.path, v, 2);
        }
        if let Some(s) = self.stress {
            st.set_tensors(gauss::STRESS.path, s);
        }
        if let Some((be, eps_p)) = self.history {
            st.set_f64_2d(gauss::BE.path, &be.concat(), 4);
            st.set_f64(gauss::EPS_P.path, eps_p);
        }
    }
}

/// `/contact` as `solve` writes it for a step with a tool.
#[derive(Clone, Debug)]
pub struct ContactView<'a> {
    pub gap: &'a [f64],
    pub force: &'a [Point],
    pub polygon: &'a [Point],
    pub force_on_tool: Point,
    pub n_active: usize,
    pub max_penetration: f64,
    pub start_penetration: f64,
    pub stabilisation_force: Point,
    pub penalty: f64,
    pub penalty_nodal: f64,
    pub sub_increments: u32,
    pub stabilised_pieces: usize,
}

impl ContactView<'_> {
    pub fn write(&self, st: &mut State) {
        st.set_f64(contact::GAP.path, self.gap);
        st.set_points(contact::FORCE.path, self.force);
        st.set_points(contact::POLYGON.path, self.polygon);
        let a = contact::GROUP;
        st.set_attr(a, "force_x", Attr::F64(self.force_on_tool[0]));
        st.set_attr(a, "force_y", Attr::F64(self.force_on_tool[1]));
        st.set_attr(a, "n_active", Attr::I64(self.n_active as i64));
        st.set_attr(a, "max_penetration", Attr::F64(self.max_penetration));
        st.set_attr(a, "start_penetration", Attr::F64(self.start_penetration));
        st.set_attr(a, "stabilisation_force_x", Attr::F64(self.stabilisation_force[0]));
        st.set_attr(a, "stabilisation_force_y", Attr::F64(self.stabilisation_force[1]));
        st.set_attr(a, "penalty", Attr::F64(self.penalty));
        st.set_attr(a, "penalty_nodal", Attr::F64(self.penalty_nodal));
        st.set_attr(a, "sub_increments", Attr::I64(self.sub_increments as i64));
        st.set_attr(a, "stabilised_pieces", Attr::I64(self.stabilised_pieces as i64));
    }
}
