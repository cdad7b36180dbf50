//! Benchmark of what writing a step file costs: the data hash of the
//! provenance stamp and the HDF5 write, by storage, on a state read from a
//! step file.
//!
//! `cargo bench --bench state_io -- FILE [--reps K] [--dir DIR]`
//!
//! Reads `FILE` (e.g. step 4 of `pfem run pipelines/punched-strip/scene.toml
//! --set particles.spacing=0.0425531914893617 --until 4`), then `K` times
//! (default 5), interleaved so that the machine's load falls on all alike:
//! - the data hash (`State::data_hash`, the cost of each of the four stamps
//!   of a step in `pfem run`), and the SHA-256 of the same dataset bytes fed
//!   one value per `update` (how `data_hash` fed them before) and in 8 KiB
//!   blocks (how it feeds them now);
//! - the write (temporary file, fsync, rename) with `State::write` (the
//!   default: compressible datasets compressed, `Points` virtual),
//!   `State::write_contiguous` (the default before) and
//!   `State::write_deflated` (`[output] compression = true`), into `DIR`
//!   (default `FILE`'s folder: the file system of the run), each read back
//!   (`State::read`) and checked to be the same state.
//!
//! Prints the medians, the file sizes and the ratios. The table is in
//! docs/benchmarks-step.md, section "The step file".

mod common;
use common::{arg, median, time};
use std::path::PathBuf;

use pfem::state::{Data, State};
use sha2::{Digest, Sha256};

/// SHA-256 of every dataset's values, one `update` per value.
fn per_value(st: &State) -> String {
    let mut h = Sha256::new();
    for d in st.data.values() {
        match d {
            Data::F64(a) => a.iter().for_each(|v| h.update(v.to_bits().to_le_bytes())),
            Data::I64(a) => a.iter().for_each(|v| h.update(v.to_le_bytes())),
            Data::U8(a) => a.iter().for_each(|v| h.update([*v])),
        }
    }
    pfem::state::hex(&h.finalize())
}

/// The same bytes in blocks of 8 KiB.
fn blocked(st: &State) -> String {
    let mut h = Sha256::new();
    let mut buf = [0u8; 8192];
    let mut n = 0;
    let mut push = |h: &mut Sha256, b: &[u8]| {
        if n + b.len() > buf.len() {
            h.update(&buf[..n]);
            n = 0;
        }
        if b.len() > buf.len() {
            h.update(b);
            return;
        }
        buf[n..n + b.len()].copy_from_slice(b);
        n += b.len();
    };
    for d in st.data.values() {
        match d {
            Data::F64(a) => a.iter().for_each(|v| push(&mut h, &v.to_bits().to_le_bytes())),
            Data::I64(a) => a.iter().for_each(|v| push(&mut h, &v.to_le_bytes())),
            Data::U8(a) => push(&mut h, a.as_slice().unwrap()),
        }
    }
    h.update(&buf[..n]);
    pfem::state::hex(&h.finalize())
}

fn main() {
    let argv: Vec<String> = std::env::args().collect();
    let file = argv
        .iter()
        .skip(1)
        .find(|a| a.ends_with(".h5"))
        .map(PathBuf::from)
        .expect("usage: cargo bench --bench state_io -- FILE.h5 [--reps K] [--dir DIR]");
    let reps: usize = arg("--reps").and_then(|s| s.parse().ok()).unwrap_or(5);
    let dir = arg("--dir")
        .map(PathBuf::from)
        .unwrap_or_else(|| file.parent().unwrap().to_path_buf());
    let (st, t_read) = time(|| State::read(&file).expect("read"));
    let bytes: usize = st
        .data
        .values()
        .map(|d| d.shape().iter().product::<usize>() * if matches!(d, Data::U8(_)) { 1 } else { 8 })
        .sum();
    println!(
        "{}: {} datasets, {:.1} MB of values; read in {t_read:.3} s",
        file.display(),
        st.data.len(),
        bytes as f64 / 1e6
    );
    assert_eq!(per_value(&st), blocked(&st), "the same byte stream");
    let names = ["write", "write_contiguous", "write_deflated"];
    let out: Vec<PathBuf> = names
        .iter()
        .map(|n| dir.join(format!(".bench-state-io-{n}-{}.h5", std::process::id())))
        .collect();
    let (mut t_hash, mut t_value, mut t_block) = (vec![], vec![], vec![]);
    let mut t_write = vec![vec![]; 3];
    let mut t_back = vec![vec![]; 3];
    for _ in 0..reps {
        t_hash.push(time(|| st.data_hash()).1);
        t_value.push(time(|| per_value(&st)).1);
        t_block.push(time(|| blocked(&st)).1);
        for (k, p) in out.iter().enumerate() {
            let (r, t) = time(|| match k {
                0 => st.write(p),
                1 => st.write_contiguous(p),
                _ => st.write_deflated(p),
            });
            r.expect("write");
            t_write[k].push(t);
            let (back, t) = time(|| State::read(p).expect("read back"));
            t_back[k].push(t);
            assert!(back == st, "{}: read back differs", names[k]);
        }
    }
    let t_hash = median(t_hash);
    println!("\nmedians over {reps} interleaved repetitions (s):");
    println!(
        "  data hash {t_hash:.4}; dataset bytes one update per value {:.4}, in 8 KiB blocks {:.4} (ratio {:.2})",
        median(t_value.clone()),
        median(t_block.clone()),
        median(t_value) / median(t_block)
    );
    let size = |p: &PathBuf| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    let base = median(t_write[1].clone());
    for (k, n) in names.iter().enumerate() {
        let w = median(t_write[k].clone());
        println!(
            "  {n:<17} {:>12} bytes ({:.1} MB)  write {w:.4} (x{:.2} of write_contiguous)  read back {:.4}",
            size(&out[k]),
            size(&out[k]) as f64 / 1e6,
            w / base,
            median(t_back[k].clone())
        );
    }
    if std::env::var_os("PFEM_BENCH_KEEP").is_none() {
        for p in &out {
            let _ = std::fs::remove_file(p);
        }
    } else {
        for p in &out {
            println!("  kept {}", p.display());
        }
    }
}
