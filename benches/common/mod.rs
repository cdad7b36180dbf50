//! Shared by the benchmarks (`mod common;`; the seeded generator is
//! `pfem::testing::Rng`).

/// Median of the samples (NaN for none).
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The value after the command-line argument `name` (`--m 316`), if any.
#[allow(dead_code)] // used by the step and state-file benches only
pub fn arg(name: &str) -> Option<String> {
    let a: Vec<String> = std::env::args().collect();
    a.iter().position(|x| x == name).and_then(|i| a.get(i + 1).cloned())
}

/// `f()` and its wall time in seconds.
#[allow(dead_code)] // used by the step and state-file benches only
pub fn time<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = std::time::Instant::now();
    let r = f();
    (r, t.elapsed().as_secs_f64())
}

/// Writes the lower triangle of the symmetric `a` (both triangles stored)
/// in the format of `benches/solve.rs --export-matrix`: little-endian `n`,
/// `nnz` (u64), the column pointers (`n + 1` i64), the row indices (`nnz`
/// i64, sorted in each column), the values (`nnz` f64). Read by
/// `benches/solve.rs --factor-matrix` and scripts/cholmod_factor.c.
#[allow(dead_code)] // used by the solve and step benches only
pub fn export_lower_csc(path: &str, a: faer::sparse::SparseColMatRef<'_, usize, f64>) {
    let n = a.ncols();
    let mut col_ptr = vec![0i64; n + 1];
    let mut rows: Vec<i64> = Vec::new();
    let mut vals: Vec<f64> = Vec::new();
    for j in 0..n {
        let mut col: Vec<(usize, f64)> = a
            .row_idx_of_col(j)
            .zip(a.val_of_col(j))
            .filter(|(i, _)| *i >= j)
            .map(|(i, v)| (i, *v))
            .collect();
        col.sort_by_key(|e| e.0);
        rows.extend(col.iter().map(|e| e.0 as i64));
        vals.extend(col.iter().map(|e| e.1));
        col_ptr[j + 1] = rows.len() as i64;
    }
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("create matrix file"));
    use std::io::Write;
    f.write_all(&(n as u64).to_le_bytes()).unwrap();
    f.write_all(&(rows.len() as u64).to_le_bytes()).unwrap();
    for v in &col_ptr {
        f.write_all(&v.to_le_bytes()).unwrap();
    }
    for v in &rows {
        f.write_all(&v.to_le_bytes()).unwrap();
    }
    for v in &vals {
        f.write_all(&v.to_le_bytes()).unwrap();
    }
    eprintln!("exported {path}: n={n} nnz(lower)={}", rows.len());
}
