//! Benchmark of the geometric core: detect (Delaunay + h_min + alpha-shape
//! classification) + mesh (quality report, pieces, free particles, dangling
//! segments), at 1e4, 1e5, 1e6 particles.
//!
//! `cargo bench --bench geometry` runs every case in one process and prints a
//! table (median of several runs). `scripts/bench_geometry.sh` runs one case per
//! process (for honest peak RSS) next to the numpy/scipy peer
//! `scripts/bench_geometry_peer.py`, which reads the same points from the file
//! this binary writes with `--write`.
//!
//! Options: `--kind uniform|jitter|grid --n N --runs K [--write FILE]`.
//!
//! Warm start (`--warm random|neck`, with `--kind jitter|grid`): the previous
//! step's triangulation of the point set (not timed) is repaired by
//! [`pfem::geometry::delaunay::retriangulate`] after one load step's motion, next to the
//! fresh [`triangulate`] of the moved points, alternating in the same process;
//! the warm result is checked equal to the fresh one. Motions (spacing 1):
//! * `random`: every point moved by `U(-1e-3, 1e-3)` in x and y (seed 44);
//! * `neck`: a smooth load step of a strip in tension, `x' = 1.002 x + 0.001 y`,
//!   `y' = c + (y - c)(1 - 0.002 exp(-((x - L/2)/(L/6))^2))` about the mid-line
//!   `c` (a strain increment of about 2e-3 with necking; the straight sides of
//!   the grid become reflex).
//! * `none`: no motion (the warm time is then an upper bound of what the
//!   tie-break Lawson pass adds to the fresh build: a sweep over all edges).
//!
//! The classification and mesh report after the triangulation are the same
//! for both paths and timed once per run, so the table gives the Delaunay
//! ratio and the detect + mesh ratio.
//!
//! Point sets (deterministic, spacing about 1):
//! * `uniform`: N points uniform in `[0, sqrt N]^2` (splitmix64, seed 42);
//!   `r = 1.0` (a random set's `h_min` is far below the spacing, so
//!   `alpha * h_min` would mesh nothing).
//! * `jitter`: `m x m` grid (`m = round(sqrt N)`), each point moved by
//!   `U(-0.1, 0.1)` in x and y (seed 43); `r = 1.3 h_min`.
//! * `grid`: exact `m x m` integer grid; `r = 1.3 h_min = 1.3`.
//! * `shuffled`: the `jitter` points in a random order (Fisher-Yates, seed 45),
//!   as a file of particles from another program may come; `r = 1.3 h_min`.
//!
//! Baseline (`--baseline --kind K --n N --runs R`): what a user would write
//! with spade instead of pfem's detect, in one process without I/O: spade's
//! bulk load, `h_min` as the shortest edge, and the same alpha classification
//! (triangles with `R <= r`, regular and singular segments, with pfem's exact
//! predicates) on spade's own half-edge structure, no canonical form. Its
//! triangle and segment sets are checked equal to pfem's (`alpha_shape_of`) once,
//! outside the timing. Interleaved with it, pfem's own detect without I/O as
//! `pfem detect` runs it (the triangulation before its canonical form, `h_min`,
//! the parallel classification), checked equal too: the line ends with its
//! time and the ratio pfem / spade. `--csv FILE` writes the points as `x,y` rows (shortest
//! round-trip decimals) for `pfem init` (`shape = "file"`), so `pfem detect` runs on
//! exactly the same points (`scripts/bench_geometry.sh`, the peers' part).

mod common;
use common::median;
use std::io::Write;
use std::time::Instant;

use pfem::geometry::alpha_shape::{alpha_shape_of, alpha_shape_unordered};
use pfem::geometry::delaunay::{retriangulate, triangulate, triangulate_counting, triangulate_unordered};
use pfem::geometry::predicates::{circumradius_le, edge_le_2r, strictly_in_diametral_circle};
use pfem::geometry::topology::mesh_report;
use pfem::testing::{self, Rng};
use pfem::Point;

fn points(kind: &str, n: usize) -> Vec<Point> {
    match kind {
        "uniform" => testing::uniform(n, (n as f64).sqrt(), &mut Rng(42)),
        "jitter" | "grid" => {
            let m = (n as f64).sqrt().round() as usize;
            let g = testing::grid(m, m, 1.0);
            if kind == "jitter" {
                testing::jitter(&g, 0.1, &mut Rng(43))
            } else {
                g
            }
        }
        "shuffled" => {
            let mut p = points("jitter", n);
            Rng(45).shuffle(&mut p);
            p
        }
        _ => panic!("unknown kind {kind} (uniform | jitter | grid | shuffled)"),
    }
}

