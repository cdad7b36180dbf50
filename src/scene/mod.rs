//! The scene file: the TOML input a user writes (docs/method.md §10).
//!
//! A scene says how the initial particle set is made ([`ParticleSpec`]), the
//! material, the alpha-shape parameters, the number of load steps, the boundary
//! conditions ([`Bc`]) on named particle sets, body force, an optional rigid
//! tool, what to output and how to solve. `docs/scene-reference.toml` documents
//! every key with its default; the example pipelines under `pipelines/*/scene.toml`
//! are complete, commented scenes.
//!
//! Parsing is strict: every table denies unknown keys, and every error is one
//! line that names the file and the key path, e.g.
//!
//! ```text
//! scene.toml: particles.spacing: must be > 0, got -1
//! scene.toml: unknown key 'particles.spacng' (did you mean 'spacing'?)
//! ```
//!
//! A parsed [`Scene`] is *resolved*: every defaulted key holds its value (e.g.
//! `material.mu = 925.0` when the file has no `[material]`), so
//! [`Scene::to_toml`] writes a complete scene that parses back to an equal value.
//! The state file stores that string (the "resolved scene").
//!
//! Units: lengths in mm, stresses in MPa, forces in N per mm of thickness, body
//! force in N/mm^3.
//!
//! The file is split by job: this module holds the data model (the [`Scene`]
//! and its tables, [`SceneError`]); `parse` reads TOML text into it (key paths
//! of errors, "did you mean" suggestions), `validate` checks ranges and
//! cross-key rules, [`overrides`] applies `--set KEY=VALUE` to scene text,
//! [`particles`] holds the `[particles]` table and makes `X0` from it, and
//! [`sets`] resolves the particle sets of the boundary conditions.

pub mod overrides;
mod parse;
pub mod particles;
pub mod sets;
mod validate;

use std::fmt;

use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::Point;

pub use particles::{Lattice, ParticleSpec, Shape, DEFAULT_TRIANGLE, MAX_PARTICLES};
pub use validate::{
    alpha_rule, max_cuts_rule, max_iter_rule, self_intersection, signed_area, tol_rule, MAX_ALPHA, MIN_ALPHA,
};

/// A number as messages print it: Rust's shortest round-trip form (`0.5`,
/// `-1`, `2160`), or its exponent form when it is very large or very small
/// (`1e-300`, not a 300-digit decimal; `1.5e20`). `{:?}` of an `f64` is not
/// used because it prints `1.0` for `1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Num(pub f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        let a = v.abs();
        if v.is_finite() && a != 0.0 && !(1e-5..1e16).contains(&a) {
            write!(f, "{v:e}")
        } else {
            write!(f, "{v}")
        }
    }
}

/// `[x, y]` with [`Num`] components: `(0.5, 1e-300)`.
pub struct NumPoint(pub Point);

impl fmt::Display for NumPoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}, {})", Num(self.0[0]), Num(self.0[1]))
    }
}

/// Largest number of load steps accepted in `steps.count`.
pub const MAX_STEPS: u32 = 10_000_000;

/// Error of a scene file. Every message is a single line that starts with the
/// scene's name (its path, or the name given to [`Scene::from_str`]).
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{origin}: cannot read the scene file: {source}")]
    Io {
        origin: String,
        #[source]
        source: std::io::Error,
    },
    /// Not valid TOML.
    #[error("{origin}: line {line}, column {column}: TOML syntax error: {message}")]
    Syntax {
        origin: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// A key the scene format does not know.
    #[error("{origin}: unknown key '{key}'{}", hint_text(.suggestion, .expected))]
    UnknownKey {
        origin: String,
        /// Full key path, e.g. `particles.spacng` or `bc[1].fixx`.
        key: String,
        /// The closest known key, when one is close.
        suggestion: Option<String>,
        /// The keys allowed at that place.
        expected: Vec<String>,
    },
    /// A value that is missing, of the wrong type or out of range.
    #[error("{origin}: {key}: {message}")]
    Invalid {
        origin: String,
        /// Full key path, e.g. `particles.spacing`, `bc[2].on`; `(top level)`
        /// for the document itself.
        key: String,
        message: String,
    },
    /// A `--set KEY=VALUE` override that cannot be applied to the scene text
    /// (the message starts with `--set KEY=VALUE`, or with the scene's name
    /// when the text is not TOML); see [`overrides::apply_overrides`].
    #[error("{message}")]
    Override { message: String },
}

