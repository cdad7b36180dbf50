//! The commands over a whole run: `pfem run`, `resume`, `archive`, `extract`
//! and `separation`.

use std::path::Path;

use super::stage::check_output;
use crate::error::Result;
use crate::pipeline;

/// Options shared by `pfem run` and `pfem resume`.
#[derive(clap::Args, Debug)]
pub struct RunFlags {
    /// Keep the detect/mesh/solve states of every step under stages/.
    #[arg(long)]
    pub keep_stages: bool,
    /// Stop after this load step.
    #[arg(long)]
    pub until: Option<u32>,
    /// No per-step lines on stderr.
    #[arg(long, short, conflicts_with = "verbose")]
    pub quiet: bool,
    /// Per-step lines with the internals: counts, Newton iterations, max
    /// lambda_C, stage times, what was reused or skipped (always in summary.jsonl).
    #[arg(long, short)]
    pub verbose: bool,
    /// Print the outcome as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

impl RunFlags {
    fn options(&self) -> pipeline::run::RunOptions {
        pipeline::run::RunOptions {
            keep_stages: self.keep_stages,
            until: self.until,
            quiet: self.quiet,
            verbose: self.verbose,
        }
    }
    fn print(&self, o: &pipeline::run::RunOutcome) {
        if self.json {
            println!("{}", serde_json::to_string_pretty(o).unwrap());
        }
    }
}

/// `pfem run`.
pub(super) fn run(scene: &Path, set: &[String], output: &Path, flags: &RunFlags) -> Result<u8> {
    flags.print(&pipeline::run::run(scene, set, output, &flags.options())?);
    Ok(0)
}

/// `pfem resume`.
pub(super) fn resume(dir: &Path, set: &[String], flags: &RunFlags) -> Result<u8> {
    flags.print(&pipeline::run::resume(dir, set, &flags.options())?);
    Ok(0)
}

/// `pfem archive`.
pub(super) fn archive(dir: &Path, output: &Path) -> Result<u8> {
    check_output(output)?;
    let n = pipeline::archive::archive(dir, output)?;
    eprintln!("archived {n} steps of {} -> {}", dir.display(), output.display());
    Ok(0)
}

/// `pfem extract`.
pub(super) fn extract(file: &Path, step: u32, output: &Path) -> Result<u8> {
    check_output(output)?;
    let a = pipeline::archive::read(file)?;
    let st = pipeline::archive::extract(&a, file, step)?;
    st.write(output)?;
    eprintln!("extracted step {step} of {} -> {}", file.display(), output.display());
    Ok(0)
}

/// `pfem separation` of a run folder or an archive.
pub(super) fn separation(run: &Path, json: bool) -> Result<u8> {
    let steps = pipeline::archive::load_steps(run)?;
    let a = pipeline::separation::analyse(&steps).map_err(|e| match e {
        crate::error::Error::Input(m) => crate::error::Error::Input(format!("{}: {m}", run.display())),
        e => e,
    })?;
    if json {
        println!("{}", serde_json::to_string_pretty(&a).unwrap());
    } else {
        print_separation(&a);
    }
    Ok(0)
}

/// `v` to 6 significant digits, printed as short as it then is
/// (`4 alpha^2` = 4.840000000000001 prints 4.84). The human table only:
/// `--json` keeps every digit.
fn short(v: f64) -> String {
    format!("{v:.5e}")
        .parse::<f64>()
        .map_or_else(|_| v.to_string(), |r| r.to_string())
}

/// The human table of `pfem separation`. Per detection: the largest `h/H`
/// over the boundary just detected ("boundary h/H": a segment lost at this
/// detection is no longer in it, so the column drops after a loss) and over
/// the segments lost at it ("lost h/H", their stretch when they were lost;
/// `-` when none was).
fn print_separation(a: &pipeline::separation::Analysis) {
    println!(
        "alpha {} (critical stretch 2 alpha = {}, critical lambda_C = 4 alpha^2 = {})",
        short(a.alpha),
        short(a.critical_stretch),
        short(a.critical_lambda_c)
    );
    println!("(boundary h/H: the largest on the boundary detected at the step, without the segments lost there; lost h/H: the largest of those)");
    println!(
        "{:>5} {:>8} {:>12} {:>12} {:>12} {:>5} {:>6}",
        "step", "t", "boundary h/H", "lost h/H", "max lamC", "lost", "gained"
    );
    for s in &a.steps {
        let lost = s.lost.iter().map(|l| l.stretch).fold(f64::NAN, f64::max);
        println!(
            "{:>5} {:>8.4} {:>12.6} {:>12} {:>12.6} {:>5} {:>6}",
            s.step,
            s.t,
            s.max_segment_stretch,
            if s.lost.is_empty() {
                "-".to_string()
            } else {
                format!("{lost:.6}")
            },
            s.max_lambda_c.unwrap_or(f64::NAN),
            s.lost.len(),
            s.gained.len()
        );
    }
    match &a.first_separation {
        Some(f) => println!(
            "first separation: step {}, segment ids {:?} at X0 ({:.4}, {:.4}), h/H {:.6} (before {:.6}), cause {}, continuum sqrt(N.CN) {:.6}",
            f.step, f.segment.ids, f.segment.midpoint_x0[0], f.segment.midpoint_x0[1], f.segment.stretch, f.segment.stretch_before, f.segment.cause, f.segment.continuum_stretch
        ),
        None => println!("no segment was lost"),
    }
    if let (Some(o), Some(f)) = (&a.first_opening, &a.first_separation) {
        if o.step != f.step || o.segment.ids != f.segment.ids {
            println!(
                "first opening: step {}, segment ids {:?} at X0 ({:.4}, {:.4}), h/H {:.6}, cause {} (the losses before it re-routed the boundary or were covered by new triangles)",
                o.step, o.segment.ids, o.segment.midpoint_x0[0], o.segment.midpoint_x0[1], o.segment.stretch, o.segment.cause
            );
        }
    } else if a.first_separation.is_some() {
        println!("first opening: none (every lost segment re-routed the boundary or was covered by a new triangle)");
    }
}
