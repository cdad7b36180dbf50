//! The large-strain solid mechanics on a triangle mesh: tensors, the
//! neo-Hooke material, the linear triangle, assembly, the Newton iteration
//! (with its linear solver and the held pieces), rigid-tool contact and the
//! projection of `F` to the particles. Uses
//! [`crate::geometry`] only; never the scene or the state file.

pub mod assembly;
pub mod contact;
pub mod dynamics;
pub mod element;
pub mod fbar;
pub mod linear_solver;
pub mod material;
pub mod newton;
pub mod ordering;
pub mod piece_contact;
pub mod pieces;
pub mod plasticity;
pub mod projection;
pub mod tensor;
