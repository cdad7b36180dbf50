//! The in-memory state: a tree of named arrays ([`Data`]) and attributes
//! ([`Attr`]) in sorted maps, so that writing, hashing and diffing are
//! deterministic, with the typed accessors the stages use and the data hash.
//! Reading and writing files is [`super`]'s (through `h5`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ndarray::{ArrayD, IxDyn};
use sha2::{Digest, Sha256};

use crate::{Mat2, Point};

/// Layout identifier stored in the root attribute `schema`.
pub const SCHEMA_NAME: &str = "pfem-state";
/// Major schema version this program writes.
pub const SCHEMA_VERSION: i64 = 5;
/// Major schema versions this program reads (`schemas/pfem-state-v<k>.json`).
pub const SCHEMA_VERSIONS_READ: [i64; 5] = [1, 2, 3, 4, 5];
/// Layout identifier of an archive of a run (`pfem archive`).
pub const ARCHIVE_SCHEMA_NAME: &str = "pfem-archive";
/// Groups that are not part of the content hash: provenance describes the
/// data, `VTKHDF` is a view derived from it.
pub const UNHASHED_GROUPS: [&str; 2] = ["/provenance", "/VTKHDF"];

/// One array of the state.
#[derive(Clone, Debug, PartialEq)]
pub enum Data {
    F64(ArrayD<f64>),
    I64(ArrayD<i64>),
    U8(ArrayD<u8>),
}

impl Data {
    pub fn shape(&self) -> &[usize] {
        match self {
            Data::F64(a) => a.shape(),
            Data::I64(a) => a.shape(),
            Data::U8(a) => a.shape(),
        }
    }
    pub fn dtype(&self) -> &'static str {
        match self {
            Data::F64(_) => "f64",
            Data::I64(_) => "i64",
            Data::U8(_) => "u8",
        }
    }
    /// Values as f64 (integers converted exactly up to 2^53), in row-major order.
    pub fn to_f64_vec(&self) -> Vec<f64> {
        match self {
            Data::F64(a) => a.iter().copied().collect(),
            Data::I64(a) => a.iter().map(|&v| v as f64).collect(),
            Data::U8(a) => a.iter().map(|&v| v as f64).collect(),
        }
    }
    fn hash_into(&self, h: &mut Sha256) {
        h.update(self.dtype().as_bytes());
        for &d in self.shape() {
            h.update((d as u64).to_le_bytes());
        }
        match self {
            Data::F64(a) => hash_le(h, a.iter().map(|v| v.to_bits().to_le_bytes())),
            Data::I64(a) => hash_le(h, a.iter().map(|v| v.to_le_bytes())),
            Data::U8(a) => match a.as_slice() {
                Some(s) => h.update(s),
                None => a.iter().for_each(|v| h.update([*v])),
            },
        }
    }
}

/// Feed the little-endian bytes of `values` to `h` in blocks of 8 KiB: the
/// same byte stream as one `update` per value (so the same digest), without
/// the per-call cost of hashing 8 bytes at a time (`benches/state_io.rs`
/// times both on a step file).
fn hash_le(h: &mut Sha256, values: impl Iterator<Item = [u8; 8]>) {
    let mut buf = [0u8; 8192];
    let mut n = 0;
    for v in values {
        buf[n..n + 8].copy_from_slice(&v);
        n += 8;
        if n == buf.len() {
            h.update(buf);
            n = 0;
        }
    }
    h.update(&buf[..n]);
}

/// One attribute of a group (or of the root).
#[derive(Clone, Debug, PartialEq)]
pub enum Attr {
    Str(String),
    I64(i64),
    F64(f64),
    I64s(Vec<i64>),
    F64s(Vec<f64>),
}

impl Attr {
    fn hash_into(&self, h: &mut Sha256) {
        match self {
            Attr::Str(s) => {
                h.update(b"s");
                h.update((s.len() as u64).to_le_bytes());
                h.update(s.as_bytes());
            }
            Attr::I64(v) => {
                h.update(b"i");
                h.update(v.to_le_bytes());
            }
            Attr::F64(v) => {
                h.update(b"f");
                h.update(v.to_bits().to_le_bytes());
            }
            Attr::I64s(v) => {
                h.update(b"I");
                h.update((v.len() as u64).to_le_bytes());
                v.iter().for_each(|x| h.update(x.to_le_bytes()));
            }
            Attr::F64s(v) => {
                h.update(b"F");
                h.update((v.len() as u64).to_le_bytes());
                v.iter().for_each(|x| h.update(x.to_bits().to_le_bytes()));
            }
        }
    }
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Attr::Str(s) => Some(s),
            _ => None,
        }
    }
    pub fn as_i64(&self) -> Option<i64> {
        match self {
            Attr::I64(v) => Some(*v),
            _ => None,
        }
    }
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Attr::F64(v) => Some(*v),
            Attr::I64(v) => Some(*v as f64),
            _ => None,
        }
    }
}