impl SceneError {
    /// The key path the error is about (`None` for I/O, syntax and override errors).
    pub fn key(&self) -> Option<&str> {
        match self {
            SceneError::UnknownKey { key, .. } | SceneError::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }
}

fn hint_text(suggestion: &Option<String>, expected: &[String]) -> String {
    match suggestion {
        Some(s) => format!(" (did you mean '{s}'?)"),
        None if expected.is_empty() => " (this table takes no keys)".to_string(),
        None => format!(" (expected one of: {})", expected.join(", ")),
    }
}

// ---------------------------------------------------------------------------
// The data model
// ---------------------------------------------------------------------------

/// A complete, validated and resolved scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Name of the run. Default: the scene file's stem, or the name of its
    /// folder when the file is called `scene.toml` (`pipelines/punched-strip/scene.toml`
    /// -> `punched-strip`).
    #[serde(default)]
    pub name: String,
    /// How the initial particle set is made.
    pub particles: ParticleSpec,
    /// Constitutive model.
    #[serde(default)]
    pub material: Material,
    /// Boundary detection parameters.
    #[serde(default)]
    pub alpha_shape: AlphaShapeSpec,
    /// Load stepping.
    pub steps: Steps,
    /// Body force.
    #[serde(default)]
    pub loads: Loads,
    /// Output selection.
    #[serde(default)]
    pub output: Output,
    /// Nonlinear solver settings.
    #[serde(default)]
    pub solver: SolverSpec,
    /// Optional rigid tool (docs/method.md §7).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool: Option<Tool>,
    /// Boundary conditions, applied in order: on a degree of freedom that
    /// several entries constrain, the LAST entry wins (see [`crate::scene::sets`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bc: Vec<Bc>,
}

/// `material.model`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum MaterialModel {
    /// Compressible neo-Hooke, docs/method.md §4 (eqs. 9–10).
    #[default]
    #[serde(rename = "neo-hooke")]
    NeoHooke,
    /// Finite-strain J2 plasticity (Simo 1992), docs/method.md §12: needs
    /// `material.yield_stress`.
    #[serde(rename = "j2")]
    J2,
}

impl MaterialModel {
    /// The name used in the scene file.
    pub fn as_str(self) -> &'static str {
        match self {
            MaterialModel::NeoHooke => "neo-hooke",
            MaterialModel::J2 => "j2",
        }
    }
}

/// `[material]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Material {
    /// Default `"neo-hooke"`; `"j2"`: J2 plasticity with the keys below.
    pub model: MaterialModel,
    /// Shear modulus (MPa), default 925. Must be > 0.
    pub mu: f64,
    /// Lame's first parameter (MPa), default 2160. Must be >= 0, the rule of
    /// the material ([`crate::mechanics::material::NeoHooke`]).
    pub lambda: f64,
    /// Reference density (t/mm^3 in pfem's units N, mm, MPa, s; steel
    /// 7.85e-9). Required with `solver.dynamics = "bossak"`, > 0; not
    /// stored when absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub density: Option<f64>,
    /// J2 only (required there): the initial yield stress (MPa), > 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub yield_stress: Option<f64>,
    /// J2 only: the linear hardening modulus (MPa), >= 0; absent: 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hardening: Option<f64>,
    /// J2 only: the saturation stress of the exponential hardening (MPa),
    /// >= `yield_stress`; absent: `yield_stress` (no saturation term).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub saturation_stress: Option<f64>,
    /// J2 only: the exponent of the saturation term, >= 0; absent: 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub saturation_exponent: Option<f64>,
}