struct Timing {
    cpu: f64,
    delaunay: f64,
    classify: f64,
    mesh: f64,
    total: f64,
    n_tri: usize,
    n_seg: usize,
    n_pieces: usize,
}

/// CPU time (user + system) of this process in seconds, from /proc/self/stat
/// (clock ticks of 10 ms); less sensitive than wall time to other load on the
/// machine. 0 if unavailable.
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            // fields after the ")" of the command name: state is field 3, utime 14, stime 15
            let rest = &s[s.rfind(')')? + 2..];
            let f: Vec<&str> = rest.split_whitespace().collect();
            let ut: f64 = f.get(11)?.parse().ok()?;
            let st: f64 = f.get(12)?.parse().ok()?;
            Some((ut + st) / 100.0)
        })
        .unwrap_or(0.0)
}

fn run_once(kind: &str, pts: &[Point]) -> Timing {
    let c0 = cpu_seconds();
    let t0 = Instant::now();
    let tri = triangulate(pts).expect("valid points");
    let hmin = tri.shortest_edge(pts);
    let t1 = Instant::now();
    let r = if kind == "uniform" { 1.0 } else { 1.3 * hmin };
    let shape = alpha_shape_of(&tri, pts, r).expect("valid r");
    drop(tri);
    let t2 = Instant::now();
    let rep = mesh_report(pts, &shape.triangles, &shape.segments);
    let t3 = Instant::now();
    let c3 = cpu_seconds();
    Timing {
        cpu: c3 - c0,
        delaunay: (t1 - t0).as_secs_f64(),
        classify: (t2 - t1).as_secs_f64(),
        mesh: (t3 - t2).as_secs_f64(),
        total: (t3 - t0).as_secs_f64(),
        n_tri: shape.triangles.len(),
        n_seg: shape.segments.len(),
        n_pieces: rep.n_pieces,
    }
}

fn peak_rss_bytes() -> u64 {
    // VmHWM from /proc/self/status (Linux); 0 if unavailable
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|k| k.parse::<u64>().ok()))
        })
        .map_or(0, |kb| kb * 1024)
}

fn case(kind: &str, n: usize, runs: usize, write: Option<&str>) {
    let pts = points(kind, n);
    if let Some(path) = write {
        let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("create points file"));
        for p in &pts {
            f.write_all(&p[0].to_le_bytes()).unwrap();
            f.write_all(&p[1].to_le_bytes()).unwrap();
        }
    }
    let ts: Vec<Timing> = (0..runs).map(|_| run_once(kind, &pts)).collect();
    let last = ts.last().unwrap();
    let med = |f: fn(&Timing) -> f64| median(ts.iter().map(f).collect());
    println!(
        "ours {:8} {:>8} runs {:2}  total {:8.4} s  cpu {:8.3} s  (delaunay {:7.4}  classify {:7.4}  mesh {:7.4})  tri {:8} seg {:7} pieces {:4}  peakRSS {:7.1} MB",
        kind,
        pts.len(),
        runs,
        med(|t| t.total),
        med(|t| t.cpu),
        med(|t| t.delaunay),
        med(|t| t.classify),
        med(|t| t.mesh),
        last.n_tri,
        last.n_seg,
        last.n_pieces,
        peak_rss_bytes() as f64 / 1e6
    );
}

#[derive(Clone, Copy)]
struct Vtx {
    pos: spade::Point2<f64>,
    idx: u32,
}

impl spade::HasPosition for Vtx {
    type Scalar = f64;
    fn position(&self) -> spade::Point2<f64> {
        self.pos
    }
}