/// Errors of reading, checking and writing state files. Each names the file
/// and, where there is one, the path inside it.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    #[error("{file}: no such file")]
    Missing { file: PathBuf },
    #[error("{file}: not an HDF5 file (or truncated): {reason}")]
    NotHdf5 { file: PathBuf, reason: String },
    #[error("{file}: {}", not_pfem(file, found.as_deref()))]
    NotPfem { file: PathBuf, found: Option<String> },
    #[error("{file}: not a regular file")]
    NotRegular { file: PathBuf },
    #[error("{file}: schema version {found} is not supported by this pfem (reads versions 1 to 5); upgrade pfem or re-run `pfem init` on the scene")]
    UnknownVersion { file: PathBuf, found: i64 },
    #[error("{file}: {path}: {what}")]
    Invalid { file: PathBuf, path: String, what: String },
    #[error("{file}: {what}")]
    Io { file: PathBuf, what: String },
    #[error("{file}: in use by another program (HDF5 file lock): {reason}")]
    InUse { file: PathBuf, reason: String },
}

/// Why a file with root attribute `schema` = `found` is not a state.
fn not_pfem(file: &Path, found: Option<&str>) -> String {
    match found {
        Some(ARCHIVE_SCHEMA_NAME) => format!(
            "is a pfem archive, not a state file: use `pfem extract {} --step N -o FILE` for one of its steps",
            file.display()
        ),
        Some(s) => format!("not a pfem state file (root attribute 'schema' is \"{s}\", expected \"{SCHEMA_NAME}\")"),
        None => format!("not a pfem state file (no root attribute 'schema'; expected \"{SCHEMA_NAME}\")"),
    }
}

/// The whole state file in memory.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct State {
    /// Datasets by absolute path, e.g. `/particles/x`.
    pub data: BTreeMap<String, Data>,
    /// Attributes by (group path, name); the root group is `/`.
    pub attrs: BTreeMap<(String, String), Attr>,
}

fn is_hashed(path: &str) -> bool {
    !UNHASHED_GROUPS
        .iter()
        .any(|g| path == *g || path.starts_with(&format!("{g}/")))
}

impl State {
    pub fn new() -> Self {
        let mut s = State::default();
        s.set_attr("/", "schema", Attr::Str(SCHEMA_NAME.into()));
        s.set_attr("/", "schema_version", Attr::I64(SCHEMA_VERSION));
        s
    }

    // ----- generic access -------------------------------------------------

    pub fn set(&mut self, path: &str, data: Data) {
        self.data.insert(path.to_string(), data);
    }
    pub fn get(&self, path: &str) -> Option<&Data> {
        self.data.get(path)
    }
    pub fn has(&self, path: &str) -> bool {
        self.data.contains_key(path)
    }
    /// Remove every dataset and attribute at or below `group`.
    pub fn remove_group(&mut self, group: &str) {
        let prefix = format!("{group}/");
        self.data.retain(|k, _| !(k == group || k.starts_with(&prefix)));
        self.attrs.retain(|(g, _), _| !(g == group || g.starts_with(&prefix)));
    }
    /// A copy without the given groups (their datasets, attributes and
    /// subgroups): what `clone` then `remove_group` of each gives, without
    /// copying what is removed.
    pub fn clone_without(&self, groups: &[&str]) -> State {
        let prefixes: Vec<String> = groups.iter().map(|g| format!("{g}/")).collect();
        let removed = |k: &str| {
            groups
                .iter()
                .zip(&prefixes)
                .any(|(g, p)| k == *g || k.starts_with(p.as_str()))
        };
        State {
            data: self
                .data
                .iter()
                .filter(|(k, _)| !removed(k))
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
            attrs: self
                .attrs
                .iter()
                .filter(|((g, _), _)| !removed(g))
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
        }
    }
    /// The number of rows (first dimension) of a dataset; 0 for a scalar.
    pub fn rows(&self, path: &str) -> Option<usize> {
        self.get(path).map(|d| d.shape().first().copied().unwrap_or(0))
    }
    pub fn set_attr(&mut self, group: &str, name: &str, a: Attr) {
        self.attrs.insert((group.to_string(), name.to_string()), a);
    }
    pub fn attr(&self, group: &str, name: &str) -> Option<&Attr> {
        self.attrs.get(&(group.to_string(), name.to_string()))
    }
    pub fn attr_str(&self, group: &str, name: &str) -> Option<&str> {
        self.attr(group, name).and_then(Attr::as_str)
    }
    pub fn attr_f64(&self, group: &str, name: &str) -> Option<f64> {
        self.attr(group, name).and_then(Attr::as_f64)
    }
    pub fn attr_i64(&self, group: &str, name: &str) -> Option<i64> {
        self.attr(group, name).and_then(Attr::as_i64)
    }