impl Material {
    /// The J2 keys given (`yield_stress`, `hardening`, `saturation_stress`,
    /// `saturation_exponent`), by name.
    pub fn j2_keys(&self) -> [(&'static str, Option<f64>); 4] {
        [
            ("yield_stress", self.yield_stress),
            ("hardening", self.hardening),
            ("saturation_stress", self.saturation_stress),
            ("saturation_exponent", self.saturation_exponent),
        ]
    }

    /// The J2 parameters with their defaults resolved (`hardening` 0,
    /// `saturation_stress = yield_stress`, `saturation_exponent` 0), in the
    /// order `yield_stress, hardening, saturation_stress, saturation_exponent`;
    /// `None` for `model = "neo-hooke"` (or a J2 scene without its yield
    /// stress, which validation refuses).
    pub fn j2_parameters(&self) -> Option<[f64; 4]> {
        if self.model != MaterialModel::J2 {
            return None;
        }
        let y = self.yield_stress?;
        Some([
            y,
            self.hardening.unwrap_or(0.0),
            self.saturation_stress.unwrap_or(y),
            self.saturation_exponent.unwrap_or(0.0),
        ])
    }
}

impl Default for Material {
    fn default() -> Self {
        Material {
            model: MaterialModel::NeoHooke,
            mu: 925.0,
            lambda: 2160.0,
            density: None,
            yield_stress: None,
            hardening: None,
            saturation_stress: None,
            saturation_exponent: None,
        }
    }
}

/// `alpha_shape.h_min` (and `--h-min` of `pfem detect`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum HMinMode {
    /// From the reference set `X0`, once, kept for the whole run (default).
    #[default]
    Reference,
    /// Recomputed from the current positions every step.
    Current,
}

impl HMinMode {
    /// The name used in the scene file and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            HMinMode::Reference => "reference",
            HMinMode::Current => "current",
        }
    }
}

/// `alpha_shape.method` (and `--method` of `pfem detect`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum AlphaMethod {
    /// Delaunay edges that are alpha-exposed, O(N log N) (default).
    #[default]
    Delaunay,
    /// The O(N^3) brute-force pair test of the paper (reference semantics).
    Pairs,
}

impl AlphaMethod {
    /// The name used in the scene file and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            AlphaMethod::Delaunay => "delaunay",
            AlphaMethod::Pairs => "pairs",
        }
    }
}

/// `[alpha_shape]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlphaShapeSpec {
    /// `r = alpha * h_min` (eq. 4). Default 1.0; must be > 0.
    pub alpha: f64,
    pub h_min: HMinMode,
    pub method: AlphaMethod,
}

impl Default for AlphaShapeSpec {
    fn default() -> Self {
        AlphaShapeSpec {
            alpha: 1.0,
            h_min: HMinMode::Reference,
            method: AlphaMethod::Delaunay,
        }
    }
}

/// `[steps]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Steps {
    /// Number of load steps N (required, >= 1). Step n applies `t = n/N` of the
    /// prescribed motion.
    pub count: u32,
    /// Time step (s) of a dynamic solve: the duration is `count * dt`. Give
    /// this or `duration` with `solver.dynamics = "bossak"`, neither
    /// otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Duration (s) of a dynamic solve: the time step is `duration / count`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
}

impl Steps {
    /// The time step of a dynamic solve (`dt`, or `duration / count`);
    /// `None` without either. Time at the end of step `n` is `n * dt`, so
    /// the load factor `t = n / count` is `time / duration`.
    pub fn time_step(&self) -> Option<f64> {
        self.dt.or(self.duration.map(|d| d / self.count as f64))
    }
}

/// `[loads]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Loads {
    /// Body force `[fx, fy]` in N/mm^3 per unit current volume (eq. 11), default
    /// `[0, 0]`, applied in full at every step.
    pub body_force: Point,
    /// Initial velocity `[vx, vy]` (mm/s) of every particle, for a dynamic
    /// solve (`solver.dynamics = "bossak"`) only. Default `[0, 0]`, not
    /// stored then.
    #[serde(skip_serializing_if = "is_zero_point")]
    pub initial_velocity: Point,
}

fn is_zero_point(p: &Point) -> bool {
    *p == [0.0, 0.0]
}

/// `output.fields` entries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputField {
    /// Eigenvalues of `C` at the Gauss points.
    #[serde(rename = "eig_C")]
    EigC,
    /// Eigenvector of the larger eigenvalue of `C`.
    EigVec,
    /// Cauchy stress at the Gauss points.
    Stress,
    /// Per boundary segment stretch `h/H`.
    SegmentStretch,
}

