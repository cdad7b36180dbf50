//! The HDF5 side of the state file: reading an HDF5 file into a [`State`]
//! tree, writing a tree (and the datasets of the VTKHDF view) into one, the
//! atomic write through a temporary file, and the checks that keep a damaged
//! file from crashing HDF5. This is the only module that opens HDF5 files;
//! [`State`]'s methods and [`crate::state::vtkhdf`] use it.

use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};

use super::tree::{Attr, Data, State, StateError};
use crate::first_line;

/// Read every group, dataset and attribute of an HDF5 file (except a
/// `/VTKHDF` view) without checking what kind of file it is: the HDF5
/// signature and [`check_global_heaps`] first, then HDF5 opens it (a file
/// lock held by another program is [`StateError::InUse`]).
pub(crate) fn read_tree(file: &Path) -> Result<State, StateError> {
    match fs::metadata(file) {
        Err(_) => return Err(StateError::Missing { file: file.into() }),
        // A FIFO or a device would block the open below (forever, for a FIFO
        // nobody writes to); a folder is no state either.
        Ok(m) if !m.is_file() => return Err(StateError::NotRegular { file: file.into() }),
        Ok(_) => {}
    }
    // HDF5 prints its own error stack on stderr unless silenced.
    hdf5::silence_errors(true);
    let mut magic = [0u8; 8];
    let ok_magic = fs::File::open(file)
        .and_then(|mut f| f.read_exact(&mut magic))
        .map(|_| &magic == b"\x89HDF\r\n\x1a\n")
        .unwrap_or(false);
    if !ok_magic {
        return Err(StateError::NotHdf5 {
            file: file.into(),
            reason: "no HDF5 signature at the start of the file".into(),
        });
    }
    let bytes = fs::read(file).map_err(|e| StateError::NotHdf5 {
        file: file.into(),
        reason: e.to_string(),
    })?;
    check_global_heaps(&bytes).map_err(|reason| StateError::NotHdf5 {
        file: file.into(),
        reason,
    })?;
    drop(bytes);
    // The hdf5 crate takes UTF-8 paths only: another name is opened through
    // its descriptor (Linux's /proc/self/fd), kept open until HDF5 has it.
    let _fd;
    let mut h5_path = file.to_path_buf();
    if file.to_str().is_none() && Path::new("/proc/self/fd").is_dir() {
        use std::os::fd::AsRawFd;
        let f = fs::File::open(file).map_err(|e| StateError::NotHdf5 {
            file: file.into(),
            reason: e.to_string(),
        })?;
        h5_path = PathBuf::from(format!("/proc/self/fd/{}", f.as_raw_fd()));
        _fd = f;
    }
    let h = hdf5::File::open(&h5_path).map_err(|e| {
        let reason = first_line(&e);
        // HDF5's own words for a lock held elsewhere; not any "lock" (a
        // truncated file's message names the "sblock").
        if reason.contains("unable to lock file") {
            StateError::InUse {
                file: file.into(),
                reason,
            }
        } else {
            StateError::NotHdf5 {
                file: file.into(),
                reason,
            }
        }
    })?;
    let mut st = State::default();
    read_group(&h, "/", &mut st).map_err(|e| StateError::NotHdf5 {
        file: file.into(),
        reason: e,
    })?;
    Ok(st)
}

