//! [`Loaded`]: a state as the stages take it, and what several stages share
//! about it (its scene, its `[[bc]]` sets, whether its mesh joins the loads).

use std::collections::BTreeSet;

use crate::error::{Error, Result};
use crate::geometry::delaunay::GeometryError;
use crate::scene::Scene;
use crate::state::layout::{self, Stage};
use crate::state::{schema, Attr, State};

/// A state as the stages take it: read (or made in memory), validated
/// against the schema, its stage and step known and its stored scene parsed,
/// all once. `pfem run` hands each stage's `Loaded` output to the next stage
/// without validating or parsing again.
#[derive(Clone, Debug)]
pub struct Loaded {
    pub state: State,
    /// The stage that wrote the state (`None`: the root attribute is not a stage name).
    pub stage: Option<Stage>,
    pub step: i64,
    /// The parsed `/scene@toml`, or the message of why it does not parse
    /// (reported by the stage that needs it, after the stage check).
    scene: std::result::Result<Scene, String>,
    /// Whether the mesh joins the loads ([`connects_loads`]), when the stage
    /// that made the mesh computed it for this state.
    pub(crate) connects: Option<bool>,
}

impl Loaded {
    /// Validate a state read from a file (every problem `pfem validate` would
    /// list is an error here, the data hash included) and parse its scene.
    pub fn new(state: State) -> Result<Loaded> {
        let h = state.data_hash();
        Loaded::new_hashed(state, &h)
    }

    /// [`Loaded::new`] with the state's data hash already computed (`pfem
    /// <stage>` needs it for the output's provenance anyway: at 1e6
    /// particles each hash is about 0.1 s).
    pub fn new_hashed(state: State, data_hash: &str) -> Result<Loaded> {
        let problems = schema::validate(&state);
        if let Some(p) = problems.first() {
            return Err(Error::Input(format!(
                "input is not a valid pfem state ({} problem(s), first: {p}); run `pfem validate` on it",
                problems.len()
            )));
        }
        check_recorded_hash(&state, data_hash)?;
        Ok(Loaded::trusted(state))
    }

    /// A state this process made itself (the output of a stage): no schema
    /// validation, the scene parsed from the state.
    pub(crate) fn trusted(state: State) -> Loaded {
        let scene = parse_scene(&state).map_err(|e| e.to_string());
        Loaded::with_scene(state, scene)
    }

    fn with_scene(state: State, scene: std::result::Result<Scene, String>) -> Loaded {
        let stage = state.attr_str("/", "stage").and_then(Stage::parse);
        let step = state.attr_i64("/", "step").unwrap_or(0);
        Loaded {
            state,
            stage,
            step,
            scene,
            connects: None,
        }
    }

    /// The output of `stage` at `step` with its resolved scene: what the state
    /// says once stamped with its provenance (no parsing, no validation).
    pub(crate) fn output(state: State, scene: Scene, stage: Stage, step: i64) -> Loaded {
        Loaded {
            state,
            stage: Some(stage),
            step,
            scene: Ok(scene),
            connects: None,
        }
    }

    /// The scene, owned (the output of a stage takes it over).
    pub(crate) fn into_scene(self) -> Result<(State, Scene)> {
        match self.scene {
            Ok(s) => Ok((self.state, s)),
            Err(e) => Err(Error::Input(e)),
        }
    }

    /// The stored scene, validated like a scene file (a state edited by hand
    /// must not run with e.g. `mu <= 0`); errors read `/scene@toml: KEY: ...`.
    pub fn scene(&self) -> Result<&Scene> {
        self.scene.as_ref().map_err(|e| Error::Input(e.clone()))
    }

    /// `[output] compression` of the scene (a state whose scene does not
    /// parse is written uncompressed).
    pub fn compression(&self) -> bool {
        self.scene().is_ok_and(|s| s.output.compression)
    }

    /// Reject an input that is not the output of one of the `expected` stages;
    /// the step number otherwise.
    pub fn require(&self, expected: &[Stage], this: Stage) -> Result<i64> {
        match self.stage {
            Some(s) if expected.contains(&s) => Ok(self.step),
            other => {
                let (name, next) = match other {
                    Some(s) => (s.as_str(), s.next().as_str()),
                    None => (self.state.attr_str("/", "stage").unwrap_or("?"), "init"),
                };
                Err(Error::Input(format!(
                    "input is the output of '{name}' (step {}); '{this}' needs the output of {}: run `pfem {next}` on it first",
                    self.step,
                    expected.iter().map(|s| format!("'{s}'")).collect::<Vec<_>>().join(" or ")
                )))
            }
        }
    }
}

/// The data hash recorded in `/provenance@data_hash` against the data: a file
/// changed after it was written (a bad sector, an edit with h5py) is refused,
/// so that nothing is computed from it and no fresh hash is stamped over the
/// damage. A state without a recorded hash (written by hand) passes.
pub fn check_data_hash(st: &State) -> Result<()> {
    check_recorded_hash(st, &st.data_hash())
}

