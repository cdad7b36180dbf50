//! The state file: an HDF5 file with a versioned layout (`schemas/pfem-state-v5.json`;
//! files of v1 and v2 are read too).
//!
//! In memory a [`State`] is a tree of named arrays and attributes, kept in
//! sorted maps so that writing, hashing and diffing are deterministic. Stages
//! use the typed accessors ([`State::points`], [`State::tensors`], ...) and
//! never touch HDF5 themselves. The HDF5 primitives live in the leaf `h5`
//! (reading, writing, the atomic write, the damaged-file checks); a write
//! composes them with the derived VTKHDF view of [`crate::state::vtkhdf`],
//! which writes its datasets through `h5` too.
//!
//! Writes are atomic: the file is written to a temporary name in the output's
//! folder, closed, synced and renamed over the output path, so a failed or
//! killed command leaves the output path as it was.

pub mod diff;
mod h5;
pub mod layout;
pub mod provenance;
pub mod schema;
mod tree;
pub mod vtkhdf;
pub mod xdmf;

pub use tree::*;

use std::path::Path;

impl State {
    /// Read a state file, checking that it is a pfem state of a version this
    /// program knows. Layout problems beyond that are [`crate::state::schema`]'s job.
    pub fn read(file: &Path) -> Result<State, StateError> {
        let st = State::read_tree(file)?;
        st.check_identity(file)?;
        Ok(st)
    }

    /// Read every group, dataset and attribute of an HDF5 file (except a
    /// `/VTKHDF` view) without checking what kind of file it is.
    pub fn read_tree(file: &Path) -> Result<State, StateError> {
        h5::read_tree(file)
    }
    /// Write atomically: temporary file in the same folder, closed, fsynced,
    /// renamed over `file`, folder fsynced. The VTKHDF view is regenerated.
    /// Each dataset of 65,536 values or more that deflate shrinks to at most
    /// 0.7 of its bytes (predicted from its values: indices, ids, flags,
    /// mostly-zero arrays) is compressed, the rest stored contiguous
    /// (`h5::Storage::Adaptive`; [`State::write_deflated`] compresses every
    /// large dataset, [`State::write_contiguous`] none).
    pub fn write(&self, file: &Path) -> Result<(), StateError> {
        self.write_with(file, |_| Ok(()))
    }

    /// Like [`State::write`] with every dataset of at least 65,536 elements
    /// compressed (shuffle + deflate), the VTKHDF view's too: `[output]
    /// compression = true`.
    pub fn write_deflated(&self, file: &Path) -> Result<(), StateError> {
        self.write_impl(file, h5::Storage::Above(h5::COMPRESS_ABOVE), true, |_| Ok(()))
    }

    /// Like [`State::write`] with every dataset contiguous and uncompressed
    /// and the VTKHDF view's `Points` and `Connectivity` copies instead of
    /// virtual datasets:
    /// what pfem wrote by default before (the same data, read the same; the
    /// whole file readable by HDF5 1.8). The baseline of
    /// `benches/state_io.rs`.
    pub fn write_contiguous(&self, file: &Path) -> Result<(), StateError> {
        self.write_impl(file, h5::Storage::Contiguous, true, |_| Ok(()))
    }

    /// [`State::write`] or [`State::write_deflated`].
    pub fn write_as(&self, file: &Path, compression: bool) -> Result<(), StateError> {
        if compression {
            self.write_deflated(file)
        } else {
            self.write(file)
        }
    }

    /// [`State::write_as`] with the attribute `name` of `group`, which the
    /// state holds, written with the value `value` instead (the state is not
    /// changed): `pfem run` writes the step file's
    /// `/provenance@data_hash` computed on its writer thread this way.
    pub fn write_as_replacing(
        &self,
        file: &Path,
        compression: bool,
        group: &str,
        name: &str,
        value: &Attr,
    ) -> Result<(), StateError> {
        let storage = if compression {
            h5::Storage::Above(h5::COMPRESS_ABOVE)
        } else {
            h5::Storage::Adaptive
        };
        h5::write_atomic(file, |h| {
            h5::write_tree_replacing(h, self, storage, Some((group, name, value)))?;
            vtkhdf::write_view(h, self, storage)
        })
    }