impl OutputField {
    /// All fields, in the file's order.
    pub const ALL: [OutputField; 4] = [
        OutputField::EigC,
        OutputField::EigVec,
        OutputField::Stress,
        OutputField::SegmentStretch,
    ];
}

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Output {
    /// Default: all of `["eig_C", "eig_vec", "stress", "segment_stretch"]`.
    pub fields: Vec<OutputField>,
    /// Deflate (with shuffle) the large datasets of step and stage files.
    /// Default `false`: the punched strip at 100,316 particles writes a step
    /// in 0.3-0.4 s (90 MB) without and in 2.1-2.3 s (54 MB) with it
    /// (release build, 2026-12-17); `pfem archive` always compresses. Not stored in the scene when `false`, so files of
    /// scenes without the key are as before.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub compression: bool,
}

impl Default for Output {
    fn default() -> Self {
        Output {
            fields: OutputField::ALL.to_vec(),
            compression: false,
        }
    }
}

impl Output {
    /// Whether `field` is selected.
    pub fn has(&self, field: OutputField) -> bool {
        self.fields.contains(&field)
    }
}

/// `solver.transfer`: how `F_old` reaches the next step's Gauss points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Transfer {
    /// Lumped L2 projection to the particles and interpolation back (eqs. 13–19)
    /// for every triangle (the paper's method).
    Project,
    /// The default: every triangle the previous mesh had too keeps its exact
    /// Gauss-point `F`; new triangles get `F_old` by projection (eqs. 13–19).
    /// Never less accurate than `project` in the work-precision study
    /// (docs/work-precision.md), at no measurable cost.
    #[default]
    Carry,
}

impl Transfer {
    /// The name used in the scene file and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Transfer::Project => "project",
            Transfer::Carry => "carry",
        }
    }
}

/// `solver.element`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ElementChoice {
    /// The linear triangle, one Gauss point (docs/method.md §4.1).
    #[default]
    Linear,
    /// F-bar over nodal patches (docs/method.md §12.3): no volumetric
    /// locking under isochoric (plastic or nearly incompressible) flow.
    Fbar,
}

impl ElementChoice {
    /// The name used in the scene file.
    pub fn as_str(self) -> &'static str {
        match self {
            ElementChoice::Linear => "linear",
            ElementChoice::Fbar => "fbar",
        }
    }

    fn is_linear(&self) -> bool {
        *self == ElementChoice::Linear
    }
}

/// `[solver]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSpec {
    /// Newton convergence tolerance on the relative residual norm
    /// `|R| / max(|R_0|, |f_ext|)`. Default 1e-10; must be in (0, 1).
    pub tol: f64,
    /// Maximum Newton iterations per (sub-)increment. Default 25; >= 1.
    pub max_iter: u32,
    /// Maximum number of times a step may be halved (sub-increments) before the
    /// solve fails. Default 8 (an increment down to 1/256 of the step).
    pub max_cuts: u32,
    /// Default `carry`.
    pub transfer: Transfer,
    /// The element: `"linear"` (the default, not stored) or `"fbar"` (the
    /// anti-locking F-bar triangle over nodal patches, docs/method.md §12.3).
    #[serde(skip_serializing_if = "ElementChoice::is_linear")]
    pub element: ElementChoice,
    /// Start each load step from the previous step's increment (the
    /// predicted start, docs/method.md §4.6). Default `true`. Stored in the
    /// scene only when `false`.
    #[serde(skip_serializing_if = "is_true")]
    pub predictor: bool,
    /// `"quasi-static"` (the default, not stored) or `"bossak"`: implicit
    /// dynamics with the Bossak-Newmark scheme (docs/method.md §13).
    #[serde(skip_serializing_if = "DynamicsMode::is_quasi_static")]
    pub dynamics: DynamicsMode,
    /// The Bossak scheme's spectral radius at infinite frequency, in
    /// `[0.5, 1]`: 1 is the undamped trapezoidal rule, smaller values damp
    /// the modes the time step does not resolve. Default (`None`)
    /// [`DEFAULT_SPECTRAL_RADIUS`]; only with `dynamics = "bossak"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spectral_radius: Option<f64>,
    /// Growth factor of the sub-increments after an easy one (docs/method.md
    /// §4.4), in `[1, 10]`. Default 1 (not stored): no growth, the results
    /// are as before the key.
    #[serde(skip_serializing_if = "is_one")]
    pub growth: f64,
    /// The smallest sub-increment a cut may make (fraction of the step), in
    /// `[0, 1)`. Default 0 (not stored): only `max_cuts` limits the cuts.
    #[serde(skip_serializing_if = "is_zero")]
    pub min_fraction: f64,
    /// The Newton line search's test of a trial step (docs/method.md §4.4):
    /// `"residual"` (the default, not stored: the residual norm must fall)
    /// or `"energy"` (the energy's directional derivative must fall to 0.8
    /// of its start, with a secant search when it changed sign; for
    /// perfectly plastic flow, docs/method.md §12.4).
    #[serde(skip_serializing_if = "LineSearch::is_residual")]
    pub line_search: LineSearch,
    /// The fill-reducing ordering of the sparse Cholesky factorisation
    /// (docs/method.md §4.4): `"amd"` (the default, not stored), `"nd"`
    /// (nested dissection of the node graph), `"node-amd"` (AMD on the
    /// node graph) or `"metis"` (METIS' multilevel nested dissection of the
    /// node graph). The same answer to round-off; which is faster depends on
    /// the mesh (docs/benchmarks-step.md).
    #[serde(skip_serializing_if = "OrderingChoice::is_amd")]
    pub ordering: OrderingChoice,
    /// How `F` is averaged when it is projected to the particles and
    /// interpolated to the Gauss points of the next mesh (docs/method.md
    /// §5.1): `"linear"` (the default, not stored: component by component,
    /// eqs. 17–19) or `"polar"` (the log of the left stretch and the rotation
    /// averaged apart, so that rotated material is not compressed by the mean).
    #[serde(skip_serializing_if = "FMean::is_linear")]
    pub f_mean: FMean,
}