/// Write a new HDF5 file at `file` atomically: `body` fills it under a
/// temporary name in the same folder ([`Temporary`]: `.NAME.tmp-HOST.PID`),
/// which is then closed, fsynced and renamed over `file`, and the folder is
/// fsynced. On any failure the temporary file is removed and `file` is left
/// as it was. Temporaries of killed writers of the same output are removed
/// first, those whose writer provably no longer runs only.
pub(crate) fn write_atomic(file: &Path, body: impl FnOnce(&hdf5::File) -> hdf5::Result<()>) -> Result<(), StateError> {
    hdf5::silence_errors(true);
    let io = |what: String| StateError::Io {
        file: file.into(),
        what,
    };
    let dir = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Err(io(format!("output folder {} does not exist", dir.display())));
    }
    let name = file
        .file_name()
        .ok_or_else(|| io("output path has no file name".into()))?
        .to_string_lossy()
        .into_owned();
    remove_dead_temporaries(&dir, &name);
    let tmp = Temporary::create(&dir, &name).map_err(|e| io(format!("writing failed: {e}")))?;
    let result = (|| -> Result<(), String> {
        // The hdf5 crate takes UTF-8 paths only: in a folder of another name
        // the temporary file is created here and HDF5 opens its descriptor.
        let _fd;
        let mut h5_path = tmp.path.clone();
        if tmp.path.to_str().is_none() && Path::new("/proc/self/fd").is_dir() {
            use std::os::fd::AsRawFd;
            let f = fs::OpenOptions::new()
                .write(true)
                .create(true)
                .truncate(true)
                .open(&tmp.path)
                .map_err(|e| e.to_string())?;
            h5_path = PathBuf::from(format!("/proc/self/fd/{}", f.as_raw_fd()));
            _fd = f;
        }
        // File format of HDF5 1.8 and later (superblock v2, v2 object
        // headers, new-style groups): its metadata carries checksums that
        // HDF5 verifies on open, so a damaged file is refused with an
        // error instead of crashing the reader (tests/stress/state.rs).
        // No modification times in the object headers (the root group's come
        // from the file creation properties, the others' from new_group and
        // write_data): the same state gives the same bytes, whenever written.
        let h = hdf5::File::with_options()
            .with_fapl(|p| p.libver_v18())
            .with_fcpl(|p| p.obj_track_times(false))
            .create(&h5_path)
            .map_err(|e| first_line(&e))?;
        body(&h).map_err(|e| first_line(&e))?;
        h.close().map_err(|e| first_line(&e))?;
        let f = fs::File::open(&tmp.path).map_err(|e| e.to_string())?;
        f.sync_all().map_err(|e| e.to_string())?;
        Ok(())
    })();
    if let Err(e) = result {
        tmp.discard();
        return Err(io(format!("writing failed: {e}")));
    }
    if let Err(e) = fs::rename(&tmp.path, file) {
        tmp.discard();
        return Err(io(format!("renaming the temporary file failed: {e}")));
    }
    tmp.done();
    if let Ok(d) = fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// The temporary file of one write, `.NAME.tmp-HOST.PID` (`.K` appended
/// when that name is taken), and its lock file `.NAME.lock-HOST.PID`: the
/// writer creates the lock file and holds an advisory lock on it (`flock`)
/// before the temporary file exists and until it is renamed or removed. A
/// temporary file is dead, and removable by the next writer of the same
/// output, only when that lock can be taken: a process ID says nothing
/// across PID namespaces (containers) or hosts sharing a file system. The
/// lock is on a file of its own because HDF5 locks the files it writes
/// itself, and a second lock on the temporary file would conflict with it.
struct Temporary {
    path: PathBuf,
    lock_path: PathBuf,
    /// Holds the lock until dropped.
    _lock: fs::File,
}

/// The host name, its letters, digits and `-` (no `.`, the separator of the
/// temporary names), at most 32; `host` if there is none.
fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most buf.len() bytes into buf.
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let raw = if ok {
        &buf[..buf.iter().position(|&b| b == 0).unwrap_or(buf.len())]
    } else {
        &[][..]
    };
    let h: String = String::from_utf8_lossy(raw)
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
        .take(32)
        .collect();
    if h.is_empty() {
        "host".into()
    } else {
        h
    }
}

