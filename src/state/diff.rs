//! `pfem diff`: compare two state files quantity by quantity.
//!
//! - Particles are matched by `/particles/id`, so a permuted file compares equal.
//! - Index tables (segments, triangles, sets, free particles) are translated to
//!   particle ids and compared as sets; triangles by their vertex cycle (an
//!   orientation-preserving rotation is the same triangle), segments as
//!   directed pairs (orientation is part of the data).
//! - Per-triangle arrays (`/gauss/*`, `/mesh/area`, ...) are compared on the
//!   triangles the two files share.
//! - Floating-point values differ when `|a - b| > atol + rtol * max(|a|, |b|)`;
//!   the defaults are `atol = 1e-12`, `rtol = 1e-9`, and `--tol PATH=ATOL,RTOL`
//!   sets them per dataset (or per floating-point attribute, `GROUP@NAME`); a
//!   `--tol` path that names nothing compared in either file is an error
//!   ([`unknown_tolerances`]). Attributes of `/provenance` and the `/VTKHDF`
//!   view are not compared.
//! - Files of different schema versions are compared in the current layout:
//!   tensors stored `n x 2 x 2` (v1, v2) are read as the `n x 4` rows of v3
//!   ([`State::upgrade_tensors`], the same values), and `/@schema_version`
//!   is reported (`same`, with both versions) but is no difference: a v2 and
//!   a v3 file of the same state compare equal.
//! - Both inputs must be valid states (the schema check of `pfem validate`,
//!   without the data hash): the caller checks, so that e.g. a duplicate
//!   particle id is refused instead of being reported as differences.

use std::collections::{BTreeMap, BTreeSet, HashMap};

use super::tree::{Attr, Data, State, UNHASHED_GROUPS};

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Tol {
    pub atol: f64,
    pub rtol: f64,
}

impl Default for Tol {
    fn default() -> Self {
        Tol {
            atol: 1e-12,
            rtol: 1e-9,
        }
    }
}

/// The comparison of one quantity.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Entry {
    pub path: String,
    pub same: bool,
    /// What differs, in words (counts, shapes, or the worst value).
    pub summary: String,
    pub max_abs: f64,
    pub max_rel: f64,
    /// Where the worst difference is (particle id, triangle ids, row).
    pub worst_at: String,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    pub same: bool,
    pub entries: Vec<Entry>,
}

/// `st` in the current layout: itself, or a copy with its `n x 2 x 2`
/// tensors as `n x 4` rows.
fn current_layout(st: &State) -> std::borrow::Cow<'_, State> {
    let old = st
        .data
        .values()
        .any(|d| matches!(d, Data::F64(a) if a.ndim() == 3 && a.shape()[1..] == [2, 2]));
    if old {
        let mut c = st.clone();
        c.upgrade_tensors();
        std::borrow::Cow::Owned(c)
    } else {
        std::borrow::Cow::Borrowed(st)
    }
}

fn skip(path: &str) -> bool {
    UNHASHED_GROUPS
        .iter()
        .any(|g| path == *g || path.starts_with(&format!("{g}/")))
}

/// Datasets whose integer values are row indices into `/particles`.
fn is_index_table(path: &str) -> bool {
    matches!(
        path,
        "/boundary/segments" | "/mesh/triangles" | "/mesh/free" | "/mesh/dangling" | "/transfer/triangles"
    ) || path.starts_with("/sets/")
}

/// Datasets that hold particle ids (compared as sets of rows).
fn is_id_table(path: &str) -> bool {
    matches!(path, "/boundary/lost" | "/boundary/gained")
}

struct Side<'a> {
    st: &'a State,
    ids: Vec<i64>,
    /// canonical triangle (ids) -> row
    tri_row: HashMap<Vec<i64>, usize>,
    tris: Vec<Vec<i64>>,
}

fn canon_cycle(mut v: Vec<i64>) -> Vec<i64> {
    if let Some(k) = v.iter().enumerate().min_by_key(|(_, x)| **x).map(|(k, _)| k) {
        v.rotate_left(k);
    }
    v
}