    // ----- typed access ---------------------------------------------------

    pub fn set_points(&mut self, path: &str, p: &[Point]) {
        let flat: Vec<f64> = p.iter().flat_map(|q| q.iter().copied()).collect();
        self.set(
            path,
            Data::F64(ArrayD::from_shape_vec(IxDyn(&[p.len(), 2]), flat).unwrap()),
        );
    }
    pub fn set_f64(&mut self, path: &str, v: &[f64]) {
        self.set(
            path,
            Data::F64(ArrayD::from_shape_vec(IxDyn(&[v.len()]), v.to_vec()).unwrap()),
        );
    }
    pub fn set_f64_2d(&mut self, path: &str, v: &[f64], cols: usize) {
        let rows = v.len().checked_div(cols).unwrap_or(0);
        self.set(
            path,
            Data::F64(ArrayD::from_shape_vec(IxDyn(&[rows, cols]), v.to_vec()).unwrap()),
        );
    }
    pub fn set_i64(&mut self, path: &str, v: &[i64]) {
        self.set(
            path,
            Data::I64(ArrayD::from_shape_vec(IxDyn(&[v.len()]), v.to_vec()).unwrap()),
        );
    }
    /// Rows of `K` integers (segments K=2, triangles K=3) from u32 indices.
    pub fn set_index_rows<const K: usize>(&mut self, path: &str, rows: &[[u32; K]]) {
        let flat: Vec<i64> = rows.iter().flat_map(|r| r.iter().map(|&v| v as i64)).collect();
        self.set(
            path,
            Data::I64(ArrayD::from_shape_vec(IxDyn(&[rows.len(), K]), flat).unwrap()),
        );
    }
    /// 2x2 tensors as an `n x 4` array of rows `xx, xy, yx, yy`:
    /// `[k, 2 i + j] = m[(i, j)]` (schema v3; v1 and v2 stored `n x 2 x 2`,
    /// `[k, i, j]`, the same values in the same order).
    pub fn set_tensors(&mut self, path: &str, t: &[Mat2]) {
        let flat: Vec<f64> = t
            .iter()
            .flat_map(|m| [m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]])
            .collect();
        self.set(
            path,
            Data::F64(ArrayD::from_shape_vec(IxDyn(&[t.len(), 4]), flat).unwrap()),
        );
    }
    /// Rewrite every tensor dataset of the v1/v2 layout (`f64`, `n x 2 x 2`)
    /// in the v3 layout (`n x 4`, rows `xx, xy, yx, yy`): the same values in
    /// the same order, only the shape changes. Generic over the tree, so a
    /// tensor dataset pfem does not name is converted too. Returns how many
    /// datasets were converted. [`crate::state::provenance::stamp`] calls it
    /// when it marks a state as the current version.
    pub fn upgrade_tensors(&mut self) -> usize {
        let mut n = 0;
        for (path, d) in self.data.iter_mut() {
            if !is_hashed(path) {
                continue;
            }
            if let Data::F64(a) = d {
                if a.ndim() == 3 && a.shape()[1] == 2 && a.shape()[2] == 2 {
                    let rows = a.shape()[0];
                    let owned = std::mem::replace(a, ArrayD::zeros(IxDyn(&[0])));
                    *a = owned.into_shape_with_order(IxDyn(&[rows, 4])).unwrap();
                    n += 1;
                }
            }
        }
        n
    }

    fn need(&self, path: &str) -> Result<&Data, String> {
        self.get(path).ok_or_else(|| format!("{path}: missing"))
    }
    pub fn points(&self, path: &str) -> Result<Vec<Point>, String> {
        match self.need(path)? {
            Data::F64(a) if a.ndim() == 2 && a.shape()[1] == 2 => {
                Ok(a.as_slice().unwrap().chunks_exact(2).map(|c| [c[0], c[1]]).collect())
            }
            d => Err(format!(
                "{path}: expected N x 2 f64, found {:?} {}",
                d.shape(),
                d.dtype()
            )),
        }
    }
    pub fn f64s(&self, path: &str) -> Result<Vec<f64>, String> {
        match self.need(path)? {
            Data::F64(a) => Ok(a.iter().copied().collect()),
            d => Err(format!("{path}: expected f64, found {}", d.dtype())),
        }
    }
    pub fn i64s(&self, path: &str) -> Result<Vec<i64>, String> {
        match self.need(path)? {
            Data::I64(a) => Ok(a.iter().copied().collect()),
            d => Err(format!("{path}: expected i64, found {}", d.dtype())),
        }
    }
    /// Rows of K indices into a table of `n` rows, checked to be in range.
    pub fn index_rows<const K: usize>(&self, path: &str, n: usize) -> Result<Vec<[u32; K]>, String> {
        let d = self.need(path)?;
        let a = match d {
            Data::I64(a) if a.ndim() == 2 && a.shape()[1] == K => a,
            Data::I64(a) if a.is_empty() => return Ok(Vec::new()),
            d => {
                return Err(format!(
                    "{path}: expected M x {K} i64, found {:?} {}",
                    d.shape(),
                    d.dtype()
                ))
            }
        };
        let mut out = Vec::with_capacity(a.shape()[0]);
        for (row, c) in a.as_slice().unwrap().chunks_exact(K).enumerate() {
            let mut r = [0u32; K];
            for k in 0..K {
                if c[k] < 0 || c[k] as usize >= n {
                    return Err(format!("{path}: row {row}: index {} outside 0..{n}", c[k]));
                }
                r[k] = c[k] as u32;
            }
            out.push(r);
        }
        Ok(out)
    }
    /// 2x2 tensors of either layout: `n x 4` rows `xx, xy, yx, yy` (v3) or
    /// `n x 2 x 2` (v1, v2); both hold the values in the same row-major order.
    pub fn tensors(&self, path: &str) -> Result<Vec<Mat2>, String> {
        match self.need(path)? {
            Data::F64(a)
                if (a.ndim() == 2 && a.shape()[1] == 4)
                    || (a.ndim() == 3 && a.shape()[1] == 2 && a.shape()[2] == 2) =>
            {
                Ok(a.as_slice()
                    .unwrap()
                    .chunks_exact(4)
                    .map(|c| Mat2::new(c[0], c[1], c[2], c[3]))
                    .collect())
            }
            d => Err(format!(
                "{path}: expected N x 4 f64 (rows xx, xy, yx, yy), found {:?} {}",
                d.shape(),
                d.dtype()
            )),
        }
    }

    // ----- identity -------------------------------------------------------

    /// SHA-256 over every dataset and attribute outside the unhashed groups
    /// (path, dtype, shape, values in little-endian bytes), in sorted order.
    /// Independent of HDF5's file layout and of wall-clock time.
    pub fn data_hash(&self) -> String {
        let mut h = Sha256::new();
        for (path, d) in &self.data {
            if !is_hashed(path) {
                continue;
            }
            h.update(b"D");
            h.update((path.len() as u64).to_le_bytes());
            h.update(path.as_bytes());
            d.hash_into(&mut h);
        }
        for ((g, n), a) in &self.attrs {
            if !is_hashed(g) {
                continue;
            }
            h.update(b"A");
            let key = format!("{g}@{n}");
            h.update((key.len() as u64).to_le_bytes());
            h.update(key.as_bytes());
            a.hash_into(&mut h);
        }
        hex(&h.finalize())
    }

    /// Hash of a subset of datasets (e.g. the positions a boundary was detected on).
    pub fn hash_of(&self, paths: &[&str]) -> String {
        let mut h = Sha256::new();
        for p in paths {
            h.update(p.as_bytes());
            if let Some(d) = self.get(p) {
                d.hash_into(&mut h);
            }
        }
        hex(&h.finalize())
    }

    /// Check the root attributes `schema` and `schema_version`.
    pub fn check_identity(&self, file: &Path) -> Result<(), StateError> {
        match self.attr_str("/", "schema") {
            Some(SCHEMA_NAME) => {}
            other => {
                return Err(StateError::NotPfem {
                    file: file.into(),
                    found: other.map(str::to_string),
                })
            }
        }
        match self.attr("/", "schema_version") {
            Some(Attr::I64(v)) if SCHEMA_VERSIONS_READ.contains(v) => {}
            Some(Attr::I64(v)) => {
                return Err(StateError::UnknownVersion {
                    file: file.into(),
                    found: *v,
                })
            }
            Some(Attr::I64s(v)) if v.first().is_some_and(|k| SCHEMA_VERSIONS_READ.contains(k)) => {}
            Some(Attr::I64s(v)) => {
                return Err(StateError::UnknownVersion {
                    file: file.into(),
                    found: v.first().copied().unwrap_or(-1),
                })
            }
            _ => {
                return Err(StateError::Invalid {
                    file: file.into(),
                    path: "/@schema_version".into(),
                    what: "missing or not an integer".into(),
                })
            }
        }
        Ok(())
    }

    /// The sub-tree below `prefix` (e.g. `/steps/0003`) as a state of its own.
    /// Looks at the entries below `prefix` only (they are contiguous in the
    /// sorted maps), so taking every step of an archive is linear.
    pub fn subtree(&self, prefix: &str) -> State {
        let mut out = State::default();
        let p = format!("{prefix}/");
        for (k, v) in self.data.range(p.clone()..) {
            let Some(rest) = k.strip_prefix(&p) else { break };
            out.data.insert(format!("/{rest}"), v.clone());
        }
        let below = self
            .attrs
            .range((prefix.to_string(), String::new())..)
            .take_while(|((g, _), _)| g.starts_with(prefix));
        for ((g, n), a) in below {
            let g2 = if g == prefix {
                Some("/".to_string())
            } else {
                g.strip_prefix(&p).map(|r| format!("/{r}"))
            };
            if let Some(g2) = g2 {
                out.attrs.insert((g2, n.clone()), a.clone());
            }
        }
        out
    }

    /// This state moved below `prefix` (the inverse of [`State::subtree`]).
    pub fn prefixed(&self, prefix: &str) -> State {
        let mut out = State::default();
        for (k, v) in &self.data {
            out.data.insert(format!("{prefix}{k}"), v.clone());
        }
        for ((g, n), a) in &self.attrs {
            let g2 = if g == "/" {
                prefix.to_string()
            } else {
                format!("{prefix}{g}")
            };
            out.attrs.insert((g2, n.clone()), a.clone());
        }
        out
    }
}

pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;

    /// The digest of the data as `data_hash` fed it before the blocks: one
    /// `update` per value.
    fn per_value(d: &Data) -> String {
        let mut h = Sha256::new();
        h.update(d.dtype().as_bytes());
        for &k in d.shape() {
            h.update((k as u64).to_le_bytes());
        }
        match d {
            Data::F64(a) => a.iter().for_each(|v| h.update(v.to_bits().to_le_bytes())),
            Data::I64(a) => a.iter().for_each(|v| h.update(v.to_le_bytes())),
            Data::U8(a) => a.iter().for_each(|v| h.update([*v])),
        }
        hex(&h.finalize())
    }

    fn blocked(d: &Data) -> String {
        let mut h = Sha256::new();
        d.hash_into(&mut h);
        hex(&h.finalize())
    }

    /// Feeding the bytes in 8 KiB blocks hashes the same byte stream: every
    /// data hash stays what it was, around the block size too (1,024 values
    /// fill one block exactly).
    #[test]
    fn blocks_hash_like_one_value_at_a_time() {
        let mut rng = Rng(13);
        for n in [0usize, 1, 7, 1023, 1024, 1025, 2048, 5000] {
            let f: Vec<f64> = (0..n).map(|_| 1e3 * rng.s()).collect();
            let i: Vec<i64> = (0..n).map(|_| rng.next_u64() as i64).collect();
            let u: Vec<u8> = (0..n).map(|_| rng.below(256) as u8).collect();
            for d in [
                Data::F64(ArrayD::from_shape_vec(IxDyn(&[n]), f).unwrap()),
                Data::I64(ArrayD::from_shape_vec(IxDyn(&[n]), i).unwrap()),
                Data::U8(ArrayD::from_shape_vec(IxDyn(&[n]), u).unwrap()),
            ] {
                assert_eq!(blocked(&d), per_value(&d), "{} values of {}", n, d.dtype());
            }
        }
        // A non-contiguous U8 array (a transposed view made owned keeps its order).
        let t = ArrayD::from_shape_vec(IxDyn(&[3, 5]), (0..15u8).collect()).unwrap();
        let tt = t.t().to_owned();
        let d = Data::U8(tt);
        assert_eq!(blocked(&d), per_value(&d));
    }
}