/// [`check_data_hash`] against `data_hash`, the state's data hash computed by the caller.
fn check_recorded_hash(st: &State, data_hash: &str) -> Result<()> {
    match st.attr_str("/provenance", "data_hash") {
        Some(h) if h != data_hash => Err(Error::Input(
            "/provenance@data_hash: does not match the data (the file was changed or damaged after it was written); run `pfem validate` on it"
                .into(),
        )),
        _ => Ok(()),
    }
}

/// The stored scene of a state, parsed and validated.
fn parse_scene(st: &State) -> Result<Scene> {
    let text = st
        .attr_str(layout::SCENE, "toml")
        .ok_or_else(|| Error::Input("/scene@toml: missing".into()))?;
    Scene::from_stored(text, "/scene@toml").map_err(|e| Error::Input(e.to_string()))
}

/// The resolved scene stored in a state (validated; see [`Loaded::scene`]).
pub fn scene_of(st: &State) -> Result<Scene> {
    parse_scene(st)
}

/// Replace the stored scene (after command-line overrides).
pub fn set_scene(st: &mut State, scene: &Scene) {
    st.set_attr(layout::SCENE, "toml", Attr::Str(scene.to_toml()));
}

pub(crate) fn geometry_error(st: &State, e: GeometryError) -> Error {
    let ids = st.field(layout::particles::ID, 0).unwrap_or_default();
    let id = |k: usize| ids.get(k).copied().unwrap_or(k as i64);
    Error::Input(match e {
        GeometryError::Duplicate { first, second, x, y } => {
            format!(
                "particles id {} and id {} are at the same position ({x}, {y})",
                id(first),
                id(second)
            )
        }
        GeometryError::NonFinite { index, x, y } => {
            format!("particle id {} has a non-finite coordinate ({x}, {y})", id(index))
        }
        GeometryError::OutOfRange { index, .. } => {
            e.to_string()
                .replacen(&format!("particle {index} "), &format!("particle id {} ", id(index)), 1)
        }
        other => other.to_string(),
    })
}

pub(crate) fn sets_of(st: &State, scene: &crate::scene::Scene, n: usize) -> Result<crate::scene::sets::Sets> {
    let mut per_bc = Vec::with_capacity(scene.bc.len());
    for k in 0..scene.bc.len() {
        let path = crate::state::layout::bc_set(k);
        let v = st.i64s(&path).map_err(Error::Input)?;
        if let Some(bad) = v.iter().find(|&&i| i < 0 || i as usize >= n) {
            return Err(Error::Input(format!("{path}: index {bad} outside 0..{n}")));
        }
        per_bc.push(v.iter().map(|&i| i as u32).collect());
    }
    Ok(crate::scene::sets::Sets { per_bc })
}

/// [`connects_loads`] of a meshed state.
pub(crate) fn connects_of(m: &Loaded) -> Result<bool> {
    let scene = m.scene()?;
    let n = m.state.field(layout::particles::ID, 0).map_err(Error::Input)?.len();
    let tris = m.state.field(layout::mesh::TRIANGLES, n).map_err(Error::Input)?;
    let piece = m.state.field(layout::mesh::PIECE, 0).map_err(Error::Input)?;
    let sets = sets_of(&m.state, scene, n)?;
    Ok(connects_loads(scene, &sets, n, &tris, &piece))
}

/// Whether some mesh piece (`piece[t]` of triangle `t`, `n` particles) holds both a
/// particle of a set with prescribed motion (`displace`, `affine`) and a
/// particle of a set with `fix`. A scene without one of the two kinds, or
/// with a tool, always "connects" (nothing to check).
pub fn connects_loads(
    scene: &crate::scene::Scene,
    sets: &crate::scene::sets::Sets,
    n: usize,
    tris: &[[u32; 3]],
    piece: &[i64],
) -> bool {
    let has_fixed = scene.bc.iter().any(|bc| bc.fix.is_some());
    let has_moving = scene.bc.iter().any(|bc| bc.fix.is_none());
    // A dynamic solve carries loose pieces by their inertia (docs/method.md §13).
    let dynamic = scene.solver.dynamics == crate::scene::DynamicsMode::Bossak;
    if !(has_moving && has_fixed) || scene.tool.is_some() || dynamic {
        return true;
    }
    let mut node_piece: Vec<Vec<i64>> = vec![Vec::new(); n];
    for (t, p) in tris.iter().zip(piece) {
        for &v in t {
            node_piece[v as usize].push(*p);
        }
    }
    let mut moving = BTreeSet::new();
    let mut fixed = BTreeSet::new();
    for (bc, set) in scene.bc.iter().zip(&sets.per_bc) {
        let target = if bc.fix.is_some() { &mut fixed } else { &mut moving };
        for &i in set {
            target.extend(node_piece[i as usize].iter().copied());
        }
    }
    moving.intersection(&fixed).next().is_some()
}
