//! Validation of a [`State`] against the machine-readable schema of its
//! version, `schemas/pfem-state-v1.json` to `-v5.json` (all embedded in the
//! binary; v2 differs from v1 in the meaning of `/provenance@history` only,
//! v3 from v2 in the shape of the tensors: `n x 4` rows `xx, xy, yx, yy`
//! instead of `n x 2 x 2`, v4 from v3 by the optional J2 history datasets,
//! v5 from v4 by the in-memory records of `/provenance@history` and the
//! optional datasets of `tool.keep_apart`).
//!
//! Checks, each reported with its path: root attributes and their values,
//! groups required by the file's stage, dataset dtype and shape (symbols such
//! as `N`, `M`, `T` must agree across datasets), finite values, indices in
//! range, unique ids, counter-clockwise triangles.

use std::collections::BTreeMap;

use serde_json::Value;

use super::tree::{Attr, Data, State};

pub const SCHEMA_V1: &str = include_str!("../../schemas/pfem-state-v1.json");
pub const SCHEMA_V2: &str = include_str!("../../schemas/pfem-state-v2.json");
pub const SCHEMA_V3: &str = include_str!("../../schemas/pfem-state-v3.json");
pub const SCHEMA_V4: &str = include_str!("../../schemas/pfem-state-v4.json");
pub const SCHEMA_V5: &str = include_str!("../../schemas/pfem-state-v5.json");

/// One problem found in a file.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Problem {
    pub path: String,
    pub what: String,
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path, self.what)
    }
}

/// The embedded schema of `version` (v5 for any but 1 to 4: [`State::read`]
/// refuses unknown versions before this), parsed once per process.
fn schema(version: Option<i64>) -> &'static Value {
    use std::sync::OnceLock;
    static V1: OnceLock<Value> = OnceLock::new();
    static V2: OnceLock<Value> = OnceLock::new();
    static V3: OnceLock<Value> = OnceLock::new();
    static V4: OnceLock<Value> = OnceLock::new();
    static V5: OnceLock<Value> = OnceLock::new();
    let (cell, text) = match version {
        Some(1) => (&V1, SCHEMA_V1),
        Some(2) => (&V2, SCHEMA_V2),
        Some(3) => (&V3, SCHEMA_V3),
        Some(4) => (&V4, SCHEMA_V4),
        _ => (&V5, SCHEMA_V5),
    };
    cell.get_or_init(|| serde_json::from_str(text).expect("embedded schema is valid JSON"))
}

/// The text of an attribute value in a message (no Rust debug syntax).
fn attr_text(a: &Attr) -> String {
    match a {
        Attr::Str(s) => format!("\"{s}\""),
        Attr::I64(v) => v.to_string(),
        Attr::F64(v) => v.to_string(),
        Attr::I64s(v) => format!("{v:?}"),
        Attr::F64s(v) => format!("{v:?}"),
    }
}

/// Stage order as in the schema; `None` for an unknown stage name.
pub fn stage_rank(stage: &str) -> Option<usize> {
    super::layout::Stage::parse(stage).map(super::layout::Stage::rank)
}

fn attr_type(a: &Attr) -> &'static str {
    match a {
        Attr::Str(_) => "str",
        Attr::I64(_) => "i64",
        Attr::F64(_) => "f64",
        Attr::I64s(_) => "i64[]",
        Attr::F64s(_) => "f64[]",
    }
}