/// `solver.f_mean`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FMean {
    /// Component-wise weighted mean of `F` (eqs. 17–19, the paper's).
    #[default]
    Linear,
    /// `exp(mean log V) R(mean)` of `F = V R`
    /// ([`crate::mechanics::projection::project_polar`]).
    Polar,
}

impl FMean {
    fn is_linear(&self) -> bool {
        *self == FMean::Linear
    }
}

/// `solver.ordering`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum OrderingChoice {
    /// faer's approximate minimum degree on the equations.
    #[default]
    #[serde(rename = "amd")]
    Amd,
    /// Nested dissection of the node graph.
    #[serde(rename = "nd")]
    Nd,
    /// Approximate minimum degree on the node graph.
    #[serde(rename = "node-amd")]
    NodeAmd,
    /// METIS' multilevel nested dissection of the node graph.
    #[serde(rename = "metis")]
    Metis,
}

impl OrderingChoice {
    fn is_amd(&self) -> bool {
        *self == OrderingChoice::Amd
    }
}

/// `solver.line_search`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LineSearch {
    /// Halve the step while the residual norm grows.
    #[default]
    Residual,
    /// The energy's directional derivative ([`crate::mechanics::newton::Merit::Energy`]).
    Energy,
}

impl LineSearch {
    fn is_residual(&self) -> bool {
        *self == LineSearch::Residual
    }
}

/// `solver.spectral_radius` when the scene does not give it: mild damping
/// of the unresolved modes (`alpha_b = -1/9`).
pub const DEFAULT_SPECTRAL_RADIUS: f64 = 0.8;

fn is_one(v: &f64) -> bool {
    *v == 1.0
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// `solver.dynamics`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum DynamicsMode {
    /// Every step is an equilibrium (no inertia, no time).
    #[default]
    #[serde(rename = "quasi-static")]
    QuasiStatic,
    /// Implicit dynamics, Bossak-Newmark ([`crate::mechanics::dynamics`]).
    #[serde(rename = "bossak")]
    Bossak,
}

impl DynamicsMode {
    /// The name used in the scene file.
    pub fn as_str(self) -> &'static str {
        match self {
            DynamicsMode::QuasiStatic => "quasi-static",
            DynamicsMode::Bossak => "bossak",
        }
    }

    fn is_quasi_static(&self) -> bool {
        *self == DynamicsMode::QuasiStatic
    }
}

fn is_true(b: &bool) -> bool {
    *b
}

impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            tol: 1e-10,
            max_iter: 25,
            max_cuts: 8,
            transfer: Transfer::Carry,
            element: ElementChoice::Linear,
            predictor: true,
            dynamics: DynamicsMode::QuasiStatic,
            spectral_radius: None,
            growth: 1.0,
            min_fraction: 0.0,
            line_search: LineSearch::Residual,
            ordering: OrderingChoice::Amd,
            f_mean: FMean::Linear,
        }
    }
}