/// Take the exclusive lock on `f` without waiting: `Ok(true)` taken, `Ok(false)`
/// held by someone else, `Err` when the file system has no locks.
fn try_lock(f: &fs::File) -> std::io::Result<bool> {
    use std::os::fd::AsRawFd;
    // SAFETY: flock on a file descriptor this function borrows.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}

/// Whether the open file `f` is still the file at `path` (not removed or
/// replaced since it was opened).
fn is_at(f: &fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (f.metadata(), fs::symlink_metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// `path`, opened (created when `create`) and locked by this process, when
/// no other process holds its lock; `None` when one does (or when the file
/// system cannot tell).
fn lock_if_free(path: &Path, create: bool) -> Option<fs::File> {
    let f = fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(create)
        .open(path)
        .ok()?;
    match try_lock(&f) {
        Ok(true) if is_at(&f, path) => Some(f),
        _ => None,
    }
}

fn temporary_names(dir: &Path, name: &str, host: &str, k: u32) -> (PathBuf, PathBuf) {
    let id = match k {
        0 => format!("{host}.{}", std::process::id()),
        k => format!("{host}.{}.{k}", std::process::id()),
    };
    (
        dir.join(format!(".{name}.tmp-{id}")),
        dir.join(format!(".{name}.lock-{id}")),
    )
}

impl Temporary {
    /// Create and lock the lock file, under the first name no other writer
    /// has (the same PID may run in another PID namespace or on another host).
    fn create(dir: &Path, name: &str) -> std::io::Result<Temporary> {
        let host = host_name();
        for k in 0..1000 {
            let (path, lock_path) = temporary_names(dir, name, &host, k);
            if path.exists() {
                continue;
            }
            let f = match fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create_new(true)
                .open(&lock_path)
            {
                Ok(f) => f,
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            };
            match try_lock(&f) {
                // A cleaner may have removed the new lock file before the
                // lock was taken: then try the next name.
                Ok(true) if is_at(&f, &lock_path) => {}
                Ok(true) | Ok(false) => continue,
                // No locks on this file system: write unprotected (cleaners
                // cannot take the lock either, so they leave it alone).
                Err(_) => {}
            }
            return Ok(Temporary {
                path,
                lock_path,
                _lock: f,
            });
        }
        Err(std::io::Error::other("no free temporary file name"))
    }

    /// Remove the temporary file (a failed write), then the lock.
    fn discard(self) {
        let _ = fs::remove_file(&self.path);
        self.done();
    }

    /// The temporary file is gone (renamed): remove the lock file, then release it.
    fn done(self) {
        let _ = fs::remove_file(&self.lock_path);
    }
}

/// Remove temporary files of `name` written on this host (`.NAME.tmp-HOST.*`)
/// by killed writers: those whose lock (`.NAME.lock-HOST.*`, see
/// [`Temporary`]) this process can take, or that have no lock file (a writer
/// creates it first and removes it last, after the rename). Lock files whose
/// temporary file is gone are removed the same way. A temporary file whose
/// writer still holds its lock is never touched, whatever its PID or PID
/// namespace; nor is one of another host (a file system shared over the
/// network may keep locks per host) or of an older pfem (`.NAME.tmp-PID`,
/// without a lock).
fn remove_dead_temporaries(dir: &Path, name: &str) {
    let host = host_name();
    let tmp_prefix = format!(".{name}.tmp-");
    let lock_prefix = format!(".{name}.lock-");
    let ours = |id: &str| id.strip_prefix(host.as_str()).is_some_and(|r| r.starts_with('.'));
    for entry in fs::read_dir(dir).into_iter().flatten().flatten() {
        let fname = entry.file_name().to_string_lossy().to_string();
        if let Some(id) = fname.strip_prefix(&tmp_prefix).filter(|id| ours(id)) {
            let lock = dir.join(format!("{lock_prefix}{id}"));
            if let Some(_held) = lock_if_free(&lock, true) {
                let _ = fs::remove_file(entry.path());
                let _ = fs::remove_file(&lock);
            }
        } else if let Some(id) = fname.strip_prefix(&lock_prefix).filter(|id| ours(id)) {
            // A writer killed between its rename and removing its lock file.
            if dir.join(format!("{tmp_prefix}{id}")).exists() {
                continue; // handled with its temporary file
            }
            if let Some(_held) = lock_if_free(&entry.path(), false) {
                let _ = fs::remove_file(entry.path());
            }
        }
    }
}

/// Check the global heap collections of an HDF5 file before HDF5 reads it.
///
/// HDF5 keeps variable-length data — every string attribute of a state — in
/// "global heap collections" (signature `GCOL`), the one part of the file
/// format (1.8 layout, which [`State::write`] uses) without a checksum. HDF5
/// walks a collection's objects trusting their sizes: a damaged size makes it
/// read past the collection (a crash, SIGSEGV/SIGABRT) or loop forever (a
/// size of 0). This walks every collection the way HDF5 does
/// (`H5HG__cache_heap_deserialize`: a 16-byte header — signature, version 1,
/// three reserved bytes, 8-byte collection size — then objects of a 16-byte
/// header — index u16, reference count u16, 4 reserved, 8-byte size — and
/// data padded to 8 bytes; object 0 is the free space, its size includes its
/// header) and refuses a collection whose sizes do not add up. Bytes that only
/// look like a signature (no version 1 and zero reserved bytes after `GCOL`)
/// are skipped; HDF5 checks the signature and version of what it loads itself.
fn check_global_heaps(b: &[u8]) -> Result<(), String> {
    if b.len() < 16 {
        return Ok(()); // HDF5 reports the truncation itself
    }
    // Size of lengths: byte 14 of a version 0/1 superblock, byte 10 of version 2/3.
    let size_of_lengths = if b[8] < 2 { b[14] } else { b[10] };
    if size_of_lengths != 8 {
        return Ok(());
    }
    let u64_at = |c: &[u8], p: usize| u64::from_le_bytes(c[p..p + 8].try_into().unwrap());
    let mut at = 0;
    while let Some(off) = b[at..].windows(4).position(|w| w == b"GCOL") {
        let k = at + off;
        let c = &b[k..];
        if c.len() < 16 || c[4] != 1 || c[5..8] != [0, 0, 0] {
            at = k + 4;
            continue;
        }
        let size = u64_at(c, 8);
        if size < 16 || size > c.len() as u64 {
            return Err(format!(
                "damaged file: global heap at byte {k} has size {size}, past the end of the file"
            ));
        }
        let size = size as usize;
        let mut p = 16;
        while p + 16 <= size {
            let idx = u16::from_le_bytes([c[p], c[p + 1]]);
            let osize = u64_at(c, p + 8);
            let need = if idx > 0 {
                osize.checked_add(16 + 7).map(|v| v & !7)
            } else {
                Some(osize)
            };
            match need {
                Some(n) if n > 0 && n <= (size - p) as u64 => p += n as usize,
                _ => {
                    return Err(format!(
                        "damaged file: global heap at byte {k}: object {idx} at offset {p} has size {osize}, outside its collection of {size} bytes"
                    ))
                }
            }
        }
        at = k + size;
    }
    Ok(())
}

fn split_path(path: &str) -> (&str, &str) {
    match path.rfind('/') {
        Some(0) => ("/", &path[1..]),
        Some(i) => (&path[..i], &path[i + 1..]),
        None => ("/", path),
    }
}

fn group_path(parent: &str, name: &str) -> String {
    if parent == "/" {
        format!("/{name}")
    } else {
        format!("{parent}/{name}")
    }
}

fn read_attrs(loc: &hdf5::Location, gpath: &str, st: &mut State) -> Result<(), String> {
    use hdf5::types::{TypeDescriptor as T, VarLenAscii, VarLenUnicode};
    for name in loc.attr_names().map_err(|e| first_line(&e))? {
        let a = loc.attr(&name).map_err(|e| first_line(&e))?;
        let td = a.dtype().and_then(|t| t.to_descriptor()).map_err(|e| first_line(&e))?;
        let scalar = a.ndim() == 0;
        let err = |e: hdf5::Error| format!("{gpath}@{name}: {}", first_line(&e));
        // hdf5's `as_str` assumes valid UTF-8 without checking (a damaged file
        // then gives an invalid `&str`: undefined behaviour, a SIGSEGV seen in
        // tests/stress/state.rs), so the bytes are checked here.
        let text = |b: &[u8]| {
            std::str::from_utf8(b)
                .map(|t| Attr::Str(t.to_string()))
                .map_err(|e| format!("{gpath}@{name}: not valid UTF-8 text (damaged file?): {e}"))
        };
        let v = match td {
            T::VarLenUnicode => text(a.read_scalar::<VarLenUnicode>().map_err(err)?.as_bytes())?,
            T::VarLenAscii => text(a.read_scalar::<VarLenAscii>().map_err(err)?.as_bytes())?,
            T::FixedAscii(_) | T::FixedUnicode(_) => {
                // Fixed-length strings (VTKHDF's Type): read through raw bytes.
                let raw: Vec<u8> = a.read_raw::<u8>().unwrap_or_default();
                Attr::Str(String::from_utf8_lossy(&raw).trim_end_matches('\0').to_string())
            }
            T::Integer(_) | T::Unsigned(_) => {
                let v = a.read_raw::<i64>().map_err(err)?;
                if scalar {
                    Attr::I64(v[0])
                } else {
                    Attr::I64s(v)
                }
            }
            T::Float(_) => {
                let v = a.read_raw::<f64>().map_err(err)?;
                if scalar {
                    Attr::F64(v[0])
                } else {
                    Attr::F64s(v)
                }
            }
            other => {
                return Err(format!(
                    "{gpath}@{name}: unsupported attribute type ({})",
                    type_name(&other)
                ))
            }
        };
        st.set_attr(gpath, &name, v);
    }
    Ok(())
}

/// An HDF5 type in words, for the messages about types pfem does not store.
fn type_name(t: &hdf5::types::TypeDescriptor) -> &'static str {
    use hdf5::types::TypeDescriptor as T;
    match t {
        T::Integer(_) => "signed integer",
        T::Unsigned(_) => "unsigned integer",
        T::Float(_) => "floating point",
        T::Boolean => "boolean",
        T::Enum(_) => "enumeration",
        T::Compound(_) => "compound",
        T::FixedArray(..) => "fixed-length array",
        T::FixedAscii(_) | T::FixedUnicode(_) => "fixed-length string",
        T::VarLenArray(_) => "variable-length array",
        T::VarLenAscii | T::VarLenUnicode => "variable-length string",
        _ => "reference or other",
    }
}

fn read_group(g: &hdf5::Group, gpath: &str, st: &mut State) -> Result<(), String> {
    use hdf5::types::{IntSize, TypeDescriptor as T};
    read_attrs(g, gpath, st)?;
    for name in g.member_names().map_err(|e| first_line(&e))? {
        let path = group_path(gpath, &name);
        if path == "/VTKHDF" {
            continue; // derived view, regenerated on write
        }
        if let Ok(sub) = g.group(&name) {
            read_group(&sub, &path, st)?;
            continue;
        }
        let ds = g.dataset(&name).map_err(|e| format!("{path}: {}", first_line(&e)))?;
        let td = ds
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| format!("{path}: {}", first_line(&e)))?;
        let err = |e: hdf5::Error| format!("{path}: {}", first_line(&e));
        let d = match td {
            T::Float(_) => Data::F64(ds.read_dyn::<f64>().map_err(err)?),
            T::Unsigned(IntSize::U1) => Data::U8(ds.read_dyn::<u8>().map_err(err)?),
            T::Integer(_) | T::Unsigned(_) => Data::I64(ds.read_dyn::<i64>().map_err(err)?),
            other => return Err(format!("{path}: unsupported dataset type ({})", type_name(&other))),
        };
        read_attrs(&ds, &path, st)?;
        st.data.insert(path, d);
    }
    Ok(())
}

fn ensure_group(h: &hdf5::File, path: &str) -> hdf5::Result<hdf5::Group> {
    if path == "/" {
        return h.group("/");
    }
    let mut cur = h.group("/")?;
    for part in path.trim_start_matches('/').split('/') {
        cur = if cur.link_exists(part) {
            cur.group(part)?
        } else {
            new_group(&cur, part)?
        };
    }
    Ok(cur)
}

/// A new group without modification times in its object header (see [`write_atomic`]).
pub(crate) fn new_group(parent: &hdf5::Group, name: &str) -> hdf5::Result<hdf5::Group> {
    parent.create_group_builder().obj_track_times(false).create(name)
}

/// A new group whose links are kept in creation order (tracked and
/// indexed), without modification times: VTK's reader walks `/VTKHDF` and
/// its `Assembly` in creation order and refuses a group without that index.
pub(crate) fn new_ordered_group(parent: &hdf5::Group, name: &str) -> hdf5::Result<hdf5::Group> {
    parent
        .create_group_builder()
        .obj_track_times(false)
        .with_gcpl(|p| p.link_creation_order(hdf5::plist::group_create::LinkCreationOrder::Indexed))
        .create(name)
}

/// Datasets of fewer values are always stored contiguous: below 65,536
/// values (512 KiB of f64) chunking costs more than it saves.
pub(crate) const COMPRESS_ABOVE: usize = 1 << 16;

/// How the datasets of one write are laid out in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Storage {
    /// Every dataset contiguous, uncompressed (and the VTKHDF view's
    /// `Points` and `Connectivity` copies): what pfem wrote by default
    /// before the storage was chosen per dataset;
    /// [`crate::state::State::write_contiguous`].
    Contiguous,
    /// The default of state files: a dataset of at least [`COMPRESS_ABOVE`]
    /// values is chunked and compressed (shuffle + deflate 1) when
    /// [`predicted_ratio`] says deflate stores it in at most
    /// [`COMPRESSIBLE`] of its bytes (indices, ids, piece numbers, flags,
    /// reactions that are zero away from the supports, lattice positions);
    /// the rest (the float fields, which deflate shrinks by only 22-31 %,
    /// at 3 to 30 times the time per byte) contiguous.
    Adaptive,
    /// Every dataset of at least this many values compressed (`[output]
    /// compression = true`: [`COMPRESS_ABOVE`]; archives: 4,096).
    Above(usize),
}