fn check_attr(st: &State, group: &str, spec: &Value, out: &mut Vec<Problem>) {
    let name = spec["name"].as_str().unwrap_or("");
    let ty = spec["type"].as_str().unwrap_or("");
    let path = format!("{group}@{name}");
    match st.attr(group, name) {
        None => out.push(Problem {
            path,
            what: "missing attribute".into(),
        }),
        Some(a) => {
            let ok = attr_type(a) == ty || (ty == "f64" && matches!(a, Attr::I64(_)));
            if !ok {
                out.push(Problem {
                    path,
                    what: format!("attribute type {} (expected {ty})", attr_type(a)),
                });
                return;
            }
            if let Some(v) = spec.get("value") {
                let same = match (a, v) {
                    (Attr::Str(s), Value::String(e)) => s == e,
                    (Attr::I64(i), Value::Number(e)) => e.as_i64() == Some(*i),
                    _ => true,
                };
                if !same {
                    out.push(Problem {
                        path,
                        what: format!("value {}, expected {v}", attr_text(a)),
                    });
                }
            } else if let (Some(list), Attr::Str(s)) = (spec.get("one_of").and_then(Value::as_array), a) {
                if !list.iter().any(|e| e.as_str() == Some(s)) {
                    out.push(Problem {
                        path,
                        what: format!("'{s}' is not one of {}", Value::Array(list.clone())),
                    });
                }
            } else if let (Some(min), Attr::I64(i)) = (spec.get("min").and_then(Value::as_i64), a) {
                if *i < min {
                    out.push(Problem {
                        path,
                        what: format!("{i} is below the minimum {min}"),
                    });
                }
            }
        }
    }
}

fn dims_of(spec: &Value) -> Vec<Value> {
    spec["shape"].as_array().cloned().unwrap_or_default()
}

/// Bind or check the shape symbols of one dataset.
fn check_shape(
    path: &str,
    d: &Data,
    dims: &[Value],
    sym: &mut BTreeMap<String, usize>,
    out: &mut Vec<Problem>,
) -> bool {
    let shape = d.shape();
    let expect: Vec<String> = dims
        .iter()
        .map(|v| v.as_str().map(str::to_string).unwrap_or_else(|| v.to_string()))
        .collect();
    // An empty table may be stored as shape (0,) by tools that flatten it.
    if shape.len() != dims.len() && (shape != [0] || dims.is_empty()) {
        out.push(Problem {
            path: path.into(),
            what: format!("shape {shape:?}, expected [{}]", expect.join(", ")),
        });
        return false;
    }
    for (k, dim) in dims.iter().enumerate() {
        let have = shape.get(k).copied().unwrap_or(0);
        match dim {
            Value::Number(n) if shape != [0] && n.as_u64() != Some(have as u64) => {
                out.push(Problem {
                    path: path.into(),
                    what: format!("shape {shape:?}, expected [{}]", expect.join(", ")),
                });
                return false;
            }
            Value::String(s) if s == "S" => {}
            Value::String(s) => match sym.get(s) {
                Some(&n) if n != have => {
                    out.push(Problem {
                        path: path.into(),
                        what: format!("dimension {k} is {have} but {s} = {n} elsewhere in the file (shape {shape:?})"),
                    });
                    return false;
                }
                Some(_) => {}
                None => {
                    sym.insert(s.clone(), have);
                }
            },
            _ => {}
        }
    }
    true
}

fn check_values(st: &State, path: &str, d: &Data, spec: &Value, sym: &BTreeMap<String, usize>, out: &mut Vec<Problem>) {
    if spec["finite"].as_bool() == Some(true) {
        if let Data::F64(a) = d {
            if let Some((k, v)) = a.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                let row_len: usize = a.shape()[1..].iter().product::<usize>().max(1);
                out.push(Problem {
                    path: path.into(),
                    what: format!("non-finite value {v} at row {}", k / row_len),
                });
            }
        }
    }
    if let Some(s) = spec["index_into"].as_str() {
        if let (Data::I64(a), Some(&n)) = (d, sym.get(s)) {
            if let Some((k, v)) = a.iter().enumerate().find(|(_, &v)| v < 0 || v as usize >= n) {
                let row_len: usize = a.shape()[1..].iter().product::<usize>().max(1);
                out.push(Problem {
                    path: path.into(),
                    what: format!("row {}: index {v} outside 0..{n}", k / row_len),
                });
            }
        }
    }
    if spec["unique"].as_bool() == Some(true) {
        if let Data::I64(a) = d {
            let mut v: Vec<(i64, usize)> = a.iter().copied().zip(0..).collect();
            v.sort_unstable();
            if let Some(w) = v.windows(2).find(|w| w[0].0 == w[1].0) {
                out.push(Problem {
                    path: path.into(),
                    what: format!("id {} appears twice (rows {} and {})", w[0].0, w[0].1, w[1].1),
                });
            }
        }
    }
    if spec["ccw"].as_bool() == Some(true) {
        if let (Ok(x), Some(&n)) = (st.points("/particles/x"), sym.get("N")) {
            // Bounded by x's own length too: a file whose x has fewer rows than
            // N (a problem reported on its own) must not panic here.
            if let Ok(tris) = st.index_rows::<3>(path, n.min(x.len())) {
                if let Some((k, _)) = tris.iter().enumerate().find(|(_, t)| {
                    let [a, b, c] = t.map(|i| x[i as usize]);
                    crate::geometry::predicates::orient2d(a, b, c) <= 0.0
                }) {
                    out.push(Problem {
                        path: path.into(),
                        what: format!("triangle {k} is not counter-clockwise at /particles/x"),
                    });
                }
            }
        }
    }
}