/// The baseline: spade's bulk load, `h_min` = the shortest edge, `r = 1.3 h_min`
/// (`uniform`: 1.0) and the alpha classification on spade's half-edges.
/// Returns the complex's triangles (ccw, as spade gives them) and the segments.
fn spade_detect(kind: &str, pts: &[Point]) -> (Vec<[u32; 3]>, Vec<[u32; 2]>) {
    use spade::handles::FixedFaceHandle;
    use spade::{DelaunayTriangulation, Triangulation as _};
    let verts: Vec<Vtx> = pts
        .iter()
        .enumerate()
        .map(|(i, p)| Vtx {
            pos: spade::Point2::new(p[0], p[1]),
            idx: i as u32,
        })
        .collect();
    let dt: DelaunayTriangulation<Vtx> = DelaunayTriangulation::bulk_load(verts).expect("valid points");
    let p = |v: u32| pts[v as usize];
    let mut best2 = f64::INFINITY;
    for e in dt.undirected_edges() {
        let [a, b] = e.vertices().map(|v| v.data().idx);
        let (pa, pb) = (p(a), p(b));
        best2 = best2.min((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2));
    }
    let hmin = best2.sqrt();
    let r = if kind == "uniform" { 1.0 } else { 1.3 * hmin };
    let mut inside = vec![false; dt.num_all_faces()];
    let mut tris = Vec::new();
    for f in dt.inner_faces() {
        let t = f.vertices().map(|v| v.data().idx);
        if circumradius_le(p(t[0]), p(t[1]), p(t[2]), r) {
            inside[f.fix().index()] = true;
            tris.push(t);
        }
    }
    let is_in = |f: FixedFaceHandle<spade::handles::PossiblyOuterTag>| inside[f.index()];
    let mut segs = Vec::new();
    for e in dt.undirected_edges() {
        let h = e.as_directed();
        let (l, r_) = (h.face(), h.rev().face());
        let (a, b) = (h.from().data().idx, h.to().data().idx);
        match (is_in(l.fix()), is_in(r_.fix())) {
            (true, false) => segs.push([a, b]),
            (false, true) => segs.push([b, a]),
            (true, true) => {}
            (false, false) => {
                if !edge_le_2r(p(a), p(b), r) {
                    continue;
                }
                let gabriel = [h, h.rev()].iter().all(|d| match d.face().as_inner() {
                    Some(_) => !strictly_in_diametral_circle(p(a), p(b), p(d.prev().from().data().idx)),
                    None => true,
                });
                if gabriel {
                    segs.push([a.min(b), a.max(b)]);
                }
            }
        }
    }
    (tris, segs)
}

/// pfem's detect without I/O, as `pfem detect` runs it: the triangulation
/// before its canonical form, `h_min` = its shortest edge, the alpha
/// classification (parallel over rayon's pool).
fn pfem_detect(kind: &str, pts: &[Point]) -> (usize, Vec<[u32; 2]>) {
    let tri = triangulate_unordered(pts).expect("valid points");
    let hmin = tri.shortest_edge();
    let r = if kind == "uniform" { 1.0 } else { 1.3 * hmin };
    let shape = alpha_shape_unordered(&tri, r).expect("valid r");
    (shape.triangles.len(), shape.segments)
}

/// Times [`spade_detect`] `runs` times and, interleaved, [`pfem_detect`];
/// checks once that both found pfem's complex and segments (as sets).
fn baseline(kind: &str, n: usize, runs: usize) {
    let pts = points(kind, n);
    let (mut tw, mut tc) = (vec![], vec![]);
    let (mut pw, mut pc) = (vec![], vec![]);
    let mut last = None;
    let mut ours = None;
    for _ in 0..runs {
        let c0 = cpu_seconds();
        let t0 = Instant::now();
        let out = spade_detect(kind, &pts);
        tw.push(t0.elapsed().as_secs_f64());
        tc.push(cpu_seconds() - c0);
        last = Some(out);
        let c0 = cpu_seconds();
        let t0 = Instant::now();
        let out = pfem_detect(kind, &pts);
        pw.push(t0.elapsed().as_secs_f64());
        pc.push(cpu_seconds() - c0);
        ours = Some(out);
    }
    let (mut tris, mut segs) = last.unwrap();
    let tri = triangulate(&pts).expect("valid points");
    let hmin = tri.shortest_edge(&pts);
    let shape = alpha_shape_of(&tri, &pts, if kind == "uniform" { 1.0 } else { 1.3 * hmin }).expect("valid r");
    for t in tris.iter_mut() {
        let k = (0..3).min_by_key(|&k| t[k]).unwrap();
        *t = [t[k], t[(k + 1) % 3], t[(k + 2) % 3]];
    }
    tris.sort_unstable();
    segs.sort_unstable();
    assert!(tris == shape.triangles, "spade baseline: triangles differ from pfem's");
    assert!(segs == shape.segments, "spade baseline: segments differ from pfem's");
    let (n_complex, our_segs) = ours.unwrap();
    assert!(
        n_complex == shape.triangles.len() && our_segs == shape.segments,
        "pfem's unordered path differs from the canonical one"
    );
    println!(
        "spade {:8} {:>8} runs {:2}  total {:8.4} s  cpu {:8.3} s  tri {:8} seg {:7}  (equal to pfem's)  pfem in-process {:8.4} s  cpu {:8.3} s  ratio {:5.2}",
        kind,
        n,
        runs,
        median(tw.clone()),
        median(tc),
        tris.len(),
        segs.len(),
        median(pw.clone()),
        median(pc),
        median(pw) / median(tw)
    );
}

