//! fmimic-cloud: demo ingest, grounding, skill learning and the knowledge bank.

pub mod bank;
pub mod grounding;
pub mod ingest;
pub mod learner;
pub mod reasoner;
pub mod service;