/// `[tool]`: a rigid polygon (docs/method.md §7). Parsed and validated here; contact is
/// implemented elsewhere.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tool {
    /// Vertices at the start, counter-clockwise, >= 3, simple (no self-crossing).
    pub polygon: Vec<Point>,
    /// Total translation over the run, applied linearly in `t = n/N`. Default `[0, 0]`.
    #[serde(default)]
    pub translate: Point,
    /// Total rotation (degrees, counter-clockwise) over the run, linear in `t`. Default 0.
    #[serde(default)]
    pub rotate_deg: f64,
    /// Centre of the rotation (moves with the translation). Default `[0, 0]`.
    #[serde(default)]
    pub about: Point,
    /// Contact penalty (MPa/mm); absent: scaled from the material and the spacing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub penalty: Option<f64>,
    /// Coulomb friction coefficient (>= 0); absent: frictionless.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
    /// The tool's convex vertices act on the body's boundary segments too
    /// (docs/method.md §7.4). Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub corners: bool,
    /// The mesh stage removes the triangles the tool occupies at the step's
    /// start (docs/method.md §3, the tool's cut). Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub cut: bool,
    /// The vertices of `polygon` (indices) that cut the material: with
    /// `cut`, the mesh stage also removes the triangles that the path of
    /// each of these corners over the step crosses (docs/method.md §3, the
    /// tip's path). Each must be a convex vertex. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cutting_corners: Vec<usize>,
    /// Material that separated stays separated (docs/method.md §7 (pieces stay apart)): the
    /// mesh stage drops the triangles that would weld particles the previous
    /// step's mesh held in different pieces (or a free particle to anything).
    /// Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub keep_apart: bool,
    /// Contact between the pieces of the mesh (docs/method.md §7 (contact between pieces)): the
    /// boundary particles of one piece against the boundary segments of
    /// another, frictionless penalty. Needs `keep_apart`. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub contact_pieces: bool,
    /// Contact of a piece with itself (docs/method.md §7 (self-contact)):
    /// with `contact_pieces`, a boundary particle also against the boundary
    /// segments of its own piece whose ends are more than one boundary step
    /// away, and the
    /// mesh stage drops the triangles that would join two faces of one piece
    /// far apart along its boundary. Needs `contact_pieces`. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub self_contact: bool,
    /// A particle that leaves the mesh keeps the velocity of the material
    /// around it (docs/method.md §13 (released particles)) instead of its own last Newmark
    /// velocity. Needs `solver.dynamics = "bossak"`. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub release_material: bool,
    /// `[[tool.keyframe]]`: a piecewise linear path instead of `translate` /
    /// `rotate_deg` (times increasing in `(0, 1]`, after the implicit start
    /// `t = 0` with no motion; held after the last).
    #[serde(default, rename = "keyframe", skip_serializing_if = "Vec::is_empty")]
    pub keyframes: Vec<ToolKeyframe>,
}

/// One `[[tool.keyframe]]`: the tool's pose at run load factor `t`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolKeyframe {
    /// Run load factor, in `(0, 1]`, larger than the previous key's.
    pub t: f64,
    /// Translation at `t` (from the start). Default `[0, 0]`.
    #[serde(default)]
    pub translate: Point,
    /// Rotation at `t` (degrees, counter-clockwise, about `about + translate`). Default 0.
    #[serde(default)]
    pub rotate_deg: f64,
}

/// A named particle set (chosen on `X0`, see [`crate::scene::sets`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NamedSet {
    Bottom,
    Top,
    Left,
    Right,
    Hole,
    Inner,
    Outer,
    All,
}

impl NamedSet {
    /// The names used in the scene file.
    pub const NAMES: [&'static str; 8] = ["bottom", "top", "left", "right", "hole", "inner", "outer", "all"];

    /// The name used in the scene file.
    pub fn as_str(self) -> &'static str {
        match self {
            NamedSet::Bottom => "bottom",
            NamedSet::Top => "top",
            NamedSet::Left => "left",
            NamedSet::Right => "right",
            NamedSet::Hole => "hole",
            NamedSet::Inner => "inner",
            NamedSet::Outer => "outer",
            NamedSet::All => "all",
        }
    }

