//! The `pfem` binary end to end: every failure's one-line message and exit
//! code (`errors`), the files the commands write (`files`), crash safety
//! under SIGKILL (`kill`), skipped re-runs (`skip`), the transfer of
//! `F_old` between steps (`run_transfer`), what a user is told when a
//! step fails or a command line or output path is wrong (`cli_trust`),
//! what run, resume, archive and separation trust in a run folder
//! (`run_trust`), what init checks and warns about (`init_trust`),
//! `pfem separation` of inconsistent run folders and its table
//! (`separation`), what state files and archives can be trusted for
//! (`state_trust`), the results table of `pfem results` and summary.jsonl
//! (`results`), the per-step progress line (`progress`) and the XDMF
//! sidecars (`xdmf`), the tool's cut of the mesh (`tool_cut`), J2
//! plasticity's history across steps and remeshing (`plasticity`), the
//! polar mean of `F` in the turning plunge (`f_mean`). Helpers in `support`.

mod support;

mod cli_trust;
mod contact_pieces;
mod dynamics;
mod errors;
mod f_mean;
mod files;
mod init_trust;
mod keep_apart;
mod kill;
mod plasticity;
mod progress;
mod results;
mod run_transfer;
mod run_trust;
mod self_contact;
mod separation;
mod skip;
mod state_trust;
mod threads;
mod tool_cut;
mod xdmf;
