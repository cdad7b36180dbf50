//! The `pfem` command line (clap derive). `main` only calls [`main`] here.
//!
//! Every stage command reads a state file and writes one; arguments are
//! validated before any work; messages go to stderr as one line per error
//! chain; `--json` prints a machine-readable report on stdout. Exit codes are
//! those of [`crate::error`].
//!
//! One file per group of commands, each with clap and printing only (the work
//! is in [`crate::pipeline`]): `stage.rs` the stage commands (init, detect,
//! mesh, solve, project), `run.rs` the whole-run commands (run, resume,
//! archive, extract, separation), `inspect.rs` info, validate and diff,
//! `results.rs` the results table, `xdmf.rs` the XDMF sidecar.

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use serde_json::json;

use crate::error::Result;
use crate::pipeline::{self, Stage};
use crate::scene::{AlphaMethod, HMinMode};
use crate::state::diff::Tol;

mod inspect;
mod results;
mod run;
mod stage;
mod xdmf;

pub use crate::state::provenance::command_line;
pub use inspect::info_json;
pub use run::RunFlags;
pub use stage::{finish, Out};

#[derive(Parser, Debug)]
#[command(
    name = "pfem",
    version,
    about = "Particle finite element method for 2D large-strain solids (alpha-shape PFEM)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Threads for the element loops (and the symbolic factorisation's own
    /// thread); default: all cores. Every count gives the same results.
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub threads: Option<u16>,
    /// Threads for the sparse factorisation and its triangular solves only;
    /// default 1 (faer's parallel factorisation measured slower,
    /// docs/benchmarks-step.md). The element loops keep --threads.
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub factor_threads: Option<u16>,
}
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Make the step-0 state of a scene file.
    Init {
        scene: PathBuf,
        #[command(flatten)]
        out: Out,
        /// Override a scene key, e.g. `--set particles.spacing=0.5` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Detect the alpha-shape boundary of the current particles (starts a load step).
    Detect {
        input: PathBuf,
        #[command(flatten)]
        out: Out,
        /// alpha (r = alpha h_min); default: the scene's.
        #[arg(long, allow_negative_numbers = true)]
        alpha: Option<f64>,
        /// Where h_min comes from: the reference set (fixed) or the current one.
        #[arg(long = "h-min", value_enum)]
        h_min: Option<HMinMode>,
        /// Production Delaunay method or the paper's brute-force pair test.
        #[arg(long, value_enum)]
        method: Option<AlphaMethod>,
    },
    /// Mesh the detected body: the alpha-complex triangles.
    Mesh {
        input: PathBuf,
        #[command(flatten)]
        out: Out,
    },
    /// Solve the load step on the mesh (neo-Hooke, Newton); particles move.
    Solve {
        input: PathBuf,
        #[command(flatten)]
        out: Out,
        /// Relative residual tolerance; default: the scene's solver.tol.
        #[arg(long, allow_negative_numbers = true)]
        tol: Option<f64>,
        /// Newton iterations per sub-increment; default: solver.max_iter.
        #[arg(long = "max-iter")]
        max_iter: Option<u32>,
        /// Halvings of the step allowed; default: solver.max_cuts.
        #[arg(long = "max-cuts")]
        max_cuts: Option<u32>,
    },
    /// Project the Gauss-point F to the particles (the next step's F_old).
    Project {
        input: PathBuf,
        #[command(flatten)]
        out: Out,
    },
    /// Run a whole simulation: init and every load step, one state file per step.
    Run {
        scene: PathBuf,
        /// Run folder (created; must not hold a run already).
        #[arg(short = 'o', long = "output")]
        output: PathBuf,
        /// Override a scene key, e.g. `--set steps.count=5` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[command(flatten)]
        flags: RunFlags,
    },
    /// Continue a run from its last complete step file.
    Resume {
        /// Run folder written by `pfem run`.
        dir: PathBuf,
        /// Change a solver or output key from the next step on, e.g.
        /// `--set solver.max_cuts=16` (repeatable; keys: solver.tol,
        /// solver.max_iter, solver.max_cuts, output.fields, solver.predictor).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[command(flatten)]
        flags: RunFlags,
    },
    /// Pack every step of a run folder into one compressed file (a VTKHDF time series too).
    Archive {
        /// Run folder written by `pfem run`.
        dir: PathBuf,
        #[arg(short = 'o', long = "output")]
        output: PathBuf,
    },
    /// Write one step of an archive back out as a state file.
    Extract {
        archive: PathBuf,
        /// Load step to extract.
        #[arg(long)]
        step: u32,
        #[arg(short = 'o', long = "output")]
        output: PathBuf,
    },
    /// Separation analysis of a run: lost/gained segments per step, causes, first event.
    Separation {
        /// Run folder or archive file.
        run: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// The results table per step: load factor, prescribed displacement and
    /// reaction of every `[[bc]]`, energy, tool force, separation counts.
    #[command(long_about = results::LONG_ABOUT)]
    Results {
        /// A run folder, an archive, or one or more state files (init, solve or project outputs).
        #[arg(required = true, num_args = 1..)]
        src: Vec<PathBuf>,
        /// Print CSV: a header line, one line per step.
        #[arg(long, conflicts_with = "json")]
        csv: bool,
        /// Print a JSON array of objects, one per step, keys in column order.
        #[arg(long)]
        json: bool,
    },
    /// Write the XDMF sidecar (references, no copy) of a state, a run folder or an archive, for ParaView.
    #[command(long_about = xdmf::LONG_ABOUT)]
    Xdmf {
        /// A state file, a run folder or an archive.
        src: PathBuf,
        /// Output file; default: SRC.xdmf beside a file, RUN/run.xdmf in a run folder.
        #[arg(short = 'o', long = "output")]
        output: Option<PathBuf>,
        /// Print a JSON summary (output, source kind, steps, time values) on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Show what a state file holds: step, stage, sizes, provenance.
    #[command(visible_alias = "inspect")]
    Info {
        file: PathBuf,
        /// Print JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Check a state file against its schema; list every problem with its path.
    Validate {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Compare two state files (particles matched by id; exit 0 same, 1 different, 2 error).
    Diff {
        a: PathBuf,
        b: PathBuf,
        /// Absolute tolerance for floating-point values.
        #[arg(long, default_value_t = Tol::default().atol, allow_negative_numbers = true)]
        atol: f64,
        /// Relative tolerance for floating-point values.
        #[arg(long, default_value_t = Tol::default().rtol, allow_negative_numbers = true)]
        rtol: f64,
        /// Per-dataset tolerance, e.g. `--tol /particles/x=1e-9,1e-6` (repeatable).
        #[arg(long = "tol", value_name = "PATH=ATOL,RTOL")]
        tols: Vec<String>,
        #[arg(long)]
        json: bool,
        /// Also list the quantities that are the same.
        #[arg(long, short)]
        verbose: bool,
    },
}

/// Keeps freed memory in the process for the next allocation (glibc's
/// malloc): large blocks come from the heap instead of `mmap`, and the heap
/// is not given back to the system below 2 GiB free.
///
/// Why: glibc serves a block above its mmap threshold (which adapts up to
/// 32 MiB) with a fresh `mmap` and unmaps it on `free`, so every large
/// array of a stage starts as untouched pages that fault in one 4 KiB page
/// at a time. At 1e6 particles nearly every array of a step is above
/// 32 MiB (`/gauss/F` is 64 MB), so every stage paid those faults again
/// in every step: measured in `docs/benchmarks-step.md` ("Freed memory
/// kept"). The peak memory stays the same up to fragmentation. Called once,
/// at the start of the process, before any thread (`pfem`'s `main`, the
/// benches); without glibc it does nothing.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets malloc's parameters; called before any
    // other thread allocates.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}

/// Run a parsed command line; the return value is the process exit code.
pub fn main(cli: Cli) -> Result<u8> {
    if let Some(n) = cli.threads {
        // The pool the stages hand their thread count from (pipeline::solve).
        rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global()
            .map_err(|e| crate::error::Error::Input(format!("--threads {n}: {e}")))?;
    }
    if let Some(n) = cli.factor_threads {
        crate::pipeline::solve::set_factor_threads(n as usize);
    }
    match cli.command {
        Command::Init { scene, out, set } => stage::init(&scene, &out, &set),
        Command::Detect {
            input,
            out,
            alpha,
            h_min,
            method,
        } => stage::detect(&input, &out, alpha, h_min, method),
        Command::Mesh { input, out } => stage::stage_command(&input, &out, Stage::Mesh, json!({}), |l| {
            pipeline::mesh::run(l, &pipeline::GeomCache::default())
        }),
        Command::Solve {
            input,
            out,
            tol,
            max_iter,
            max_cuts,
        } => stage::solve(
            &input,
            &out,
            pipeline::SolveOptions {
                tol,
                max_iter,
                max_cuts,
            },
        ),
        Command::Project { input, out } => {
            stage::stage_command(&input, &out, Stage::Project, json!({}), pipeline::project::run)
        }
        Command::Run {
            scene,
            output,
            set,
            flags,
        } => run::run(&scene, &set, &output, &flags),
        Command::Resume { dir, set, flags } => run::resume(&dir, &set, &flags),
        Command::Archive { dir, output } => run::archive(&dir, &output),
        Command::Extract { archive, step, output } => run::extract(&archive, step, &output),
        Command::Separation { run: path, json } => run::separation(&path, json),
        Command::Results { src, csv, json } => results::results(
            &src,
            match (csv, json) {
                (true, _) => results::Format::Csv,
                (_, true) => results::Format::Json,
                _ => results::Format::Human,
            },
        ),
        Command::Xdmf { src, output, json } => xdmf::xdmf(&src, output.as_deref(), json),
        Command::Info { file, json } => inspect::info(&file, json),
        Command::Validate { file, json } => inspect::validate(&file, json),
        Command::Diff {
            a,
            b,
            atol,
            rtol,
            tols,
            json,
            verbose,
        } => inspect::diff(&a, &b, Tol { atol, rtol }, &tols, json, verbose),
    }
}
