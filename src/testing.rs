//! What the tests and benches of pfem share: one seeded random generator and
//! the point sets drawn with it, the small scene of `tests/fixtures/small.toml` (the Python tests read the
//! same file) and the lock that keeps in-process HDF5 access apart from
//! spawning `pfem`. Not part of the numerical API.

use std::sync::Mutex;

use crate::Point;

/// splitmix64: a deterministic, seeded generator (the one generator of the
/// unit tests, integration tests and benches).
#[derive(Clone, Debug)]
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn f(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [-1, 1).
    pub fn s(&mut self) -> f64 {
        2.0 * self.f() - 1.0
    }
    /// Uniform in 0..n.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    /// A uniformly chosen element of `v` (not empty).
    pub fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[self.below(v.len())]
    }
    /// Shuffles `v` in place (Fisher-Yates, from the last element down).
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            v.swap(i, self.below(i + 1));
        }
    }
}

/// The `nx x ny` grid of spacing `h` with a corner at the origin, row by
/// row: point `j nx + i` is `(i h, j h)`.
pub fn grid(nx: usize, ny: usize, h: f64) -> Vec<Point> {
    let mut v = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            v.push([i as f64 * h, j as f64 * h]);
        }
    }
    v
}

/// `n` points uniform in the square `[0, side)^2` (x, then y of each point).
pub fn uniform(n: usize, side: f64, rng: &mut Rng) -> Vec<Point> {
    (0..n).map(|_| [rng.f() * side, rng.f() * side]).collect()
}

/// Every point of `p` moved by `amp` times a uniform number in `[-1, 1)` in
/// x, then in y.
pub fn jitter(p: &[Point], amp: f64, rng: &mut Rng) -> Vec<Point> {
    p.iter().map(|q| [q[0] + amp * rng.s(), q[1] + amp * rng.s()]).collect()
}

/// A 5 x 5 particle block (spacing 1), bottom held, top pulled up in 4 steps:
/// 25 particles, 32 triangles (`tests/fixtures/small.toml`).
pub const SMALL_SCENE: &str = include_str!("../tests/fixtures/small.toml");

/// HDF5 opens files without `O_CLOEXEC`, so a `pfem` child spawned by one
/// test thread while another thread has a state file open inherits that file
/// descriptor and with it HDF5's `flock` lock, and the next `pfem` run on that
/// file fails with "unable to lock file". Every in-process HDF5 access and
/// every spawn (the fork) of a test process hold this lock; waiting for the
/// child does not.
static FORK_LOCK: Mutex<()> = Mutex::new(());

/// Run `f` (which opens HDF5 files in this process, or forks a `pfem` child)
/// while no other thread of the process does either.
pub fn with_h5<T>(f: impl FnOnce() -> T) -> T {
    let _g = FORK_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    f()
}

/// The connected pieces of `triangles` over `n` particles through shared
/// triangle sides, by breadth-first search, numbered in the order of their
/// smallest particle; a particle in no triangle a number of its own. The
/// brute-force oracle of `geometry::apart::particle_labels` (its unit tests
/// and `tests/cli/keep_apart.rs`).
pub fn connected_pieces(n: usize, triangles: &[[u32; 3]]) -> Vec<u32> {
    let mut adj = vec![Vec::new(); n];
    for t in triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            adj[a as usize].push(b as usize);
            adj[b as usize].push(a as usize);
        }
    }
    let mut label = vec![u32::MAX; n];
    let mut next = 0;
    for s in 0..n {
        if label[s] != u32::MAX {
            continue;
        }
        label[s] = next;
        let mut queue = std::collections::VecDeque::from([s]);
        while let Some(i) = queue.pop_front() {
            for &j in &adj[i] {
                if label[j] == u32::MAX {
                    label[j] = next;
                    queue.push_back(j);
                }
            }
        }
        next += 1;
    }
    label
}
