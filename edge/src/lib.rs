//! fmimic-edge: the per-robot agent — skill retrieval from the bank, adaptation to the scene,
//! trajectory generation, execution, failure correction, contact-based refinement. Its first
//! parts arrive with the fleet work (see the README status); nothing here yet pretends to run.
