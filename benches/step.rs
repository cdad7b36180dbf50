//! Benchmark of a warm load step of the punched strip, stage by stage, with
//! the fresh path measured beside it in the same process on the same input.
//!
//! `cargo bench --bench step -- [--scene PATH] [--spacing H] [--steps K] [--count N] [--set KEY=VALUE ...]
//! [--no-fresh] [--threads T] [--factor-threads T] [--malloc-default]`
//! (defaults: pipelines/punched-strip/scene.toml, spacing 0.04255319149 mm (235 cells across)
//! particles, K = 5 measured steps of N = 40 in the scene, the fresh path run, all cores).
//! `--no-fresh` skips the fresh path (the 1e6 case of the scaling table);
//! `--export-matrix PATH` writes the last step's last matrix at the end (format of
//! `benches/solve.rs --export-matrix`, for scripts/bench_cholmod.sh);
//! `--threads T` sizes the thread pool as `pfem --threads T` does;
//! `--factor-threads T` sets the factorisation's threads as
//! `pfem --factor-threads T` does (default 1);
//! `--malloc-default` leaves glibc's malloc settings as they are (`pfem` and
//! the bench otherwise keep freed memory: `pfem::cli::keep_freed_memory`);
//! `--carried` also times, at each warm step, the symbolic and numeric
//! factorisation of its last matrix with the node order of the previous
//! step's AMD and with that of step 1's ([`Reuse::last_node_order`],
//! [`Reuse::time_last_factorization_in`]): what an elimination order carried
//! from step to step would cost and save (the solve itself is unchanged).
//!
//! After each warm step it also times one numeric factorisation of that
//! step's last matrix ([`Reuse::keep_matrix`], [`Reuse::time_last_factorization`]:
//! the same pattern, ordering and thread count as the solve), and prints
//! the step file's size, the Newton iterations and the ratio
//! `step / ((iterations + 1) x factorisation)`. The last line,
//! `scaling particles=... detect=...`, holds the medians over the warm steps
//! for `scripts/bench_step.sh`'s scaling table (log-log slopes over 1e4, 1e5,
//! 1e6 particles). Step 1 starts cold; every later step is warm: detect
//! repairs the previous step's Delaunay triangulation ([`GeomCache`]), mesh
//! takes detect's alpha-complex, solve keeps the assembly pattern and the
//! symbolic factorisation while the mesh is unchanged ([`Reuse`]). For each
//! warm step the same input is also run fresh (new caches) and the results are
//! checked to be identical. Printed: per step and stage the seconds of both
//! paths, then medians over the warm steps and the ratios warm/fresh.
//! `scripts/bench_step.sh` runs it; the table is in docs/benchmarks-step.md.

mod common;
use common::{arg, export_lower_csc, median, time};
use std::path::PathBuf;
use std::time::Instant;

use pfem::mechanics::linear_solver::FactorTiming;
use pfem::mechanics::newton::Reuse;
use pfem::pipeline::{self, detect, mesh, project, solve, GeomCache, Loaded, Report};
use pfem::state::State;

/// CPU seconds (user + system) of this process so far, all threads
/// (`getrusage(RUSAGE_SELF)`). With `--threads 1` every stage runs on one
/// thread, so a stage's CPU time is its work, whatever else the machine runs.
fn cpu() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    s(u.ru_utime) + s(u.ru_stime)
}

/// Provenance as `pfem run` stamps it (the input hash is the previous
/// state's recorded data hash): with the data hash for the step file
/// (`hashed`, project's output), without it for the states handed on in
/// memory (detect, mesh, solve: [`pfem::state::provenance::stamp_in_memory`]);
/// returns the seconds it took (mostly the data hash). `pfem run` computes
/// the step file's hash on its writer thread, beside the next step's
/// detect; the bench times it here, on the main thread, as `hash`.
fn stamp(st: &mut State, rep: &Report, input: &State, hashed: bool) -> f64 {
    let t = Instant::now();
    let input_hash = input.attr_str("/provenance", "data_hash").unwrap_or("").to_string();
    let rec = pfem::state::provenance::Record {
        stage: rep.stage.as_str(),
        step: rep.step,
        command_line: "bench",
        parameters: rep.parameters.clone(),
        input_hash,
        options: None,
    };
    if hashed {
        pfem::state::provenance::stamp(st, rec);
    } else {
        pfem::state::provenance::stamp_in_memory(st, rec);
    }
    t.elapsed().as_secs_f64()
}

