//! Scene input: parsing, round trips and errors that name the key (`parse`),
//! the particle generators (`particles`), named sets and prescribed
//! displacements (`sets`), one rule per key and the intended areas (`rules`), the J2 keys and
//! the element choice (`plasticity`).
//! Helpers in `support`.

mod support;

mod parse;
mod particles;
mod plasticity;
mod rules;
mod sets;
