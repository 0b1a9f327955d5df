//! Reasoner backends (the trait is `fmimic_shared::reasoner::Reasoner`).

mod config;
pub mod offline;
pub mod openai;

pub use config::{Backend, ReasonerConfig, ReasonerConfigError, reasoner_from_config};
pub use offline::OfflineReasoner;