/// The parts of a warm solve, medians printed per warm step and in the
/// `scaling` line as `s_NAME=` ([`Reuse::last_timings`]): `solve_step`'s
/// setup (of it: the pattern cache), tangent assembly, residual-only
/// evaluations, symbolic factorisation (the wait for it, when it runs on a
/// thread of its own) and numeric factorisations, triangular solves, the
/// solver's copies and checks, the end state (`finish`), the rest of the
/// Newton loop, and what `solve::run` does around `solve_step` (reading the
/// fields, the end state's eigenvalues, writing the solution into the state).
const SOLVE_PARTS: [&str; 11] = [
    "setup",
    "pattern",
    "assembly",
    "residual",
    "symbolic",
    "numeric",
    "triangular",
    "solver_other",
    "finish",
    "newton_other",
    "stage",
];

fn main() {
    // As `pfem` does (`--malloc-default`: glibc's own settings, for the
    // comparison in docs/benchmarks-step.md).
    if !std::env::args().any(|a| a == "--malloc-default") {
        pfem::cli::keep_freed_memory();
    }
    if let Some(t) = arg("--threads") {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.parse().expect("--threads T"))
            .build_global()
            .expect("thread pool");
    }
    if let Some(t) = arg("--factor-threads") {
        pfem::pipeline::solve::set_factor_threads(t.parse().expect("--factor-threads T"));
    }
    let threads = rayon::current_num_threads();
    let factor_threads = pfem::pipeline::solve::factor_threads();
    let fresh = !std::env::args().any(|a| a == "--no-fresh");
    let carried = std::env::args().any(|a| a == "--carried");
    // The node orders of the previous step's and step 1's AMD (`--carried`).
    let (mut prev_order, mut first_order): (Option<Vec<usize>>, Option<Vec<usize>>) = (None, None);
    let spacing = arg("--spacing").unwrap_or_else(|| "0.04255319149".into());
    let steps: u32 = arg("--steps").and_then(|s| s.parse().ok()).unwrap_or(5);
    let count = arg("--count").unwrap_or_else(|| "40".into());
    let scene_rel = arg("--scene").unwrap_or_else(|| "pipelines/punched-strip/scene.toml".into());
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(&scene_rel);
    let mut sets = vec![format!("particles.spacing={spacing}"), format!("steps.count={count}")];
    let argv: Vec<String> = std::env::args().collect();
    sets.extend(argv.windows(2).filter(|w| w[0] == "--set").map(|w| w[1].clone()));
    let (mut st, rep, _) = pipeline::init(&scene, &sets).expect("init");
    let empty = State::new();
    stamp(&mut st, &rep, &empty, true);
    let particles = rep.summary_value()["particles"].as_u64().unwrap_or(0);
    println!(
        "{scene_rel} {sets:?}, spacing {spacing} mm: {particles} particles, {count} steps in the scene, {steps} measured, {threads} threads{}",
        if fresh { "" } else { ", fresh path not run" }
    );
    let dir = tempfile::tempdir().unwrap();
    let mut geom = GeomCache::default();
    let mut reuse = Reuse::default();
    reuse.keep_matrix(true);
    // columns: detect, mesh, solve, project, hash, write (warm) | detect, mesh, solve (fresh)
    let mut rows: Vec<[f64; 9]> = Vec::new();
    // per warm step: file bytes, Newton iterations, factorisation (s), its fill
    let mut extra: Vec<(u64, u64, f64, FactorTiming)> = Vec::new();
    // per warm step: the solve's parts (see SOLVE_PARTS)
    let mut solve_parts: Vec<[f64; 11]> = Vec::new();
    // per warm step: CPU seconds of detect, mesh, solve, project, hash, write, fact
    let mut cpus: Vec<[f64; 7]> = Vec::new();
    println!(
        "{:>4} | {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} | {:>8} {:>4} {:>8} {:>6} | mesh same, symbolic reused, delaunay",
        "step", "detect", "mesh", "solve", "project", "hash", "write", "detect0", "mesh0", "solve0", "MB", "its", "fact", "ratio"
    );
    let mut st = Loaded::new(st).expect("a valid state");
    for step in 1..=steps {
        // The warm path, as `pfem run` takes it: each stage's output moves on to the next stage.
        let c0 = cpu();
        let ((mut d, rd), t_det) = time(|| detect::run(&st, &Default::default(), &mut geom).expect("detect"));
        let c_det = cpu() - c0;
        let c0 = cpu();
        let mut t_hash = stamp(&mut d.state, &rd, &st.state, false);
        let mut c_hash = cpu() - c0;
        // The fresh path needs the same inputs: copies made outside the timings.
        let d_in = d.clone();
        let c0 = cpu();
        let ((mut m, rm), t_mesh) = time(|| mesh::run(d, &geom).expect("mesh"));
        let c_mesh = cpu() - c0;
        let c0 = cpu();
        t_hash += stamp(&mut m.state, &rm, &d_in.state, false);
        c_hash += cpu() - c0;
        let m_in = m.clone();
        let c0 = cpu();
        let ((mut s, rs), t_solve) = time(|| solve::run(m, &Default::default(), &mut reuse).expect("solve"));
        let c_solve = cpu() - c0;
        let tm = reuse.last_timings;
        let c0 = cpu();
        t_hash += stamp(&mut s.state, &rs, &m_in.state, false);
        c_hash += cpu() - c0;
        let s_state = s.state.clone();
        let c0 = cpu();
        let ((mut p, rp), t_proj) = time(|| project::run(s).expect("project"));
        let c_proj = cpu() - c0;
        let c0 = cpu();
        t_hash += stamp(&mut p.state, &rp, &s_state, true);
        c_hash += cpu() - c0;
        let file = dir.path().join(format!("step-{step:04}.h5"));
        let c0 = cpu();
        let (_, t_write) = time(|| p.state.write_as(&file, p.compression()).expect("write"));
        let c_write = cpu() - c0;
        let bytes = std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0);
        let iterations = rs.summary_value()["iterations"].as_u64().unwrap_or(0);
        // One numeric factorisation of the step's last matrix, as the solve did it.
        let c0 = cpu();
        let ft = if step > 1 {
            Some(
                reuse
                    .time_last_factorization(factor_threads)
                    .expect("a kept matrix")
                    .expect("factorisation"),
            )
        } else {
            None
        };
        if carried {
            // This step's own AMD order, by nodes: the check that the node
            // order keeps AMD's fill (ratio 1 up to the grouping of a node's
            // two equations).
            let own = reuse.last_node_order();
            for (what, order) in [
                ("this step's", &own),
                ("previous step's", &prev_order),
                ("step 1's", &first_order),
            ] {
                if let (Some(o), Some(f)) = (order, ft) {
                    let c = reuse
                        .time_last_factorization_in(o, factor_threads)
                        .expect("a kept matrix")
                        .expect("factorisation");
                    println!(
                        "       carried order ({what} AMD): symbolic {:.4} s (AMD {:.4}), numeric {:.4} s (AMD {:.4}), nnz(L) {} ({:.4} of AMD's), flops {:.4e} ({:.4} of AMD's)",
                        c.symbolic, f.symbolic, c.numeric, f.numeric, c.nnz_l, c.nnz_l as f64 / f.nnz_l as f64,
                        c.flops, c.flops / f.flops
                    );
                }
            }
            prev_order = own;
            if first_order.is_none() {
                first_order = prev_order.clone();
            }
        }
        // CPU seconds of the timing's symbolic + numeric factorisation; the
        // numeric part's share of it is taken as its wall-time share.
        let c_fact = ft.map_or(f64::NAN, |f| (cpu() - c0) * f.numeric / (f.numeric + f.symbolic));
        let step_s = t_det + t_mesh + t_solve + t_proj + t_hash + t_write;
        // The fresh path on the same input: new caches, same results.
        let (t_det0, t_mesh0, t_solve0) = if fresh {
            let ((mut d0, rd0), t_det0) =
                time(|| detect::run(&st, &Default::default(), &mut GeomCache::default()).expect("detect"));
            stamp(&mut d0.state, &rd0, &st.state, false);
            let d0_hash = d0.state.data_hash();
            let ((mut m0, rm0), t_mesh0) = time(|| mesh::run(d0, &GeomCache::default()).expect("mesh"));
            stamp(&mut m0.state, &rm0, &d_in.state, false);
            for (a, b, what) in [
                (d_in.state.data_hash(), d0_hash, "detect"),
                (m_in.state.data_hash(), m0.state.data_hash(), "mesh"),
            ] {
                assert_eq!(a, b, "step {step}: the warm path changed {what}");
            }
            let ((mut s0, rs0), t_solve0) =
                time(|| solve::run(m_in.clone(), &Default::default(), &mut Reuse::default()).expect("solve"));
            stamp(&mut s0.state, &rs0, &m_in.state, false);
            assert!(
                s0.state.data_hash() == s_state.data_hash(),
                "step {step}: reusing the factorisation changed the solution"
            );
            (t_det0, t_mesh0, t_solve0)
        } else {
            (f64::NAN, f64::NAN, f64::NAN)
        };
        let same_mesh = st.state.get("/mesh/triangles").is_some()
            && st.state.get("/mesh/triangles") == m_in.state.get("/mesh/triangles");
        let fact = ft.map_or(f64::NAN, |f| f.numeric);
        println!(
            "{step:>4} | {t_det:8.4} {t_mesh:8.4} {t_solve:8.3} {t_proj:8.4} {t_hash:8.4} {t_write:8.4} | {t_det0:8.4} {t_mesh0:8.4} {t_solve0:8.3} | {:>8.2} {iterations:>4} {fact:>8.3} {:>6.2} | {same_mesh}, {}, {}",
            bytes as f64 / 1e6,
            step_s / ((iterations + 1) as f64 * fact),
            rs.summary_value()["symbolic_reused"], rd.summary_value().get("delaunay").cloned().unwrap_or_default()
        );
        // Where the solve went: solve_step's parts, and the stage around it.
        let newton_other = tm.total - tm.setup - tm.finish - tm.assembly - tm.residual - tm.symbolic - tm.factor_solve;
        let parts = [
            tm.setup,
            tm.pattern,
            tm.assembly,
            tm.residual,
            tm.symbolic,
            tm.numeric,
            tm.triangular,
            tm.factor_solve - tm.numeric - tm.triangular,
            tm.finish,
            newton_other,
            t_solve - tm.total,
        ];
        println!(
            "       solve: setup {:.4} (pattern {:.4}) | assembly {:.4} ({} tangents, {} with their state's evaluation) | residual {:.4} ({} evaluations) | \
             symbolic {:.4} (own thread {:.4}) | numeric {:.4} | triangular {:.4} | solver other {:.4} | finish {:.4} | newton other {:.4} | \
             stage outside solve_step {:.4}",
            parts[0], parts[1], parts[2], tm.solves, tm.fused, parts[3], tm.residuals, parts[4], tm.symbolic_background, parts[5], parts[6], parts[7],
            parts[8], parts[9], parts[10]
        );
        println!(
            "       cpu [s]: detect {c_det:.4} mesh {c_mesh:.4} solve {c_solve:.3} project {c_proj:.4} hash {c_hash:.4} write {c_write:.4} fact {c_fact:.3}"
        );
        if let Some(ft) = ft {
            cpus.push([c_det, c_mesh, c_solve, c_proj, c_hash, c_write, c_fact]);
            solve_parts.push(parts);
            rows.push([
                t_det, t_mesh, t_solve, t_proj, t_hash, t_write, t_det0, t_mesh0, t_solve0,
            ]);
            extra.push((bytes, iterations, fact, ft));
        }
        st = p;
    }
    let col = |k: usize| median(rows.iter().map(|r| r[k]).collect());
    let warm_geo = median(rows.iter().map(|r| r[0] + r[1]).collect());
    let fresh_geo = median(rows.iter().map(|r| r[6] + r[7]).collect());
    println!("\nmedians over the {} warm steps (s):", rows.len());
    println!(
        "  warm : detect {:.4}  mesh {:.4}  solve {:.3}  project {:.4}  hash {:.4}  write {:.4}",
        col(0),
        col(1),
        col(2),
        col(3),
        col(4),
        col(5)
    );
    if fresh {
        println!("  fresh: detect {:.4}  mesh {:.4}  solve {:.3}", col(6), col(7), col(8));
        println!(
            "  detect + mesh: warm {warm_geo:.4}, fresh {fresh_geo:.4}, ratio warm/fresh {:.3}",
            warm_geo / fresh_geo
        );
        println!(
            "  solve: reused {:.3}, fresh {:.3}, ratio {:.3}",
            col(2),
            col(8),
            col(2) / col(8)
        );
    }
    let step_s = median(rows.iter().map(|r| r[..6].iter().sum()).collect());
    let step_nowrite = median(rows.iter().map(|r| r[..5].iter().sum()).collect());
    let its = median(extra.iter().map(|e| e.1 as f64).collect());
    let fact = median(extra.iter().map(|e| e.2).collect());
    let bytes = median(extra.iter().map(|e| e.0 as f64).collect());
    let ratios: Vec<f64> = rows
        .iter()
        .zip(&extra)
        .map(|(r, e)| r[..6].iter().sum::<f64>() / ((e.1 + 1) as f64 * e.2))
        .collect();
    let ratio = median(ratios.clone());
    let ft = extra.last().map(|e| e.3).expect("a warm step (--steps of at least 2)");
    println!(
        "  step (all stages, write included) {step_s:.3} s, without the write {step_nowrite:.3} s; Newton iterations {its}; \
         one numeric factorisation {fact:.3} s ({factor_threads} threads); step / ((iterations + 1) x factorisation) = {ratio:.2} \
         (per step {ratios:.2?}); file {:.2} MB",
        bytes / 1e6
    );
    println!(
        "  fill: nnz(L) {} exact, {} stored by faer's symbolic factorisation (x{:.3}), nnz(A) {}, {:.3e} flops",
        ft.nnz_l,
        ft.stored,
        ft.stored as f64 / ft.nnz_l as f64,
        ft.nnz_a,
        ft.flops
    );
    if let Some(p) = ft.supernodes {
        println!(
            "  supernodes: {} (columns: largest {}, median {}, 99th percentile {}); {} dense updates, {} above faer's \
             parallel threshold with {:.1} % of the update flops; updates {:.3e}, diagonal blocks + solves {:.3e} flops",
            p.count,
            p.largest,
            p.median_cols,
            p.p99_cols,
            p.updates,
            p.parallel_updates,
            100.0 * p.parallel_update_flops / p.update_flops,
            p.update_flops,
            p.diagonal_flops
        );
    }
    let part = |k: usize| median(solve_parts.iter().map(|r| r[k]).collect());
    println!(
        "  solve's parts: {}",
        SOLVE_PARTS
            .iter()
            .enumerate()
            .map(|(k, name)| format!("{name} {:.4}", part(k)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let mut parts_kv: String = SOLVE_PARTS
        .iter()
        .enumerate()
        .map(|(k, name)| format!(" s_{name}={:.6}", part(k)))
        .collect();
    let cpu_col = |k: usize| median(cpus.iter().map(|r| r[k]).collect());
    for (k, name) in ["detect", "mesh", "solve", "project", "hash", "write", "fact"]
        .iter()
        .enumerate()
    {
        parts_kv.push_str(&format!(" cpu_{name}={:.6}", cpu_col(k)));
    }
    parts_kv.push_str(&format!(
        " cpu_step={:.6}",
        median(cpus.iter().map(|r| r[..6].iter().sum()).collect())
    ));
    println!(
        "scaling{parts_kv} particles={particles} threads={threads} detect={:.6} mesh={:.6} solve={:.6} project={:.6} hash={:.6} write={:.6} \
         step={step_s:.6} step_nowrite={step_nowrite:.6} fact={fact:.6} iterations={its} ratio={ratio:.4} bytes={bytes} \
         nnz_l={} stored={} nnz_a={} flops={:.6e} equations={}",
        col(0),
        col(1),
        col(2),
        col(3),
        col(4),
        col(5),
        ft.nnz_l,
        ft.stored,
        ft.nnz_a,
        ft.flops,
        reuse.last_matrix().map_or(0, |(p, _)| p.n_eq())
    );
    if let Some(path) = arg("--export-matrix") {
        let (p, v) = reuse
            .last_matrix()
            .expect("the last step's matrix (kept by keep_matrix)");
        export_lower_csc(&path, p.matrix(v));
    }
}