impl<'a> Side<'a> {
    fn new(st: &'a State) -> Self {
        let ids = st.i64s("/particles/id").unwrap_or_default();
        let mut tris = Vec::new();
        let mut tri_row = HashMap::new();
        if let Ok(t) = st.index_rows::<3>("/mesh/triangles", ids.len()) {
            for (r, tri) in t.iter().enumerate() {
                let c = canon_cycle(tri.iter().map(|&i| ids[i as usize]).collect());
                tri_row.insert(c.clone(), r);
                tris.push(c);
            }
        }
        Side { st, ids, tri_row, tris }
    }
    fn n(&self) -> usize {
        self.ids.len()
    }
    /// Rows of an index table as sets of id tuples.
    fn id_rows(&self, path: &str) -> Option<BTreeSet<Vec<i64>>> {
        let d = self.st.get(path)?;
        let Data::I64(a) = d else { return None };
        let k: usize = a.shape()[1..].iter().product::<usize>().max(1);
        let vals: Vec<i64> = a.iter().copied().collect();
        let mut out = BTreeSet::new();
        for row in vals.chunks(k) {
            let mapped: Vec<i64> = if is_id_table(path) {
                row.to_vec()
            } else {
                row.iter()
                    .map(|&i| *self.ids.get(i as usize).unwrap_or(&i64::MIN))
                    .collect()
            };
            out.insert(if path.ends_with("/triangles") {
                canon_cycle(mapped)
            } else {
                mapped
            });
        }
        Some(out)
    }
}

fn fmt_row(v: &[i64]) -> String {
    v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",")
}

fn compare_values(path: &str, a: &[f64], b: &[f64], tol: Tol, label: &dyn Fn(usize) -> String) -> Entry {
    let mut worst = (0.0f64, 0.0f64, usize::MAX, false);
    for (k, (&x, &y)) in a.iter().zip(b).enumerate() {
        let bad_nan = x.is_nan() != y.is_nan();
        let abs = if x == y || (x.is_nan() && y.is_nan()) {
            0.0
        } else {
            (x - y).abs()
        };
        let rel = if abs == 0.0 { 0.0 } else { abs / x.abs().max(y.abs()) };
        let fails = bad_nan || abs > tol.atol + tol.rtol * x.abs().max(y.abs());
        let worse = (fails && !worst.3) || (fails == worst.3 && (abs > worst.0 || abs.is_nan()));
        if worse || worst.2 == usize::MAX {
            worst = (abs, rel, k, fails);
        }
    }
    let same = !worst.3;
    let at = if worst.2 == usize::MAX {
        String::new()
    } else {
        label(worst.2)
    };
    let summary = if a.is_empty() {
        "empty".into()
    } else if same {
        format!(
            "equal within atol {:e}, rtol {:e} (max |diff| {:e})",
            tol.atol, tol.rtol, worst.0
        )
    } else {
        format!(
            "max |diff| {:e} (relative {:e}) at {at}: {} vs {}",
            worst.0, worst.1, a[worst.2], b[worst.2]
        )
    };
    Entry {
        path: path.into(),
        same,
        summary,
        max_abs: worst.0,
        max_rel: worst.1,
        worst_at: at,
    }
}

fn entry(path: &str, same: bool, summary: String) -> Entry {
    Entry {
        path: path.into(),
        same,
        summary,
        max_abs: 0.0,
        max_rel: 0.0,
        worst_at: String::new(),
    }
}

/// The `--tol` paths of `tols` that name no quantity `diff` compares in
/// either file (a dataset, or a floating-point attribute `GROUP@NAME`), each
/// with the closest such path when one is close (a did-you-mean). Paths of
/// `/provenance` and the `/VTKHDF` view are never compared, so they are
/// unknown here too.
pub fn unknown_tolerances(a: &State, b: &State, tols: &BTreeMap<String, Tol>) -> Vec<(String, Option<String>)> {
    let mut known: BTreeSet<String> = BTreeSet::new();
    for st in [a, b] {
        known.extend(st.data.keys().filter(|p| !skip(p)).cloned());
        known.extend(
            st.attrs
                .iter()
                .filter(|((g, _), v)| !skip(g) && g != "/VTKHDF" && matches!(v, Attr::F64(_)))
                .map(|((g, n), _)| format!("{g}@{n}")),
        );
    }
    tols.keys()
        .filter(|p| !known.contains(*p))
        .map(|p| (p.clone(), closest(p, &known)))
        .collect()
}

