//! `--reasoner FILE` (or `FMIMIC_REASONER`): which backend answers the method's VLM calls.
//! Without one, the offline reasoner. The file format is `infra/reasoner.toml`.

use std::path::Path;

use anyhow::{Context, Result};
use fmimic_cloud::reasoner::{ReasonerConfig, reasoner_from_config};
use fmimic_shared::reasoner::Reasoner;

/// The configured reasoner; an OpenAI-compatible one caches under `<data_dir>/reasoner-cache/`.
pub fn reasoner(config_file: Option<&Path>, data_dir: &Path) -> Result<Box<dyn Reasoner>> {
    let config = match config_file.filter(|p| !p.as_os_str().is_empty()) {
        Some(path) => ReasonerConfig::load(path)?,
        None => ReasonerConfig::default(),
    };
    reasoner_from_config(&config, data_dir).context("setting up the reasoner")
}