    fn from_name(s: &str) -> Option<NamedSet> {
        Some(match s {
            "bottom" => NamedSet::Bottom,
            "top" => NamedSet::Top,
            "left" => NamedSet::Left,
            "right" => NamedSet::Right,
            "hole" => NamedSet::Hole,
            "inner" => NamedSet::Inner,
            "outer" => NamedSet::Outer,
            "all" => NamedSet::All,
            _ => return None,
        })
    }
}

/// `bc[i].on`: which particles a boundary condition acts on.
#[derive(Debug, Clone, PartialEq)]
pub enum Selector {
    /// `on = "bottom"` etc.
    Named(NamedSet),
    /// `on = { box = [xmin, ymin, xmax, ymax] }`, inclusive with tolerance.
    Box([f64; 4]),
    /// `on = { ids = [i, j, ...] }`: particle indices (rows of `/particles`).
    Ids(Vec<u32>),
}

impl fmt::Display for Selector {
    /// As written in the scene file: `"hole"`, `{ box = [..] }`, `{ ids = [..] }`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Selector::Named(n) => write!(f, "\"{}\"", n.as_str()),
            Selector::Box(b) => write!(
                f,
                "{{ box = [{}, {}, {}, {}] }}",
                Num(b[0]),
                Num(b[1]),
                Num(b[2]),
                Num(b[3])
            ),
            Selector::Ids(ids) => {
                let list: Vec<String> = ids.iter().map(|i| i.to_string()).collect();
                write!(f, "{{ ids = [{}] }}", list.join(", "))
            }
        }
    }
}

impl Serialize for Selector {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        match self {
            Selector::Named(n) => s.serialize_str(n.as_str()),
            Selector::Box(b) => {
                let mut m = s.serialize_map(Some(1))?;
                m.serialize_entry("box", b)?;
                m.end()
            }
            Selector::Ids(ids) => {
                let mut m = s.serialize_map(Some(1))?;
                m.serialize_entry("ids", ids)?;
                m.end()
            }
        }
    }
}

impl<'de> Deserialize<'de> for Selector {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Selector;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(
                    f,
                    "a set name ({}) or {{ box = [xmin, ymin, xmax, ymax] }} or {{ ids = [..] }}",
                    NamedSet::NAMES.join(" | ")
                )
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<Selector, E> {
                NamedSet::from_name(s)
                    .map(Selector::Named)
                    .ok_or_else(|| E::unknown_variant(s, &NamedSet::NAMES))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Selector, A::Error> {
                let mut out: Option<Selector> = None;
                while let Some(key) = map.next_key::<String>()? {
                    let sel = match key.as_str() {
                        "box" => Selector::Box(map.next_value()?),
                        "ids" => Selector::Ids(map.next_value()?),
                        other => return Err(de::Error::unknown_field(other, &["box", "ids"])),
                    };
                    if out.is_some() {
                        return Err(de::Error::custom("give exactly one of `box` or `ids` in `on = { .. }`"));
                    }
                    out = Some(sel);
                }
                out.ok_or_else(|| de::Error::custom("`on = { }` needs `box` or `ids`"))
            }
        }
        d.deserialize_any(V)
    }
}

/// A displacement component.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Comp {
    #[serde(rename = "ux")]
    Ux,
    #[serde(rename = "uy")]
    Uy,
}

impl Comp {
    /// 0 for ux, 1 for uy.
    pub fn index(self) -> u8 {
        match self {
            Comp::Ux => 0,
            Comp::Uy => 1,
        }
    }
}

/// `bc[i].displace`: total displacement at the last step.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Displace {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ux: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uy: Option<f64>,
}

/// One `[[bc]]` entry. Exactly one of `fix`, `displace`, `affine` is present
/// (validated); use [`Bc::action`] to match on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bc {
    /// Optional name of the entry: the prefix of its columns in `pfem
    /// results` (`top.ux`, `top.ry`, ...; `bc<k>` without a name) and how
    /// the progress line names its reaction. Unique, a simple identifier
    /// `[A-Za-z_][A-Za-z0-9_-]*` (validated).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub on: Selector,
    /// Components held at zero displacement.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fix: Option<Vec<Comp>>,
    /// Total displacement at the last step, equal increments.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub displace: Option<Displace>,
    /// `x = X0 + t (A - I) (X0 - about)` on the set, `t = step/count`; both
    /// components are prescribed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub affine: Option<[[f64; 2]; 2]>,
    /// Centre of the affine map; default `[0, 0]` (filled in when `affine` is given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub about: Option<Point>,
}

