//! Helpers shared by the geometry tests (`geom_alpha`, `geom_warm`) and the
//! stress tests (`stress_common` re-exports [`Rng`]), included with
//! `#[path = "geom_common.rs"] mod gc;`; compiled on its own it has no tests.
#![allow(dead_code)]

/// splitmix64: a deterministic, seeded generator.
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
}

/// Triangles with their indices renamed by `map`, in canonical form
/// (counter-clockwise, smallest index first, sorted).
pub fn canon_tris(tris: &[[u32; 3]], map: &[u32]) -> Vec<[u32; 3]> {
    let mut v: Vec<[u32; 3]> = tris
        .iter()
        .map(|t| {
            let m = t.map(|i| map[i as usize]);
            let k = (0..3).min_by_key(|&k| m[k]).unwrap();
            [m[k], m[(k + 1) % 3], m[(k + 2) % 3]]
        })
        .collect();
    v.sort();
    v
}
