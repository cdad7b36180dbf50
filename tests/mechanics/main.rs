//! The mechanics on given meshes: homogeneous finite-strain states against
//! closed forms (`closed_forms`), mesh convergence against the Kirsch solution
//! and the multi-step projection error (`convergence`), Newton's behaviour
//! and robustness (`robust`), a size/timing probe (`perf`), rigid-tool
//! contact on a block (`contact_block`) and through `pfem run`
//! (`contact_run`), contact of a piece with itself (`contact_self`). Helpers in `support`.

mod support;

mod closed_forms;
mod contact_block;
mod contact_corner;
mod contact_friction;
mod contact_hertz;
mod contact_pieces;
mod contact_run;
mod contact_self;
mod convergence;
mod dynamics;
mod fbar;
mod fused;
mod growth;
mod j2_solve;
mod ordering;
mod perf;
mod plasticity;
mod predictor;
mod robust;
mod threads;
