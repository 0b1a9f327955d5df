//! fmimic-edge: the per-robot agent — skill retrieval from the bank, adaptation to the scene,
//! trajectory generation, execution, failure correction, contact-based refinement. So far:
//! adaptation of a task's skills to a perceived scene as an open-loop plan (`adapter`).

pub mod adapter;
pub mod agent;
pub mod executor;
pub mod robot;