/// [`Storage::Adaptive`] compresses a dataset whose predicted ratio is at
/// most this.
pub(crate) const COMPRESSIBLE: f64 = 0.7;

/// The size deflate is expected to reach on `d` after the shuffle filter,
/// as a fraction of its bytes: the order-0 entropy of each byte plane (the
/// `k`-th byte of every value, which is what shuffle puts together), `H_k =
/// -sum_b p_k(b) log2 p_k(b)` bits per byte, summed over the planes and
/// divided by 8 bits times the value's width: `sum_k H_k / (8 w)`. Deflate's
/// Huffman stage alone codes each plane in about `H_k` bits per byte, and
/// its matches only do better (the punched strip's step file at 100,316
/// particles: `/mesh/triangles` predicted 0.26, stored in 0.038 of its
/// bytes; `/particles/X0` 0.63 and 0.245; the float fields predicted
/// 0.75-0.88, zlib 1 on their shuffled bytes 0.69-0.78). Estimated on 16 evenly spaced blocks of
/// 1,024 values (all of them for a smaller dataset), so it costs
/// microseconds and depends on the values only: the same state gives the
/// same file.
pub(crate) fn predicted_ratio(d: &Data) -> f64 {
    fn planes<const W: usize>(n: usize, at: impl Fn(usize) -> [u8; W]) -> f64 {
        const BLOCKS: usize = 16;
        const BLOCK: usize = 1024;
        let mut hist = vec![[0u32; 256]; W];
        let mut add = |i: usize| {
            for (k, b) in at(i).into_iter().enumerate() {
                hist[k][b as usize] += 1;
            }
        };
        if n <= BLOCKS * BLOCK {
            (0..n).for_each(&mut add);
        } else {
            for b in 0..BLOCKS {
                let start = b * (n - BLOCK) / (BLOCKS - 1);
                (start..start + BLOCK).for_each(&mut add);
            }
        }
        let bits: f64 = hist
            .iter()
            .map(|h| {
                let total: u32 = h.iter().sum();
                h.iter()
                    .filter(|&&c| c > 0)
                    .map(|&c| {
                        let p = c as f64 / total as f64;
                        -p * p.log2()
                    })
                    .sum::<f64>()
            })
            .sum();
        bits / (8 * W) as f64
    }
    match d {
        Data::F64(a) if !a.is_empty() => {
            let s = a.as_slice_memory_order().expect("state arrays are contiguous");
            planes::<8>(s.len(), |i| s[i].to_bits().to_le_bytes())
        }
        Data::I64(a) if !a.is_empty() => {
            let s = a.as_slice_memory_order().expect("state arrays are contiguous");
            planes::<8>(s.len(), |i| s[i].to_le_bytes())
        }
        Data::U8(a) if !a.is_empty() => {
            let s = a.as_slice_memory_order().expect("state arrays are contiguous");
            planes::<1>(s.len(), |i| [s[i]])
        }
        _ => 1.0,
    }
}