    /// Like [`State::write`], with a hook that may add extra groups (the
    /// archive uses it) to the open HDF5 file before it is closed.
    pub fn write_with(
        &self,
        file: &Path,
        extra: impl FnOnce(&hdf5::File) -> hdf5::Result<()>,
    ) -> Result<(), StateError> {
        self.write_impl(file, h5::Storage::Adaptive, true, extra)
    }

    /// Like [`State::write_with`] with every dataset of 4,096 values or more
    /// compressed (smaller ones are smaller unchunked) and no single-state
    /// view (archives write their own time series in `extra`).
    pub fn write_compressed_with(
        &self,
        file: &Path,
        extra: impl FnOnce(&hdf5::File) -> hdf5::Result<()>,
    ) -> Result<(), StateError> {
        self.write_impl(file, h5::Storage::Above(1 << 12), false, extra)
    }

    /// The one writer: the tree, each dataset stored as `storage` says, then
    /// the VTKHDF view when `view`, then `extra`, into one atomically
    /// written file.
    fn write_impl(
        &self,
        file: &Path,
        storage: h5::Storage,
        view: bool,
        extra: impl FnOnce(&hdf5::File) -> hdf5::Result<()>,
    ) -> Result<(), StateError> {
        h5::write_atomic(file, |h| {
            h5::write_tree(h, self, storage)?;
            if view {
                vtkhdf::write_view(h, self, storage)?;
            }
            extra(h)
        })
    }
}

#[cfg(test)]
mod tests {
    use std::fs;

    use super::*;
    use crate::Mat2;

    fn sample() -> State {
        let mut s = State::new();
        s.set_points("/particles/x", &[[0.0, 1.0], [2.0, 3.5]]);
        s.set_i64("/particles/id", &[0, 1]);
        s.set_tensors("/particles/F", &[Mat2::identity(), Mat2::new(1.0, 0.5, 0.0, 2.0)]);
        s.set_attr("/boundary", "r", Attr::F64(0.25));
        s.set_attr("/provenance", "command_line", Attr::Str("pfem test".into()));
        s
    }