/// What a [`Bc`] prescribes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BcAction<'a> {
    Fix(&'a [Comp]),
    Displace { ux: Option<f64>, uy: Option<f64> },
    Affine { a: [[f64; 2]; 2], about: Point },
}

impl Bc {
    /// The prefix of entry `k`'s columns in the results table: its `name`,
    /// or `bc<k>` (0-based) without one.
    pub fn label(&self, k: usize) -> String {
        self.name.clone().unwrap_or_else(|| format!("bc{k}"))
    }

    /// The prescription of a validated entry.
    ///
    /// # Panics
    /// If the entry was not validated (none of `fix`, `displace`, `affine`).
    pub fn action(&self) -> BcAction<'_> {
        if let Some(f) = &self.fix {
            BcAction::Fix(f)
        } else if let Some(d) = &self.displace {
            BcAction::Displace { ux: d.ux, uy: d.uy }
        } else if let Some(a) = self.affine {
            BcAction::Affine {
                a,
                about: self.about.unwrap_or([0.0, 0.0]),
            }
        } else {
            panic!("bc entry without fix/displace/affine (not validated)")
        }
    }
}

impl Scene {
    /// The resolved scene as TOML; [`Scene::from_str`] of it gives an equal scene.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a Scene always serialises to TOML")
    }

    /// Centre of the hole (plate_with_hole) or of the annulus, if the shape has one.
    pub fn centre(&self) -> Option<Point> {
        let p = &self.particles;
        match p.shape {
            Shape::PlateWithHole => Some([p.origin[0] + p.width? / 2.0, p.origin[1] + p.height? / 2.0]),
            Shape::Annulus => Some(p.origin),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    fn parse(text: &str) -> Result<Scene, SceneError> {
        Scene::from_str(text, "scene.toml", Path::new("."))
    }

    const MIN: &str = r#"
[particles]
shape = "rectangle"
width = 2.0
height = 1.0
spacing = 0.5
[steps]
count = 3
"#;

    #[test]
    fn minimal_scene_gets_defaults() {
        let s = parse(MIN).unwrap();
        assert_eq!(s.name, "scene");
        assert_eq!(s.material, Material::default());
        assert_eq!(s.material.mu, 925.0);
        assert_eq!(s.material.lambda, 2160.0);
        assert_eq!(s.alpha_shape.alpha, 1.0);
        assert_eq!(s.particles.lattice, Some(Lattice::Square));
        assert_eq!(s.output.fields.len(), 4);
        assert_eq!(s.solver, SolverSpec::default());
        let back = parse(&s.to_toml()).unwrap();
        assert_eq!(s, back);
    }

    /// One name per variant: the scene file's (serde), the command line's
    /// (clap) and `as_str` agree.
    #[test]
    fn enum_names_agree_in_serde_clap_and_as_str() {
        use clap::ValueEnum;
        fn check<T: ValueEnum + Serialize>(v: &T, name: &str) {
            assert_eq!(v.to_possible_value().unwrap().get_name(), name);
            #[derive(Serialize)]
            struct W<'a, T> {
                v: &'a T,
            }
            assert_eq!(toml::to_string(&W { v }).unwrap(), format!("v = \"{name}\"\n"));
        }
        for m in AlphaMethod::value_variants() {
            check(m, m.as_str());
        }
        for m in HMinMode::value_variants() {
            check(m, m.as_str());
        }
        for t in Transfer::value_variants() {
            check(t, t.as_str());
        }
        assert_eq!(
            [AlphaMethod::Delaunay.as_str(), AlphaMethod::Pairs.as_str()],
            ["delaunay", "pairs"]
        );
        assert_eq!(
            [HMinMode::Reference.as_str(), HMinMode::Current.as_str()],
            ["reference", "current"]
        );
        assert_eq!(
            [Transfer::Carry.as_str(), Transfer::Project.as_str()],
            ["carry", "project"]
        );
    }
}