impl Storage {
    /// Whether `d` is chunked and compressed.
    pub(crate) fn compresses(self, d: &Data) -> bool {
        let n: usize = d.shape().iter().product();
        if n == 0 || d.shape().is_empty() {
            return false;
        }
        match self {
            Storage::Contiguous => false,
            Storage::Adaptive => n >= COMPRESS_ABOVE && predicted_ratio(d) <= COMPRESSIBLE,
            Storage::Above(k) => n >= k,
        }
    }
}

/// Write `d` as `g/name`, chunked (16,384 rows a chunk) and compressed
/// (shuffle + deflate 1) when `storage` says so, otherwise contiguous.
pub(crate) fn write_data_c(g: &hdf5::Group, name: &str, d: &Data, storage: Storage) -> hdf5::Result<hdf5::Dataset> {
    let compress = storage.compresses(d);
    macro_rules! put {
        ($a:expr) => {{
            let b = g.new_dataset_builder().obj_track_times(false);
            if compress {
                let mut chunk: Vec<usize> = $a.shape().to_vec();
                chunk[0] = chunk[0].min(1 << 14).max(1);
                b.chunk(chunk).shuffle().deflate(1).with_data($a).create(name)
            } else {
                b.with_data($a).create(name)
            }
        }};
    }
    match d {
        Data::F64(a) => put!(a),
        Data::I64(a) => put!(a),
        Data::U8(a) => put!(a),
    }
}

