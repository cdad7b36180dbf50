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