/// Every problem of `st` against the schema of its version; empty when valid.
pub fn validate(st: &State) -> Vec<Problem> {
    let sc = schema(st.attr_i64("/", "schema_version"));
    let mut out = Vec::new();
    for a in sc["root_attributes"].as_array().unwrap() {
        check_attr(st, "/", a, &mut out);
    }
    let rank = st.attr_str("/", "stage").and_then(stage_rank);
    let mut sym: BTreeMap<String, usize> = BTreeMap::new();
    // Bind N first so that every index check has it.
    if let Some(d) = st.get("/particles/id") {
        sym.insert("N".into(), d.shape().first().copied().unwrap_or(0));
    }
    for g in sc["groups"].as_array().unwrap() {
        let gpath = g["path"].as_str().unwrap();
        let from = g["required_from"].as_str().and_then(stage_rank).unwrap_or(0);
        let required = g["optional"].as_bool() != Some(true) && rank.map(|r| r >= from).unwrap_or(false);
        let present =
            st.data.keys().any(|k| k.starts_with(&format!("{gpath}/"))) || st.attrs.keys().any(|(gp, _)| gp == gpath);
        if !required && !present {
            continue;
        }
        if required && !present {
            out.push(Problem {
                path: gpath.into(),
                what: format!(
                    "missing group (required from stage '{}')",
                    g["required_from"].as_str().unwrap_or("?")
                ),
            });
            continue;
        }
        for a in g["attributes"].as_array().into_iter().flatten() {
            if required || present {
                check_attr(st, gpath, a, &mut out);
            }
        }
        for ds in g["datasets"].as_array().into_iter().flatten() {
            let name = ds["name"].as_str().unwrap();
            let path = format!("{gpath}/{name}");
            let optional = ds["optional"].as_bool() == Some(true);
            match st.get(&path) {
                None if optional => {}
                None => out.push(Problem {
                    path,
                    what: "missing dataset".into(),
                }),
                Some(d) => {
                    let dtype = ds["dtype"].as_str().unwrap();
                    if d.dtype() != dtype {
                        out.push(Problem {
                            path,
                            what: format!("dtype {}, expected {dtype}", d.dtype()),
                        });
                        continue;
                    }
                    if check_shape(&path, d, &dims_of(ds), &mut sym, &mut out) {
                        check_values(st, &path, d, ds, &sym, &mut out);
                    }
                }
            }
        }
        if let Some(p) = g.get("pattern_datasets") {
            let prefix = format!("{gpath}/");
            for (path, d) in st.data.range(prefix.clone()..) {
                if !path.starts_with(&prefix) {
                    break;
                }
                let dtype = p["dtype"].as_str().unwrap();
                if d.dtype() != dtype {
                    out.push(Problem {
                        path: path.clone(),
                        what: format!("dtype {}, expected {dtype}", d.dtype()),
                    });
                } else if check_shape(path, d, &dims_of(p), &mut sym, &mut out) {
                    check_values(st, path, d, p, &sym, &mut out);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Mat2;

    fn minimal() -> State {
        let mut s = State::new();
        s.set_attr("/", "stage", Attr::Str("init".into()));
        s.set_attr("/", "step", Attr::I64(0));
        s.set_i64("/particles/id", &[0, 1, 2]);
        let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        s.set_points("/particles/X0", &p);
        s.set_points("/particles/x", &p);
        s.set_tensors("/particles/F", &[Mat2::identity(); 3]);
        s.set_i64("/sets/bc0", &[0, 1]);
        s.set_attr("/scene", "toml", Attr::Str(String::new()));
        for k in [
            "program",
            "git_commit",
            "command_line",
            "stage",
            "parameters",
            "input_hash",
            "data_hash",
            "history",
        ] {
            s.set_attr("/provenance", k, Attr::Str(String::new()));
        }
        s
    }

    #[test]
    fn minimal_init_state_is_valid() {
        assert_eq!(validate(&minimal()), vec![]);
    }

    #[test]
    fn each_defect_is_named() {
        let mut s = minimal();
        s.set_points("/particles/x", &[[0.0, 0.0], [f64::NAN, 0.0], [0.0, 1.0]]);
        let p = validate(&s);
        assert_eq!(p.len(), 1, "{p:?}");
        assert_eq!(p[0].path, "/particles/x");
        assert!(p[0].what.contains("row 1"));

        let mut s = minimal();
        s.set_points("/particles/X0", &[[0.0, 0.0], [1.0, 0.0]]);
        let p = validate(&s);
        assert!(p[0].what.contains("N = 3"), "{p:?}");

        let mut s = minimal();
        s.set_i64("/sets/bc0", &[0, 7]);
        assert!(validate(&s)[0].what.contains("index 7"));

        let mut s = minimal();
        s.set_attr("/", "stage", Attr::Str("mesh".into()));
        let p = validate(&s);
        assert!(
            p.iter()
                .any(|q| q.path == "/boundary" && q.what.contains("missing group")),
            "{p:?}"
        );
        assert!(p.iter().any(|q| q.path == "/mesh"), "{p:?}");

        let mut s = minimal();
        s.set_i64("/particles/id", &[0, 1, 1]);
        assert!(validate(&s)[0].what.contains("appears twice"));

        let mut s = minimal();
        s.set_f64("/particles/F", &[1.0, 2.0, 3.0]);
        assert!(validate(&s)[0].what.contains("shape"));
    }

    #[test]
    fn clockwise_triangle_is_rejected() {
        let mut s = minimal();
        s.set_attr("/", "stage", Attr::Str("detect".into()));
        s.set_index_rows("/boundary/segments", &[[0u32, 1]]);
        s.set_i64("/boundary/kind", &[1]);
        s.set_f64("/boundary/stretch", &[1.0]);
        s.set_f64("/boundary/continuum_stretch", &[1.0]);
        s.set(
            "/boundary/on_boundary",
            Data::U8(ndarray::ArrayD::zeros(ndarray::IxDyn(&[3]))),
        );
        for n in ["lost", "gained"] {
            s.set_index_rows::<2>(&format!("/boundary/{n}"), &[]);
            s.set_f64(&format!("/boundary/{n}_stretch"), &[]);
        }
        for (k, v) in [("alpha", 1.0), ("h_min", 1.0), ("r", 1.0)] {
            s.set_attr("/boundary", k, Attr::F64(v));
        }
        for k in ["h_min_mode", "method", "x_hash"] {
            s.set_attr("/boundary", k, Attr::Str(String::new()));
        }
        assert_eq!(validate(&s), vec![]);
        s.set_attr("/", "stage", Attr::Str("mesh".into()));
        s.set_index_rows("/mesh/triangles", &[[0u32, 2, 1]]);
        let p = validate(&s);
        assert!(
            p.iter()
                .any(|q| q.path == "/mesh/triangles" && q.what.contains("counter-clockwise")),
            "{p:?}"
        );
    }
}