    #[test]
    fn round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.h5");
        let s = sample();
        s.write(&p).unwrap();
        let r = State::read(&p).unwrap();
        assert_eq!(r, s);
        assert_eq!(r.data_hash(), s.data_hash());
        assert_eq!(r.tensors("/particles/F").unwrap()[1][(0, 1)], 0.5);
    }

    /// `write_as_replacing` writes the file `write_as` writes with the one
    /// attribute's value replaced, plain and deflated, and leaves the state
    /// as it was.
    #[test]
    fn write_as_replacing_changes_one_attribute_of_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = sample();
        s.set_attr("/provenance", "data_hash", Attr::Str(String::new()));
        let before = s.clone();
        for compression in [false, true] {
            let p = dir.path().join(format!("r-{compression}.h5"));
            let h = s.data_hash();
            s.write_as_replacing(&p, compression, "/provenance", "data_hash", &Attr::Str(h.clone()))
                .unwrap();
            assert_eq!(s, before, "the state is not changed");
            let mut want = s.clone();
            want.set_attr("/provenance", "data_hash", Attr::Str(h));
            assert_eq!(State::read(&p).unwrap(), want);
            let q = dir.path().join(format!("w-{compression}.h5"));
            want.write_as(&q, compression).unwrap();
            assert_eq!(State::read(&q).unwrap(), State::read(&p).unwrap());
        }
    }

    #[test]
    fn hash_ignores_provenance_but_not_data() {
        let a = sample();
        let mut b = a.clone();
        b.set_attr("/provenance", "command_line", Attr::Str("other".into()));
        assert_eq!(a.data_hash(), b.data_hash());
        b.set_points("/particles/x", &[[0.0, 1.0], [2.0, 3.5000000000000004]]);
        assert_ne!(a.data_hash(), b.data_hash());
    }

    #[test]
    fn subtree_undoes_prefixed_among_neighbours() {
        let s = sample();
        let mut all = State::default();
        for prefix in ["/steps/0003", "/steps/0003-x", "/steps/00031", "/steps/0002"] {
            let sub = s.prefixed(prefix);
            all.data.extend(sub.data);
            all.attrs.extend(sub.attrs);
        }
        all.set_attr("/steps/0003", "root_attr", Attr::I64(7));
        let mut want = s.clone();
        want.set_attr("/", "root_attr", Attr::I64(7));
        assert_eq!(all.subtree("/steps/0003"), want);
        assert_eq!(all.subtree("/steps/0002"), s);
        assert_eq!(all.subtree("/steps/0009"), State::default());
    }

    #[test]
    fn tensors_read_alike_in_both_layouts() {
        let f = [Mat2::new(1.0, 0.5, -0.25, 2.0), Mat2::identity()];
        let mut v3 = State::new();
        v3.set_tensors("/gauss/F", &f);
        assert_eq!(v3.get("/gauss/F").unwrap().shape(), [2, 4]);
        // Rows xx, xy, yx, yy.
        assert_eq!(v3.f64s("/gauss/F").unwrap()[..4], [1.0, 0.5, -0.25, 2.0]);
        // The same values as version 2 stored them: n x 2 x 2, [k, i, j].
        let mut v2 = State::new();
        let flat = vec![1.0, 0.5, -0.25, 2.0, 1.0, 0.0, 0.0, 1.0];
        v2.set(
            "/gauss/F",
            Data::F64(ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&[2, 2, 2]), flat).unwrap()),
        );
        assert_eq!(v2.tensors("/gauss/F").unwrap(), f);
        assert_eq!(v3.tensors("/gauss/F").unwrap(), f);
        assert_ne!(v2.data_hash(), v3.data_hash(), "the shape is hashed");
        // Upgrading rewrites the shape only (and leaves a v3 state alone).
        assert_eq!(v2.upgrade_tensors(), 1);
        assert_eq!(v2, v3);
        assert_eq!(v3.upgrade_tensors(), 0);
        // Any other shape is refused, naming the path and the layout.
        v3.set_f64_2d("/gauss/F", &[1.0; 6], 3);
        let e = v3.tensors("/gauss/F").unwrap_err();
        assert!(e.contains("/gauss/F") && e.contains("N x 4"), "{e}");
    }

    #[test]
    fn a_stamped_state_of_an_older_version_is_upgraded() {
        let mut st = State::new();
        st.set_attr("/", "schema_version", Attr::I64(2));
        st.set(
            "/particles/F",
            Data::F64(ndarray::ArrayD::zeros(ndarray::IxDyn(&[3, 2, 2]))),
        );
        provenance::stamp(
            &mut st,
            provenance::Record {
                stage: "detect",
                step: 1,
                command_line: "t",
                parameters: serde_json::Value::Null,
                input_hash: String::new(),
                options: None,
            },
        );
        assert_eq!(st.attr_i64("/", "schema_version"), Some(SCHEMA_VERSION));
        assert_eq!(st.get("/particles/F").unwrap().shape(), [3, 4]);
        assert_eq!(
            schema::validate(&st)
                .iter()
                .filter(|p| p.path == "/particles/F")
                .count(),
            0
        );
    }

    #[test]
    fn index_rows_are_range_checked() {
        let mut s = State::new();
        s.set_index_rows("/mesh/triangles", &[[0u32, 1, 2]]);
        assert!(s.index_rows::<3>("/mesh/triangles", 3).is_ok());
        let e = s.index_rows::<3>("/mesh/triangles", 2).unwrap_err();
        assert!(e.contains("row 0"), "{e}");
    }

    #[test]
    fn failed_write_leaves_target_untouched() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.h5");
        sample().write(&p).unwrap();
        let before = fs::read(&p).unwrap();
        let r = sample().write_with(&p, |_| Err(hdf5::Error::from("injected failure")));
        assert!(r.is_err());
        assert_eq!(fs::read(&p).unwrap(), before);
        let leftovers: Vec<_> = fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "temporary file removed");
    }
}
