//! The `pfem` binary: parse the command line, run it, map errors to one line
//! on stderr and a documented exit code (see `pfem::error`).
use std::process::ExitCode;

use clap::error::ErrorKind;
use clap::Parser;

fn main() -> ExitCode {
    // Die quietly on a closed pipe (`pfem info x.h5 | head`), like other Unix tools.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    pfem::cli::keep_freed_memory();
    // `args_os`: a path argument need not be UTF-8 (`std::env::args` panics on one).
    let cli = match pfem::cli::Cli::try_parse_from(std::env::args_os()) {
        Ok(cli) => cli,
        Err(e) => return usage_error(e),
    };
    match pfem::cli::main(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            let code = e.exit_code();
            eprintln!("pfem: error: {:#}", anyhow::Error::from(e));
            ExitCode::from(code)
        }
    }
}

/// A command line clap refused. `--help`, `--version` and a bare `pfem`
/// (which shows the help) print as clap prints them; every other error is
/// one line `pfem: error: ...` (with clap's tip, if any) and one line of
/// usage, exit 2.
fn usage_error(e: clap::Error) -> ExitCode {
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        e.exit();
    }
    let (message, hint) = one_line(&e.render().to_string());
    eprintln!("pfem: error: {message}");
    if let Some(h) = hint {
        eprintln!("{h}");
    }
    ExitCode::from(2)
}

/// clap's rendered error (`error: WHAT`, indented items, `tip:` lines, a
/// `Usage:` line, "For more information, try '--help'.") as one message line
/// (what, the items joined, the tips in parentheses) and one hint line (the usage).
fn one_line(rendered: &str) -> (String, Option<String>) {
    let mut what = String::new();
    let mut items = Vec::new();
    let mut tips = Vec::new();
    let mut usage = None;
    for line in rendered.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if let Some(w) = line.strip_prefix("error: ") {
            what = w.trim_end_matches(':').to_string();
        } else if let Some(t) = line.strip_prefix("tip: ") {
            tips.push(t.to_string());
        } else if let Some(u) = line.strip_prefix("Usage: ") {
            usage = Some(u.to_string());
        } else if !line.starts_with("For more information") {
            items.push(line.to_string());
        }
    }
    if what.is_empty() {
        what = "invalid command line".into();
    }
    let mut message = what;
    if !items.is_empty() {
        message = format!("{message}: {}", items.join(", "));
    }
    if !tips.is_empty() {
        message = format!("{message} ({})", tips.join("; "));
    }
    let hint = usage.map(|u| {
        let command: Vec<&str> = u
            .split_whitespace()
            .take_while(|w| !w.starts_with(['[', '<', '-']))
            .collect();
        format!("usage: {u} (more: {} --help)", command.join(" "))
    });
    (message, hint)
}