/// The candidate closest to `word` in edit distance, when it is close
/// (at most a third of the word's length, at least 2 edits allowed).
fn closest(word: &str, candidates: &BTreeSet<String>) -> Option<String> {
    let limit = (word.chars().count() / 3).max(2);
    candidates
        .iter()
        .map(|c| (edit_distance(word, c), c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c.clone())
}

/// Levenshtein distance (insertions, deletions, substitutions) by characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != *cb)).min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// Compare `a` and `b`. `tols` maps dataset paths (and `GROUP@NAME` of
/// floating-point attributes) to tolerances.
pub fn diff(a: &State, b: &State, default: Tol, tols: &BTreeMap<String, Tol>) -> Report {
    let (a, b) = (&*current_layout(a), &*current_layout(b));
    let sa = Side::new(a);
    let sb = Side::new(b);
    let mut entries = Vec::new();
    let version = |s: &State| s.attr("/", "schema_version").cloned();
    if version(a) != version(b) {
        let v = |s: &State| match version(s) {
            Some(Attr::I64(k)) => k.to_string(),
            other => format!("{other:?}"),
        };
        entries.push(entry(
            "/@schema_version",
            true,
            format!(
                "versions {} and {}: not a difference of the data (compared in the current layout)",
                v(a),
                v(b)
            ),
        ));
    }

    // Particle matching by id.
    let pos_b: HashMap<i64, usize> = sb.ids.iter().enumerate().map(|(k, &id)| (id, k)).collect();
    let ids_a: BTreeSet<i64> = sa.ids.iter().copied().collect();
    let ids_b: BTreeSet<i64> = sb.ids.iter().copied().collect();
    if ids_a != ids_b {
        let only_a = ids_a.difference(&ids_b).count();
        let only_b = ids_b.difference(&ids_a).count();
        let first = ids_a.symmetric_difference(&ids_b).next().copied().unwrap_or(-1);
        entries.push(entry(
            "/particles/id",
            false,
            format!("{only_a} ids only in A, {only_b} only in B (first: {first})"),
        ));
    }
    let common: Vec<(usize, usize, i64)> = sa
        .ids
        .iter()
        .enumerate()
        .filter_map(|(ka, id)| pos_b.get(id).map(|&kb| (ka, kb, *id)))
        .collect();
    let common_tris: Vec<(usize, usize, &Vec<i64>)> = sa
        .tris
        .iter()
        .enumerate()
        .filter_map(|(ra, t)| sb.tri_row.get(t).map(|&rb| (ra, rb, t)))
        .collect();

    let paths: BTreeSet<&String> = a.data.keys().chain(b.data.keys()).collect();
    for path in paths {
        if skip(path) || path == "/particles/id" {
            continue;
        }
        let (da, db) = match (a.get(path), b.get(path)) {
            (Some(x), Some(y)) => (x, y),
            (Some(_), None) => {
                entries.push(entry(path, false, "only in A".into()));
                continue;
            }
            (None, _) => {
                entries.push(entry(path, false, "only in B".into()));
                continue;
            }
        };
        let tol = *tols.get(path.as_str()).unwrap_or(&default);
        if is_index_table(path) || is_id_table(path) {
            let (ra, rb) = (
                sa.id_rows(path).unwrap_or_default(),
                sb.id_rows(path).unwrap_or_default(),
            );
            if ra == rb {
                entries.push(entry(
                    path,
                    true,
                    format!("same {} rows (as sets of particle ids)", ra.len()),
                ));
            } else {
                let oa: Vec<_> = ra.difference(&rb).collect();
                let ob: Vec<_> = rb.difference(&ra).collect();
                let first = oa.first().or(ob.first()).map(|v| fmt_row(v)).unwrap_or_default();
                let mut e = entry(
                    path,
                    false,
                    format!(
                        "{} rows only in A, {} only in B (first: ids {first})",
                        oa.len(),
                        ob.len()
                    ),
                );
                e.worst_at = format!("ids {first}");
                entries.push(e);
            }
            continue;
        }
        let row_len = |d: &Data| d.shape()[1..].iter().product::<usize>().max(1);
        if da.shape()[1..] != db.shape()[1..] {
            entries.push(entry(
                path,
                false,
                format!("shape {:?} vs {:?}", da.shape(), db.shape()),
            ));
            continue;
        }
        let (va, vb) = (da.to_f64_vec(), db.to_f64_vec());
        let k = row_len(da);
        let lead = da.shape().first().copied().unwrap_or(0);
        let per_particle = lead == sa.n()
            && db.shape().first() == Some(&sb.n())
            && !path.starts_with("/gauss")
            && !path.starts_with("/mesh");
        let per_tri = !sa.tris.is_empty()
            && lead == sa.tris.len()
            && db.shape().first() == Some(&sb.tris.len())
            && (path.starts_with("/gauss") || path.starts_with("/mesh"));
        let e = if per_particle {
            let (mut xa, mut xb, mut lab) = (Vec::new(), Vec::new(), Vec::new());
            for &(ka, kb, id) in &common {
                xa.extend_from_slice(&va[ka * k..(ka + 1) * k]);
                xb.extend_from_slice(&vb[kb * k..(kb + 1) * k]);
                lab.push(id);
            }
            compare_values(path, &xa, &xb, tol, &|i| {
                format!("particle id {} component {}", lab[i / k], i % k)
            })
        } else if per_tri {
            let (mut xa, mut xb, mut lab) = (Vec::new(), Vec::new(), Vec::new());
            for &(ra, rb, t) in &common_tris {
                xa.extend_from_slice(&va[ra * k..(ra + 1) * k]);
                xb.extend_from_slice(&vb[rb * k..(rb + 1) * k]);
                lab.push(t);
            }
            let mut e = compare_values(path, &xa, &xb, tol, &|i| {
                format!("triangle ids ({}) component {}", fmt_row(lab[i / k]), i % k)
            });
            if common_tris.len() != sa.tris.len() || common_tris.len() != sb.tris.len() {
                e.summary = format!("{} (on the {} shared triangles)", e.summary, common_tris.len());
            }
            e
        } else if da.shape() != db.shape() {
            entry(path, false, format!("shape {:?} vs {:?}", da.shape(), db.shape()))
        } else {
            compare_values(path, &va, &vb, tol, &|i| format!("row {} component {}", i / k, i % k))
        };
        entries.push(e);
    }

    let keys: BTreeSet<&(String, String)> = a.attrs.keys().chain(b.attrs.keys()).collect();
    for key in keys {
        if skip(&key.0) || key.0 == "/VTKHDF" || (key.0 == "/" && key.1 == "schema_version") {
            continue;
        }
        let path = format!("{}@{}", key.0, key.1);
        let e = match (a.attrs.get(key), b.attrs.get(key)) {
            (Some(Attr::F64(x)), Some(Attr::F64(y))) => {
                let tol = *tols.get(&path).unwrap_or(&default);
                compare_values(&path, &[*x], &[*y], tol, &|_| path.clone())
            }
            (Some(x), Some(y)) if x == y => continue,
            (Some(Attr::Str(x)), Some(Attr::Str(y))) if path == "/scene@toml" => {
                let line = x
                    .lines()
                    .zip(y.lines())
                    .find(|(p, q)| p != q)
                    .map(|(p, q)| format!("'{p}' vs '{q}'"))
                    .unwrap_or_else(|| "lengths differ".into());
                entry(&path, false, format!("scene differs: {line}"))
            }
            (Some(x), Some(y)) => entry(&path, false, format!("{x:?} vs {y:?}")),
            (Some(_), None) => entry(&path, false, "only in A".into()),
            (None, _) => entry(&path, false, "only in B".into()),
        };
        entries.push(e);
    }
    let same = entries.iter().all(|e| e.same);
    Report { same, entries }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::SCHEMA_VERSION;
    use crate::Mat2;

    fn st(order: &[usize]) -> State {
        let ids = [10i64, 11, 12, 13];
        let x = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let mut s = State::new();
        s.set_i64("/particles/id", &order.iter().map(|&k| ids[k]).collect::<Vec<_>>());
        s.set_points("/particles/x", &order.iter().map(|&k| x[k]).collect::<Vec<_>>());
        s.set_tensors("/particles/F", &[Mat2::identity(); 4]);
        // triangles (10,11,12) and (10,12,13) in the local row order
        let pos = |id: i64| order.iter().position(|&k| ids[k] == id).unwrap() as u32;
        s.set_index_rows(
            "/mesh/triangles",
            &[[pos(11), pos(12), pos(10)], [pos(10), pos(12), pos(13)]],
        );
        s.set_f64("/mesh/area", &[0.5, 0.25]);
        s
    }

    #[test]
    fn permuted_particles_compare_equal() {
        let r = diff(&st(&[0, 1, 2, 3]), &st(&[3, 1, 0, 2]), Tol::default(), &BTreeMap::new());
        assert!(r.same, "{:#?}", r.entries);
    }

    #[test]
    fn worst_difference_is_located_by_id() {
        let a = st(&[0, 1, 2, 3]);
        let mut b = st(&[2, 3, 0, 1]);
        let mut x = b.points("/particles/x").unwrap();
        x[1][1] += 1e-3; // row 1 of b is id 13
        b.set_points("/particles/x", &x);
        let r = diff(&a, &b, Tol::default(), &BTreeMap::new());
        assert!(!r.same);
        let e = r.entries.iter().find(|e| e.path == "/particles/x").unwrap();
        assert!(e.worst_at.contains("particle id 13 component 1"), "{e:?}");
        assert!((e.max_abs - 1e-3).abs() < 1e-12);
        let loose: BTreeMap<_, _> = [("/particles/x".to_string(), Tol { atol: 1e-2, rtol: 0.0 })].into();
        assert!(diff(&a, &b, Tol::default(), &loose).same);
    }

    #[test]
    fn tolerance_paths_must_name_a_compared_quantity() {
        let a = st(&[0, 1, 2, 3]);
        let mut b = a.clone();
        b.set_attr("/solution", "energy", Attr::F64(1.0));
        let tols: BTreeMap<_, _> = [
            ("/particles/x".to_string(), Tol::default()),
            ("/solution@energy".to_string(), Tol::default()),
            ("/particles/xx".to_string(), Tol::default()),
            ("/typo".to_string(), Tol::default()),
        ]
        .into();
        let u = unknown_tolerances(&a, &b, &tols);
        assert_eq!(
            u,
            vec![
                ("/particles/xx".to_string(), Some("/particles/x".to_string())),
                ("/typo".to_string(), None)
            ]
        );
    }

    #[test]
    fn a_v2_and_a_v3_file_of_the_same_state_compare_equal() {
        let v3 = st(&[0, 1, 2, 3]);
        let f = [
            Mat2::new(1.0, 0.5, -0.25, 2.0),
            Mat2::identity(),
            Mat2::new(3.0, 0.0, 1.0, 1.0),
            Mat2::identity(),
        ];
        let mut v3 = v3;
        v3.set_tensors("/particles/F", &f);
        // The same state as version 2 wrote it: F as n x 2 x 2, permuted rows.
        let mut v2 = st(&[3, 1, 0, 2]);
        let rows: Vec<f64> = [3usize, 1, 0, 2]
            .iter()
            .flat_map(|&k| [f[k][(0, 0)], f[k][(0, 1)], f[k][(1, 0)], f[k][(1, 1)]])
            .collect();
        v2.set(
            "/particles/F",
            Data::F64(ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&[4, 2, 2]), rows).unwrap()),
        );
        v2.set_attr("/", "schema_version", Attr::I64(2));
        let exact = Tol { atol: 0.0, rtol: 0.0 };
        let r = diff(&v2, &v3, exact, &BTreeMap::new());
        assert!(r.same, "{:#?}", r.entries);
        let e = r.entries.iter().find(|e| e.path == "/@schema_version").unwrap();
        assert!(e.summary.contains(&format!("versions 2 and {SCHEMA_VERSION}")), "{e:?}");
        // ... and a changed component of one tensor is found, by particle id.
        let mut w = v3.clone();
        let mut g = f;
        g[0][(1, 0)] = -0.5;
        w.set_tensors("/particles/F", &g);
        let r = diff(&v2, &w, exact, &BTreeMap::new());
        let e = r.entries.iter().find(|e| e.path == "/particles/F").unwrap();
        assert!(!e.same && e.worst_at == "particle id 10 component 2", "{e:?}");
    }

    #[test]
    fn different_triangles_are_reported_as_sets() {
        let a = st(&[0, 1, 2, 3]);
        let mut b = a.clone();
        b.set_index_rows("/mesh/triangles", &[[0u32, 1, 3], [1, 2, 3]]);
        let r = diff(&a, &b, Tol::default(), &BTreeMap::new());
        let e = r.entries.iter().find(|e| e.path == "/mesh/triangles").unwrap();
        assert!(!e.same && e.summary.contains("2 rows only in A"), "{e:?}");
    }
}
