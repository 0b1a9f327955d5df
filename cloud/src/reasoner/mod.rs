//! Reasoner backends (the trait is `fmimic_shared::reasoner::Reasoner`).

pub mod offline;

pub use offline::OfflineReasoner;