/// The points as `x,y` rows for a `shape = "file"` scene.
fn write_csv(kind: &str, n: usize, path: &str) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("create csv"));
    for p in points(kind, n) {
        writeln!(f, "{:?},{:?}", p[0], p[1]).unwrap();
    }
}

fn motion(kind: &str, pts: &[Point]) -> Vec<Point> {
    match kind {
        "random" => {
            let mut r = Rng(44);
            pts.iter()
                .map(|p| [p[0] + 1e-3 * (2.0 * r.f() - 1.0), p[1] + 1e-3 * (2.0 * r.f() - 1.0)])
                .collect()
        }
        "neck" => {
            let (mut xmax, mut ymin, mut ymax) = (f64::MIN, f64::MAX, f64::MIN);
            for p in pts {
                xmax = xmax.max(p[0]);
                ymin = ymin.min(p[1]);
                ymax = ymax.max(p[1]);
            }
            let (l, c) = (xmax, 0.5 * (ymin + ymax));
            pts.iter()
                .map(|p| {
                    let g = (-((p[0] - l / 2.0) / (l / 6.0)).powi(2)).exp();
                    [1.002 * p[0] + 0.001 * p[1], c + (p[1] - c) * (1.0 - 0.002 * g)]
                })
                .collect()
        }
        "none" => pts.to_vec(),
        _ => panic!("unknown motion {kind} (random | neck | none)"),
    }
}

fn warm_case(kind: &str, mot: &str, n: usize, runs: usize) {
    let p0 = points(kind, n);
    let prev = triangulate(&p0).expect("valid points");
    let pts = motion(mot, &p0);
    let tie_flips = triangulate_counting(&pts).expect("valid points").1;
    let (mut tf, mut tw, mut tcm, mut cf, mut cw) = (vec![], vec![], vec![], vec![], vec![]);
    let mut report = None;
    for _ in 0..runs {
        let c0 = cpu_seconds();
        let t0 = Instant::now();
        let fresh = triangulate(&pts).expect("valid points");
        let t1 = Instant::now();
        let c1 = cpu_seconds();
        let (warm, rep) = retriangulate(&prev, &pts).expect("valid points");
        let t2 = Instant::now();
        let c2 = cpu_seconds();
        assert!(warm == fresh, "warm != fresh");
        drop(fresh);
        let t3 = Instant::now();
        let hmin = warm.shortest_edge(&pts);
        let shape = alpha_shape_of(&warm, &pts, 1.3 * hmin).expect("valid r");
        let _ = mesh_report(&pts, &shape.triangles, &shape.segments);
        let t4 = Instant::now();
        tf.push((t1 - t0).as_secs_f64());
        tw.push((t2 - t1).as_secs_f64());
        tcm.push((t4 - t3).as_secs_f64());
        cf.push(c1 - c0);
        cw.push(c2 - c1);
        report = Some(rep);
    }
    let (f, w, cm) = (median(tf), median(tw), median(tcm));
    println!(
        "warm {:6} {:6} {:>8} runs {:2}  fresh {:7.4} s  warm {:7.4} s  ratio {:5.3}  (cpu {:6.3} / {:6.3})  classify+mesh {:7.4} s  detect+mesh ratio {:5.3}  fresh tie flips {}  [{}]",
        kind,
        mot,
        pts.len(),
        runs,
        f,
        w,
        w / f,
        median(cf),
        median(cw),
        cm,
        (w + cm) / (f + cm),
        tie_flips,
        report.unwrap()
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    if let Some(kind) = get("--kind") {
        let n: usize = get("--n").map_or(100_000, |s| s.parse().expect("--n N"));
        let runs: usize = get("--runs").map_or(3, |s| s.parse().expect("--runs K"));
        if let Some(path) = get("--csv") {
            write_csv(&kind, n, &path);
        } else if args.iter().any(|a| a == "--baseline") {
            baseline(&kind, n, runs);
        } else if let Some(mot) = get("--warm") {
            warm_case(&kind, &mot, n, runs);
        } else {
            case(&kind, n, runs, get("--write").as_deref());
        }
        return;
    }
    if args.iter().any(|a| a == "--warm") {
        println!("# warm start against fresh Delaunay, median of runs");
        for n in [10_000usize, 100_000] {
            for kind in ["jitter", "grid"] {
                for mot in ["random", "neck"] {
                    warm_case(kind, mot, n, 5);
                }
            }
        }
        return;
    }
    println!("# detect + mesh, median of runs (peak RSS is the process's so far)");
    for n in [10_000usize, 100_000, 1_000_000] {
        let runs = if n >= 1_000_000 { 3 } else { 5 };
        for kind in ["uniform", "jitter", "grid"] {
            case(kind, n, runs, None);
        }
    }
}
