//! The knowledge bank B: plans (T_t → T_τ) and skills (immutable versions with a lifecycle
//! status; Φ_s, Φ_g, ℱ, χ, O_m / O_s with properties, meshes by content hash, source demos),
//! text embeddings for retrieval step I, and an append-only event log the fleet syncs from.
//!
//! One SQLite file (`<data>/bank.sqlite`) in WAL mode with `synchronous = FULL` and foreign
//! keys on: every committed transaction is on disk before the call returns, and a process killed
//! mid-insert leaves the previous state (docs/FORMATS.md "Bank" has the schema).

mod check;
mod error;
mod export;
mod learned;
mod lifecycle;
pub mod migrations;
mod reports;
mod retrieval;
mod rows;
mod store;
pub mod synthetic;

pub use check::CheckReport;
pub use error::BankError;
pub use export::{BUNDLE_FORMAT, BUNDLE_VERSION, ExportSummary, ImportSummary};
pub use lifecycle::transition_allowed;
pub use reports::{ReportStored, ReportTotals, SkillFleetStats};
pub use retrieval::{BM25_MODEL, TASK_TEXT_WEIGHT};
pub use store::{Bank, SkillFilter};

/// The bank's file name inside the data directory.
pub const BANK_FILE: &str = "bank.sqlite";

#[cfg(test)]
mod tests;
