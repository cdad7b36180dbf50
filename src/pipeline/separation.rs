//! Separation analysis over a run (docs/method.md §6, paper Secs. 4–6).
//!
//! For every load step `n` (state file `step-n`, whose `/boundary` was
//! detected at the start of step `n` on the positions `xi` = `/solution/xi`
//! that ended step `n-1`):
//! - the segments lost since the previous boundary, each with its stretch
//!   `h/H` now and the step before, against the critical `2 alpha` (eq. 20),
//!   and its **cause**, decided on the geometry of the detection:
//!   `stretched` when `|h| > 2r` (no circle of radius `r` passes through the
//!   pair any more), otherwise `particle_in_circle` when each of the two
//!   circles through the pair (centres `m = (x_i + x_j)/2 ± d n`, eqs. 1–5)
//!   holds another particle strictly inside (eq. 6; all of them are named),
//!   otherwise `tie` (an exact tie decided by the tie rule of docs/method.md §2);
//! - the continuum prediction `sqrt(N . C N)`, `N = H/|H|`, `C = F^T F` from
//!   the mean nodal `F` of the pair (eqs. 21–25);
//! - the segments gained, flagged `interior` when neither particle was on the
//!   previous boundary (a new free surface inside the body);
//! - the largest `lambda_C` at the Gauss points against `4 alpha^2`.
//!
//! The first separation event of the run is the step of the first lost
//! segment; its entry is the lost segment with the largest stretch.
//!
//! Every lost segment counts, also the diagonal of a triangle with which the
//! step-1 alpha-complex fills a re-entrant corner of a particle lattice (a
//! "bevel": an L-shaped lattice of spacing `h` at `alpha = 1` gets one, with
//! a right angle at the corner particle). The step-1 alpha shape is the body
//! (docs/method.md §2), the bevel carries load, and its loss (here by the
//! corner particle entering the circles) is the same event as a tear at a
//! notch root. A geometric test on the step-1 complex (opposite angle
//! `>= 90` deg) also holds for the base of a single right-angled triangle,
//! which is the whole body; telling a fill from the intended outline needs
//! the outline, which only the user has: the warning belongs to `init`.

use std::collections::{BTreeSet, HashMap};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::geometry::alpha_shape::circle_centres;
use crate::state::layout::{boundary, gauss, particles, solution, Key, Stage};
use crate::state::{Data, State};
use crate::{Mat2, Point};

#[derive(Clone, Debug, Serialize)]
pub struct Lost {
    pub ids: [i64; 2],
    /// `h/H` at the detection that lost it.
    pub stretch: f64,
    /// `h/H` at the previous detection (when it was still a segment).
    pub stretch_before: f64,
    /// `|h|` and the circle diameter `2r` at the detection that lost it.
    pub length: f64,
    pub diameter: f64,
    /// `stretched` | `particle_in_circle` | `tie`.
    pub cause: &'static str,
    /// For `particle_in_circle`: every particle strictly inside either circle (ids, ascending).
    pub blocking_ids: Vec<i64>,
    /// The boundary was re-routed, not opened: both particles are still on
    /// this step's boundary and joined along it through blocking particles
    /// only (e.g. `i - k - j` for a particle `k` that came to lie in the
    /// circles). `None` otherwise.
    pub rerouted_via: Option<Vec<i64>>,
    /// The body closed over the segment: one of its particles is no longer
    /// on the boundary but in a triangle of this step's mesh (a concave
    /// notch of the surface filled by a new triangle). A lost segment that
    /// is neither re-routed nor covered is an **opening** (a tear, a crack,
    /// a piece coming off).
    pub covered: bool,
    pub continuum_stretch: f64,
    /// Midpoint of the pair at the detection, and in the reference configuration.
    pub midpoint: Point,
    pub midpoint_x0: Point,
}