fn write_attr(loc: &hdf5::Location, name: &str, a: &Attr) -> hdf5::Result<()> {
    use hdf5::types::VarLenUnicode;
    match a {
        Attr::Str(s) => {
            let v: VarLenUnicode = s
                .parse()
                .map_err(|e| hdf5::Error::from(format!("attribute {name}: {e}")))?;
            loc.new_attr::<VarLenUnicode>()
                .shape(())
                .create(name)?
                .write_scalar(&v)?;
        }
        Attr::I64(v) => loc.new_attr::<i64>().shape(()).create(name)?.write_scalar(v)?,
        Attr::F64(v) => loc.new_attr::<f64>().shape(()).create(name)?.write_scalar(v)?,
        Attr::I64s(v) => {
            loc.new_attr_builder().with_data(v.as_slice()).create(name)?;
        }
        Attr::F64s(v) => {
            loc.new_attr_builder().with_data(v.as_slice()).create(name)?;
        }
    }
    Ok(())
}

/// Every dataset and attribute of `st`, each dataset stored as `storage` says.
pub(crate) fn write_tree(h: &hdf5::File, st: &State, storage: Storage) -> hdf5::Result<()> {
    write_tree_replacing(h, st, storage, None)
}

/// [`write_tree`] with the value of one attribute of `st` (group, name)
/// replaced by `replace`'s (the tree is not changed).
pub(crate) fn write_tree_replacing(
    h: &hdf5::File,
    st: &State,
    storage: Storage,
    replace: Option<(&str, &str, &Attr)>,
) -> hdf5::Result<()> {
    for (path, d) in &st.data {
        let (parent, name) = split_path(path);
        let g = ensure_group(h, parent)?;
        write_data_c(&g, name, d, storage)?;
    }
    for ((gpath, name), a) in &st.attrs {
        let a = match replace {
            Some((g, n, r)) if g == gpath && n == name => r,
            _ => a,
        };
        if st.data.contains_key(gpath) {
            let (parent, dname) = split_path(gpath);
            let ds = ensure_group(h, parent)?.dataset(dname)?;
            write_attr(&ds, name, a)?;
        } else {
            let g = ensure_group(h, gpath)?;
            write_attr(&g, name, a)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;
    use ndarray::{ArrayD, IxDyn};

    fn f64s(v: Vec<f64>, cols: usize) -> Data {
        let rows = v.len() / cols;
        Data::F64(ArrayD::from_shape_vec(IxDyn(&[rows, cols]), v).unwrap())
    }

    fn i64s(v: Vec<i64>, cols: usize) -> Data {
        let rows = v.len() / cols;
        Data::I64(ArrayD::from_shape_vec(IxDyn(&[rows, cols]), v).unwrap())
    }

    /// Closed forms of the order-0 estimate: one value everywhere is 0 bits;
    /// independent uniform bytes are close to 8 bits a byte; row indices of a
    /// mesh use 2-3 of their 8 bytes; random mantissas are incompressible.
    #[test]
    fn predicted_ratio_closed_forms() {
        let n = 100_000;
        assert_eq!(predicted_ratio(&f64s(vec![0.0; n], 2)), 0.0);
        assert_eq!(predicted_ratio(&i64s(vec![7; n], 1)), 0.0);
        let mut rng = Rng(5);
        let bytes: Vec<u8> = (0..n).map(|_| rng.below(256) as u8).collect();
        let r = predicted_ratio(&Data::U8(ArrayD::from_shape_vec(IxDyn(&[n]), bytes).unwrap()));
        // 16 blocks of 1,024 samples of 256 equally likely values: the
        // plug-in estimate is below 8 bits by about 255 / (2 * 16384 ln 2).
        assert!((0.98..=1.0).contains(&r), "{r}");
        // Two equally likely byte values in one plane of eight: 1/64.
        let two: Vec<i64> = (0..n as i64).map(|k| k % 2).collect();
        assert!((predicted_ratio(&i64s(two, 1)) - 1.0 / 64.0).abs() < 1e-12);
        // Triangles of a strip of n points: bytes 0 and 1 uniform-ish, byte 2
        // of 0..=1, the rest zero.
        let tris: Vec<i64> = (0..n as i64 - 2).flat_map(|k| [k, k + 1, k + 2]).collect();
        let r = predicted_ratio(&i64s(tris, 3));
        assert!(r < 0.3 && r > 0.15, "{r}");
        let mantissas: Vec<f64> = (0..2 * n).map(|_| 1.0 + rng.f()).collect();
        assert!(predicted_ratio(&f64s(mantissas, 2)) > 0.75);
        // No values: nothing to gain.
        assert_eq!(predicted_ratio(&f64s(vec![], 2)), 1.0);
    }

    /// The default storage compresses what deflate shrinks (an index table,
    /// a mostly-zero array) and leaves the incompressible floats and the
    /// small datasets contiguous; the file reads back the same whatever the
    /// storage, and the same state gives the same bytes.
    #[test]
    fn adaptive_storage_compresses_what_pays() {
        let n = 70_000;
        let mut rng = Rng(9);
        let mut st = State::new();
        let tris: Vec<i64> = (0..n as i64).flat_map(|k| [k, k + 1, k + 2]).collect();
        st.set("/mesh/triangles", i64s(tris, 3));
        let mut reaction = vec![0.0; 2 * n];
        reaction[17] = 3.5;
        st.set("/solution/reaction", f64s(reaction, 2));
        st.set("/gauss/F", f64s((0..4 * n).map(|_| 1.0 + 0.1 * rng.s()).collect(), 4));
        st.set_f64("/boundary/stretch", &vec![0.0; 1000]);
        let dir = tempfile::tempdir().unwrap();
        let mut sizes = Vec::new();
        let mut first_bytes = None;
        for (k, storage) in [
            Storage::Adaptive,
            Storage::Contiguous,
            Storage::Above(COMPRESS_ABOVE),
            Storage::Adaptive,
        ]
        .into_iter()
        .enumerate()
        {
            let p = dir.path().join(format!("s{k}.h5"));
            write_atomic(&p, |h| write_tree(h, &st, storage)).unwrap();
            let h = hdf5::File::open(&p).unwrap();
            let chunked = |name: &str| h.dataset(name).unwrap().is_chunked();
            match storage {
                Storage::Adaptive => {
                    assert!(chunked("mesh/triangles") && chunked("solution/reaction"));
                    assert!(!chunked("gauss/F") && !chunked("boundary/stretch"));
                }
                Storage::Contiguous => assert!(!chunked("mesh/triangles") && !chunked("solution/reaction")),
                Storage::Above(_) => assert!(chunked("gauss/F") && !chunked("boundary/stretch")),
            }
            drop(h);
            assert_eq!(read_tree(&p).unwrap(), st, "{storage:?}");
            sizes.push(fs::metadata(&p).unwrap().len());
            if storage == Storage::Adaptive {
                let bytes = fs::read(&p).unwrap();
                match &first_bytes {
                    None => first_bytes = Some(bytes),
                    Some(b) => assert!(*b == bytes, "the same state, the same bytes"),
                }
            }
        }
        // Triangles 1.68 MB and reaction 1.12 MB of the 5.05 MB are almost free.
        assert!(sizes[0] < sizes[1] - 2_500_000, "{sizes:?}");
    }
}