impl Lost {
    /// Neither re-routed nor covered: the free surface opened here.
    pub fn is_opening(&self) -> bool {
        self.rerouted_via.is_none() && !self.covered
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Gained {
    pub ids: [i64; 2],
    pub stretch: f64,
    pub interior: bool,
    pub midpoint: Point,
    pub midpoint_x0: Point,
}

#[derive(Clone, Debug, Serialize)]
pub struct StepAnalysis {
    pub step: u32,
    pub t: f64,
    #[serde(rename = "max_lambda_C")]
    pub max_lambda_c: Option<f64>,
    pub max_segment_stretch: f64,
    pub lost: Vec<Lost>,
    pub gained: Vec<Gained>,
}

#[derive(Clone, Debug, Serialize)]
pub struct FirstEvent {
    pub step: u32,
    #[serde(flatten)]
    pub segment: Lost,
}

#[derive(Clone, Debug, Serialize)]
pub struct Analysis {
    pub alpha: f64,
    pub r: f64,
    pub critical_stretch: f64,
    #[serde(rename = "critical_lambda_C")]
    pub critical_lambda_c: f64,
    pub steps: Vec<StepAnalysis>,
    pub first_separation: Option<FirstEvent>,
    /// The first lost segment that is an opening (not re-routed through the
    /// particles in its circles, see [`Lost::rerouted_via`]): the first tear
    /// of the free surface. The same as `first_separation` unless the
    /// boundary was re-routed earlier.
    pub first_opening: Option<FirstEvent>,
    pub first_interior_segment: Option<(u32, Gained)>,
    /// The first segment gained in the run (the first of the first step that gains one).
    pub first_gained: Option<GainedEvent>,
    /// The step at which the body came apart: a run stopped before solving it
    /// (its detection is the run's last state), or the stage pipeline's solve
    /// found no mesh piece joining the loads (`/solution@came_apart = 1`).
    pub stopped_at: Option<u32>,
    /// The last step with a complete state (the output of `project`, or `init`).
    pub last_step: u32,
}

#[derive(Clone, Debug, Serialize)]
pub struct GainedEvent {
    pub step: u32,
    #[serde(flatten)]
    pub segment: Gained,
}

fn sub(a: Point, b: Point) -> Point {
    [a[0] - b[0], a[1] - b[1]]
}
fn norm(a: Point) -> f64 {
    (a[0] * a[0] + a[1] * a[1]).sqrt()
}

/// Uniform grid over points for "who is within r of m" queries.
struct Grid {
    cell: f64,
    map: HashMap<(i64, i64), Vec<u32>>,
}

impl Grid {
    fn new(x: &[Point], cell: f64) -> Self {
        let mut map: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
        for (k, p) in x.iter().enumerate() {
            map.entry(((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64))
                .or_default()
                .push(k as u32);
        }
        Grid { cell, map }
    }
    /// Every point strictly inside the circle (m, r), other than i, j, ascending.
    fn inside_all(&self, x: &[Point], m: Point, r: f64, i: usize, j: usize) -> Vec<usize> {
        let (cx, cy) = ((m[0] / self.cell).floor() as i64, (m[1] / self.cell).floor() as i64);
        // at most 2 for cell >= r; saturating, so that far-away or huge
        // coordinates (cells at the ends of i64) never overflow
        let k = ((r / self.cell).ceil() as i64).saturating_add(1);
        let mut out = Vec::new();
        for gx in cx.saturating_sub(k)..=cx.saturating_add(k) {
            for gy in cy.saturating_sub(k)..=cy.saturating_add(k) {
                for &p in self.map.get(&(gx, gy)).into_iter().flatten() {
                    let p = p as usize;
                    if p != i && p != j && norm(sub(x[p], m)) < r {
                        out.push(p);
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }

    /// Smallest index of a point strictly inside the circle (m, r), other than i, j.
    #[cfg(test)]
    fn inside(&self, x: &[Point], m: Point, r: f64, i: usize, j: usize) -> Option<usize> {
        self.inside_all(x, m, r, i, j).first().copied()
    }
}

fn key(a: i64, b: i64) -> (i64, i64) {
    (a.min(b), a.max(b))
}

/// The pairs of particle ids of `/boundary/lost` or `/boundary/gained`
/// (`M x 2` i64, or empty).
fn id_pairs(st: &State, key: Key<i64>) -> std::result::Result<Vec<[i64; 2]>, String> {
    match st.get(key.path) {
        None => Err(format!("{}: missing dataset", key.path)),
        Some(Data::I64(a)) if a.is_empty() => Ok(Vec::new()),
        Some(Data::I64(a)) if a.ndim() == 2 && a.shape()[1] == 2 => {
            let flat: Vec<i64> = a.iter().copied().collect();
            Ok(flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect())
        }
        Some(d) => Err(format!(
            "{}: expected M x 2 i64, found {:?} {}",
            key.path,
            d.shape(),
            d.dtype()
        )),
    }
}

/// The particle table of one state, checked: unique ids, and the row of each id.
struct Table {
    ids: Vec<i64>,
    row: HashMap<i64, usize>,
}

impl Table {
    fn of(st: &State) -> std::result::Result<Table, String> {
        let ids = st.field(particles::ID, 0)?;
        let mut row = HashMap::with_capacity(ids.len());
        for (k, &id) in ids.iter().enumerate() {
            if let Some(first) = row.insert(id, k) {
                return Err(format!(
                    "{}: particle id {id} appears twice (rows {first} and {k})",
                    particles::ID.path
                ));
            }
        }
        Ok(Table { ids, row })
    }
    fn len(&self) -> usize {
        self.ids.len()
    }
    /// The rows of a pair of ids read from row `k` of dataset `path`.
    fn rows(&self, pair: [i64; 2], path: &str, k: usize) -> std::result::Result<(usize, usize), String> {
        let row = |id: i64| {
            self.row
                .get(&id)
                .copied()
                .ok_or_else(|| format!("{path} row {k}: {id} is not a particle id of this step"))
        };
        Ok((row(pair[0])?, row(pair[1])?))
    }
}

/// `v` (a per-particle dataset at `path`) has one row per particle.
fn per_particle<T>(v: Vec<T>, path: &str, n: usize) -> std::result::Result<Vec<T>, String> {
    if v.len() == n {
        Ok(v)
    } else {
        Err(format!("{path}: {} rows, but {n} particles", v.len()))
    }
}

/// Analyse consecutive step states (`steps[k]` = state of step `k`, ascending,
/// step 0 = init may be included).
///
/// Never panics on inconsistent input (a foreign step, an edited dataset):
/// a step whose particles are not those of the step before (the positions
/// its boundary was detected on), an id in `/boundary/lost` or `gained`
/// that is no particle, segments out of range, datasets of the wrong length
/// or a non-positive `r` are each an input error (exit 2) naming the step
/// and the dataset.
pub fn analyse(steps: &[(u32, State)]) -> Result<Analysis> {
    let mut out = Vec::new();
    let (mut alpha, mut r_all) = (f64::NAN, f64::NAN);
    let mut prev: Option<(u32, &State)> = None;
    for (step, st) in steps {
        if *step == 0 || !st.has_key(boundary::SEGMENTS) {
            prev = Some((*step, st));
            continue;
        }
        out.push(analyse_step(*step, st, prev).map_err(|e| Error::Input(format!("step {step}: {e}")))?);
        alpha = st.attr_f64(boundary::GROUP, "alpha").unwrap_or(f64::NAN);
        r_all = st.attr_f64(boundary::GROUP, "r").unwrap_or(f64::NAN);
        prev = Some((*step, st));
    }
    let first_separation = out.iter().find(|s| !s.lost.is_empty()).map(|s| FirstEvent {
        step: s.step,
        segment: s
            .lost
            .iter()
            .max_by(|a, b| a.stretch.total_cmp(&b.stretch))
            .unwrap()
            .clone(),
    });
    let first_opening = out.iter().find_map(|s| {
        s.lost
            .iter()
            .filter(|l| l.is_opening())
            .max_by(|a, b| a.stretch.total_cmp(&b.stretch))
            .map(|l| FirstEvent {
                step: s.step,
                segment: l.clone(),
            })
    });
    let first_interior_segment = out
        .iter()
        .find_map(|s| s.gained.iter().find(|g| g.interior).map(|g| (s.step, g.clone())));
    let first_gained = out.iter().find_map(|s| {
        s.gained.first().map(|g| GainedEvent {
            step: s.step,
            segment: g.clone(),
        })
    });
    let stage_of = |st: &State| st.attr_str("/", "stage").and_then(Stage::parse);
    let stopped_at = steps
        .iter()
        .find(|(_, st)| stage_of(st) == Some(Stage::Detect) || st.attr_i64(solution::GROUP, "came_apart") == Some(1))
        .map(|(k, _)| *k);
    let last_step = steps
        .iter()
        .filter(|(_, st)| matches!(stage_of(st), Some(Stage::Project | Stage::Init)))
        .map(|(k, _)| *k)
        .max()
        .unwrap_or(0);
    Ok(Analysis {
        alpha,
        r: r_all,
        critical_stretch: 2.0 * alpha,
        critical_lambda_c: 4.0 * alpha * alpha,
        steps: out,
        first_separation,
        first_opening,
        first_interior_segment,
        first_gained,
        stopped_at,
        last_step,
    })
}

/// The particles `via` (in order from `pair[0]`) of a path from `pair[0]`
/// to `pair[1]` along the boundary `around` (neighbour lists of ids) whose
/// inner particles are all in `allowed` (the lost segment's blocking
/// particles), the shortest such path (breadth first, neighbours in
/// ascending id order); `None` when there is none or `allowed` is empty.
fn boundary_path_through(around: &HashMap<i64, Vec<i64>>, pair: [i64; 2], allowed: &[i64]) -> Option<Vec<i64>> {
    if allowed.is_empty() || !around.contains_key(&pair[0]) || !around.contains_key(&pair[1]) {
        return None;
    }
    let mut from: HashMap<i64, i64> = HashMap::new();
    let mut queue = std::collections::VecDeque::from([pair[0]]);
    while let Some(v) = queue.pop_front() {
        let mut next = around.get(&v).cloned().unwrap_or_default();
        next.sort_unstable();
        for w in next {
            if w == pair[1] && v != pair[0] {
                let mut path = vec![v];
                while let Some(&u) = from.get(path.last().unwrap()) {
                    if u == pair[0] {
                        break;
                    }
                    path.push(u);
                }
                path.reverse();
                return Some(path);
            }
            if w != pair[0] && !from.contains_key(&w) && allowed.binary_search(&w).is_ok() {
                from.insert(w, v);
                queue.push_back(w);
            }
        }
    }
    None
}

/// One step of [`analyse`]: `st` with its boundary, `prev` the state before it
/// (its step number and state), whose positions the boundary was detected on.
fn analyse_step(step: u32, st: &State, prev: Option<(u32, &State)>) -> std::result::Result<StepAnalysis, String> {
    let scene = super::loaded::scene_of(st).map_err(|e| e.to_string())?;
    let r = st.attr_f64(boundary::GROUP, "r").unwrap_or(f64::NAN);
    if !(r.is_finite() && r > 0.0) {
        return Err(format!("{}@r = {r}: not a positive number", boundary::GROUP));
    }
    let table = Table::of(st)?;
    let (ids, n) = (&table.ids, table.len());
    let x0 = per_particle(st.field(particles::X0, 0)?, particles::X0.path, n)?;
    // positions and F the boundary was detected on: those of the step before,
    // which must hold the same particles in the same rows
    let (xi, f_nodal): (Vec<Point>, Vec<Mat2>) = match prev {
        Some((k, p)) => {
            let theirs = p.field(particles::ID, 0)?;
            if theirs != *ids {
                let why = match theirs.iter().zip(ids).position(|(a, b)| a != b) {
                    Some(row) if theirs.len() == n => {
                        format!("row {row} is id {}, id {} in step {k}", ids[row], theirs[row])
                    }
                    _ => format!("{n} particles, {} in step {k}", theirs.len()),
                };
                return Err(format!(
                    "its particles differ from those of step {k} ({why}): a step of another run?"
                ));
            }
            let at = |path: &str| format!("{path} of step {k}");
            (
                per_particle(p.field(particles::X, 0)?, &at(particles::X.path), n)?,
                per_particle(p.field(particles::F, 0)?, &at(particles::F.path), n)?,
            )
        }
        None => (
            per_particle(st.field(solution::XI, 0)?, solution::XI.path, n)?,
            per_particle(st.field(particles::F, 0)?, particles::F.path, n)?,
        ),
    };
    // this step's boundary: segments in range, one stretch per segment
    let segments = st.field(boundary::SEGMENTS, n)?;
    let stretch = st.field(boundary::STRETCH, 0)?;
    if stretch.len() != segments.len() {
        return Err(format!(
            "{}: {} values, but {} segments",
            boundary::STRETCH.path,
            stretch.len(),
            segments.len()
        ));
    }
    let grid = Grid::new(&xi, r.max(1e-300));
    let stretch_now = |i: usize, j: usize| norm(sub(xi[i], xi[j])) / norm(sub(x0[i], x0[j]));
    let mid = |x: &[Point], i: usize, j: usize| [(x[i][0] + x[j][0]) / 2.0, (x[i][1] + x[j][1]) / 2.0];
    // the previous boundary (checked when that step was analysed; its rows are ours)
    let prev_stretch: HashMap<(i64, i64), f64> = match prev.filter(|(_, p)| p.has_key(boundary::SEGMENTS)) {
        Some((k, p)) => {
            let segs = p.field(boundary::SEGMENTS, n).map_err(|e| format!("{e} (step {k})"))?;
            let s = p.field(boundary::STRETCH, 0).map_err(|e| format!("{e} (step {k})"))?;
            segs.iter()
                .zip(s)
                .map(|(sg, v)| (key(ids[sg[0] as usize], ids[sg[1] as usize]), v))
                .collect()
        }
        None => HashMap::new(),
    };
    let prev_on: BTreeSet<i64> = prev_stretch.keys().flat_map(|&(a, b)| [a, b]).collect();
    // the particles in a triangle of this step's mesh (for covered losses)
    let mut in_mesh = vec![false; n];
    if st.has_key(crate::state::layout::mesh::TRIANGLES) {
        for t in st.field(crate::state::layout::mesh::TRIANGLES, n)? {
            for v in t {
                in_mesh[v as usize] = true;
            }
        }
    }
    // this step's boundary as neighbour lists of ids (for re-routed losses)
    let mut around: HashMap<i64, Vec<i64>> = HashMap::new();
    for sg in &segments {
        let (a, b) = (ids[sg[0] as usize], ids[sg[1] as usize]);
        around.entry(a).or_default().push(b);
        around.entry(b).or_default().push(a);
    }
    let mut lost = Vec::new();
    for (k, pair) in id_pairs(st, boundary::LOST)?.into_iter().enumerate() {
        let (i, j) = table.rows(pair, boundary::LOST.path, k)?;
        let length = norm(sub(xi[i], xi[j]));
        let (cause, blocking) = match circle_centres(xi[i], xi[j], r) {
            None => ("stretched", vec![]),
            Some(ms) => {
                let b: Vec<Vec<usize>> = ms.iter().map(|&m| grid.inside_all(&xi, m, r, i, j)).collect();
                if b.iter().all(|v| !v.is_empty()) {
                    let mut all: Vec<i64> = b.iter().flatten().map(|&k| ids[k]).collect();
                    all.sort_unstable();
                    all.dedup();
                    ("particle_in_circle", all)
                } else {
                    ("tie", vec![])
                }
            }
        };
        let h = nalgebra::Vector2::new(x0[i][0] - x0[j][0], x0[i][1] - x0[j][1]).normalize();
        let fm = (f_nodal[i] + f_nodal[j]) * 0.5;
        let rerouted_via = boundary_path_through(&around, pair, &blocking);
        let covered = [(i, pair[0]), (j, pair[1])]
            .iter()
            .any(|&(row, id)| in_mesh.get(row).copied().unwrap_or(false) && !around.contains_key(&id));
        lost.push(Lost {
            ids: pair,
            stretch: stretch_now(i, j),
            stretch_before: prev_stretch.get(&key(pair[0], pair[1])).copied().unwrap_or(f64::NAN),
            length,
            diameter: 2.0 * r,
            cause,
            blocking_ids: blocking,
            rerouted_via,
            covered,
            continuum_stretch: h.dot(&(fm.transpose() * fm * h)).sqrt(),
            midpoint: mid(&xi, i, j),
            midpoint_x0: mid(&x0, i, j),
        });
    }
    let mut gained = Vec::new();
    for (k, pair) in id_pairs(st, boundary::GAINED)?.into_iter().enumerate() {
        let (i, j) = table.rows(pair, boundary::GAINED.path, k)?;
        gained.push(Gained {
            ids: pair,
            stretch: stretch_now(i, j),
            interior: !prev_on.contains(&pair[0]) && !prev_on.contains(&pair[1]),
            midpoint: mid(&xi, i, j),
            midpoint_x0: mid(&x0, i, j),
        });
    }
    let max_lambda_c = st
        .field(gauss::EIG_C, 0)
        .ok()
        .map(|v| v.iter().step_by(2).copied().fold(f64::NAN, f64::max));
    Ok(StepAnalysis {
        step,
        t: step as f64 / scene.steps.count.max(1) as f64,
        max_lambda_c,
        max_segment_stretch: stretch.into_iter().fold(f64::NAN, f64::max),
        lost,
        gained,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Neighbour lists of a closed boundary through `ids` in order.
    fn ring(ids: &[i64]) -> HashMap<i64, Vec<i64>> {
        let mut around: HashMap<i64, Vec<i64>> = HashMap::new();
        for (k, &a) in ids.iter().enumerate() {
            let b = ids[(k + 1) % ids.len()];
            around.entry(a).or_default().push(b);
            around.entry(b).or_default().push(a);
        }
        around
    }

    /// A loss re-routed through the particles in its circles is told from an
    /// opening: the boundary 1-5-2-3-4 after losing (1, 2) with 5 in the
    /// circles is a re-route; through 5 and 6 as well; with 7 in the circles
    /// but not on the way from 1 to 2, or 2 no longer on the boundary (a
    /// piece came off), it is an opening; no blocking particles (stretched)
    /// is never a re-route.
    #[test]
    fn a_rerouted_boundary_is_not_an_opening() {
        assert_eq!(
            boundary_path_through(&ring(&[1, 5, 2, 3, 4]), [1, 2], &[5]),
            Some(vec![5])
        );
        assert_eq!(
            boundary_path_through(&ring(&[1, 5, 2, 3, 4]), [2, 1], &[5]),
            Some(vec![5])
        );
        assert_eq!(
            boundary_path_through(&ring(&[1, 6, 5, 2, 3, 4]), [1, 2], &[5, 6]),
            Some(vec![6, 5])
        );
        // the way from 1 to 2 leads through 3 and 4, which are not in the circles
        assert_eq!(boundary_path_through(&ring(&[1, 3, 4, 2, 7]), [1, 2], &[5]), None);
        assert_eq!(
            boundary_path_through(&ring(&[1, 3, 4, 2, 7]), [1, 2], &[7]),
            Some(vec![7])
        );
        assert_eq!(boundary_path_through(&ring(&[1, 3, 4, 8]), [1, 2], &[3]), None);
        assert_eq!(boundary_path_through(&ring(&[1, 5, 2, 3, 4]), [1, 2], &[]), None);
        // only part of the way through blocking particles
        assert_eq!(boundary_path_through(&ring(&[1, 5, 9, 2, 3, 4]), [1, 2], &[5]), None);
    }

    #[test]
    fn circle_centres_are_at_distance_r_from_both_points() {
        let (a, b) = ([0.3, -0.2], [1.1, 0.4]);
        for r in [0.5000001, 0.7, 3.0] {
            let ms = circle_centres(a, b, r).unwrap();
            for m in ms {
                assert!((norm(sub(m, a)) - r).abs() < 1e-12 && (norm(sub(m, b)) - r).abs() < 1e-12);
            }
        }
        assert!(circle_centres(a, b, 0.49).is_none());
    }

    use crate::pipeline::run::{run, RunOptions};
    use crate::pipeline::run_dir::read_steps;
    use crate::state::Attr;
    use crate::testing::{with_h5, Rng, SMALL_SCENE};
    use ndarray::{ArrayD, IxDyn};

    /// The states of a run of the small scene (`sets` on top), steps 0..=n
    /// (`pfem run` into a temporary folder, read back).
    fn small_run(n: u32, sets: &[&str]) -> Vec<(u32, State)> {
        run_of(SMALL_SCENE, n, sets)
    }

    /// The states of a run of the scene `text` (`sets` on top), steps 0..=n.
    fn run_of(text: &str, n: u32, sets: &[&str]) -> Vec<(u32, State)> {
        let dir = tempfile::tempdir().unwrap();
        let scene = dir.path().join("scene.toml");
        std::fs::write(&scene, text).unwrap();
        let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        sets.push(format!("steps.count={n}"));
        let opts = RunOptions {
            keep_stages: false,
            until: None,
            quiet: true,
            verbose: false,
        };
        with_h5(|| {
            run(&scene, &sets, &dir.path().join("run"), &opts).unwrap();
            read_steps(&dir.path().join("run")).unwrap()
        })
    }

    /// The reduced simple shear tears: every lost segment is re-routed along
    /// this step's boundary through its blocking particles, covered (a
    /// particle of it in a triangle and off the boundary), or an opening,
    /// checked against the step's own boundary and mesh; the first opening
    /// is an opening of its step.
    #[test]
    fn every_lost_segment_is_rerouted_covered_or_an_opening() {
        let text = include_str!("../../pipelines/simple-shear/scene.toml");
        let run = run_of(text, 12, &["particles.spacing=1.0", "alpha_shape.alpha=1.1"]);
        let a = analyse(&run).unwrap();
        let mut seen = [0usize; 3];
        for s in &a.steps {
            let st = &run.iter().find(|(k, _)| *k == s.step).unwrap().1;
            let ids = st.field(particles::ID, 0).unwrap();
            let n = ids.len();
            let segs: BTreeSet<(i64, i64)> = st
                .field(boundary::SEGMENTS, n)
                .unwrap()
                .iter()
                .map(|sg| key(ids[sg[0] as usize], ids[sg[1] as usize]))
                .collect();
            let on: BTreeSet<i64> = segs.iter().flat_map(|&(p, q)| [p, q]).collect();
            let tris = st.field(crate::state::layout::mesh::TRIANGLES, n).unwrap();
            let meshed: BTreeSet<i64> = tris.iter().flatten().map(|&v| ids[v as usize]).collect();
            for l in &s.lost {
                assert!(
                    !segs.contains(&key(l.ids[0], l.ids[1])),
                    "step {}: {:?} is still a segment",
                    s.step,
                    l.ids
                );
                if let Some(via) = &l.rerouted_via {
                    let mut way = vec![l.ids[0]];
                    way.extend(via);
                    way.push(l.ids[1]);
                    assert!(via.iter().all(|v| l.blocking_ids.contains(v)), "{l:?}");
                    assert!(
                        way.windows(2).all(|w| segs.contains(&key(w[0], w[1]))),
                        "step {}: {l:?}",
                        s.step
                    );
                    seen[0] += 1;
                } else if l.covered {
                    assert!(
                        l.ids.iter().any(|p| meshed.contains(p) && !on.contains(p)),
                        "step {}: {l:?}",
                        s.step
                    );
                    seen[1] += 1;
                } else {
                    assert!(l.is_opening());
                    seen[2] += 1;
                }
            }
        }
        eprintln!(
            "lost segments: re-routed {}, covered {}, openings {}",
            seen[0], seen[1], seen[2]
        );
        assert!(seen[2] > 0, "the reduced shear tears");
        let o = a.first_opening.as_ref().expect("a first opening");
        let step = a.steps.iter().find(|s| s.step == o.step).unwrap();
        assert!(step.lost.iter().any(|l| l.ids == o.segment.ids && l.is_opening()));
        assert!(a
            .steps
            .iter()
            .filter(|s| s.step < o.step)
            .all(|s| s.lost.iter().all(|l| !l.is_opening())));
    }

    fn pairs(v: &[[i64; 2]]) -> Data {
        let flat: Vec<i64> = v.iter().flatten().copied().collect();
        Data::I64(ArrayD::from_shape_vec(IxDyn(&[v.len(), 2]), flat).unwrap())
    }

    #[track_caller]
    fn input_error(steps: &[(u32, State)], needles: &[&str]) {
        match analyse(steps) {
            Err(Error::Input(m)) => {
                for n in needles {
                    assert!(m.contains(n), "{m:?} does not mention {n:?}");
                }
                assert!(!m.contains('\n'), "one line: {m:?}");
            }
            Err(e) => panic!("not an input error: {e}"),
            Ok(_) => panic!("analysed: {needles:?}"),
        }
    }

    #[test]
    fn inconsistent_steps_are_input_errors_naming_step_and_dataset() {
        let run = small_run(3, &[]);
        assert_eq!(analyse(&run).unwrap().steps.len(), 3);
        // a step of another run (more particles) in place of step 3
        let mut mixed = run.clone();
        mixed[3].1 = small_run(3, &["particles.width=5.0"]).remove(3).1;
        input_error(
            &mixed,
            &[
                "step 3: ",
                "particles differ from those of step 2",
                "(30 particles, 25 in step 2)",
            ],
        );
        // the same particles in other rows
        let mut swapped = run.clone();
        let mut ids = swapped[2].1.field(particles::ID, 0).unwrap();
        ids.swap(0, 1);
        swapped[2].1.set_i64(particles::ID.path, &ids);
        input_error(&swapped, &["step 2: ", "row 0 is id 1, id 0 in step 1"]);
        // an id that is no particle in /boundary/lost and /boundary/gained
        for key in [boundary::LOST, boundary::GAINED] {
            let mut edited = run.clone();
            edited[2].1.set(key.path, pairs(&[[3, 4], [99999, 0]]));
            input_error(&edited, &["step 2: ", key.path, "row 1: 99999 is not a particle id"]);
        }
        // a lost row of three ids
        let mut wide = run.clone();
        wide[2].1.set(
            boundary::LOST.path,
            Data::I64(ArrayD::from_shape_vec(IxDyn(&[1, 3]), vec![0, 1, 2]).unwrap()),
        );
        input_error(&wide, &["step 2: ", "/boundary/lost: expected M x 2 i64, found [1, 3]"]);
        // a segment out of range, and one stretch too few
        let mut out_of_range = run.clone();
        let mut segs = out_of_range[3].1.field(boundary::SEGMENTS, 25).unwrap();
        segs[1][1] = 25;
        out_of_range[3].1.set_index_rows(boundary::SEGMENTS.path, &segs);
        input_error(
            &out_of_range,
            &["step 3: ", "/boundary/segments: row 1: index 25 outside 0..25"],
        );
        let mut short = run.clone();
        let st = short[1].1.field(boundary::STRETCH, 0).unwrap();
        short[1].1.set_f64(boundary::STRETCH.path, &st[1..]);
        input_error(&short, &["step 1: ", "/boundary/stretch: 15 values, but 16 segments"]);
        // positions the boundary was detected on with a row too few
        let mut fewer = run.clone();
        let x = fewer[1].1.field(particles::X, 0).unwrap();
        fewer[1].1.set_points(particles::X.path, &x[1..]);
        input_error(
            &fewer,
            &["step 2: ", "/particles/x of step 1: 24 rows, but 25 particles"],
        );
        let mut no_r = run;
        no_r[2].1.set_attr(boundary::GROUP, "r", Attr::F64(f64::NAN));
        input_error(&no_r, &["step 2: ", "/boundary@r = NaN: not a positive number"]);
    }

    /// Random edits of every dataset and attribute `analyse` reads (lengths,
    /// shapes, ids, indices, values): it returns a result, never panics.
    #[test]
    fn analyse_never_panics_on_edited_steps() {
        let run = small_run(3, &[]);
        let mut rng = Rng(7);
        let mut errors = 0;
        for _ in 0..400 {
            let mut steps = run.clone();
            for _ in 0..1 + rng.below(3) {
                let k = rng.below(steps.len());
                let st = &mut steps[k].1;
                let n = rng.below(30);
                let id = |rng: &mut Rng| rng.below(30) as i64 - 2;
                let value = |rng: &mut Rng| *rng.pick(&[0.0, -1.0, 0.5, 1e300, f64::NAN, f64::INFINITY, 1e-310]);
                match rng.below(11) {
                    0 => st.set_i64(particles::ID.path, &(0..n).map(|_| id(&mut rng)).collect::<Vec<_>>()),
                    1 => st.set_points(particles::X0.path, &vec![[rng.s(), rng.s()]; n]),
                    2 => st.set_points(
                        particles::X.path,
                        &(0..n).map(|_| [value(&mut rng), rng.s()]).collect::<Vec<_>>(),
                    ),
                    3 => st.set(
                        particles::F.path,
                        Data::F64(ArrayD::from_shape_vec(IxDyn(&[n, 2, 2]), vec![value(&mut rng); 4 * n]).unwrap()),
                    ),
                    4 => {
                        let w = 1 + rng.below(3);
                        let v: Vec<i64> = (0..n * w).map(|_| id(&mut rng)).collect();
                        st.set(
                            boundary::SEGMENTS.path,
                            Data::I64(ArrayD::from_shape_vec(IxDyn(&[n, w]), v).unwrap()),
                        );
                    }
                    5 => st.set_f64(boundary::STRETCH.path, &vec![value(&mut rng); n]),
                    6 | 7 => {
                        let key = if rng.below(2) == 0 {
                            boundary::LOST
                        } else {
                            boundary::GAINED
                        };
                        let w = *rng.pick(&[2, 2, 2, 1, 3]);
                        let v: Vec<i64> = (0..n * w).map(|_| id(&mut rng)).collect();
                        st.set(key.path, Data::I64(ArrayD::from_shape_vec(IxDyn(&[n, w]), v).unwrap()));
                    }
                    8 => st.set_attr(boundary::GROUP, "r", Attr::F64(value(&mut rng))),
                    9 => st.set_points(solution::XI.path, &vec![[value(&mut rng), 0.0]; n]),
                    _ => {
                        let paths = [
                            particles::F.path,
                            boundary::LOST.path,
                            boundary::STRETCH.path,
                            gauss::EIG_C.path,
                        ];
                        let path = paths[rng.below(paths.len())];
                        st.remove_group(path)
                    }
                }
            }
            match analyse(&steps) {
                Ok(_) => {}
                Err(Error::Input(m)) => {
                    assert!(m.starts_with("step ") && !m.contains('\n'), "{m:?}");
                    errors += 1;
                }
                Err(e) => panic!("not an input error: {e}"),
            }
        }
        assert!(errors > 100, "the edits must mostly be caught: {errors}");
    }

    #[test]
    fn grid_query_matches_brute_force() {
        let mut s = 12345u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let x: Vec<Point> = (0..400).map(|_| [rnd() * 10.0, rnd() * 10.0]).collect();
        let g = Grid::new(&x, 0.7);
        for q in 0..50 {
            let m = [rnd() * 10.0, rnd() * 10.0];
            let r = 0.2 + rnd();
            let brute = (0..x.len())
                .filter(|&k| k != q && k != q + 1 && norm(sub(x[k], m)) < r)
                .min();
            assert_eq!(g.inside(&x, m, r, q, q + 1), brute);
        }
    }
}
