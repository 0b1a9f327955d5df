//! `--reasoner FILE` (or `FMIMIC_REASONER`): which backend answers the method's VLM calls.
//! Without one, the offline reasoner. The file format is `infra/reasoner.toml`.

use std::path::Path;

use anyhow::{Context, Result};
use fmimic_cloud::reasoner::{Backend, ReasonerConfig, reasoner_from_config};
use fmimic_shared::reasoner::Reasoner;

/// The configured reasoner; an OpenAI-compatible one caches under `<data_dir>/reasoner-cache/`
/// and reports its retries and ignored cache entries on stderr.
pub fn reasoner(config_file: Option<&Path>, data_dir: &Path) -> Result<Box<dyn Reasoner>> {
    let config = match config_file.filter(|p| !p.as_os_str().is_empty()) {
        Some(path) => ReasonerConfig::load(path)?,
        None => ReasonerConfig::default(),
    };
    if config.backend == Backend::Openai {
        // Another logger already installed is fine: it gets the warnings instead.
        if log::set_logger(&STDERR).is_ok() {
            log::set_max_level(log::LevelFilter::Warn);
        }
    }
    reasoner_from_config(&config, data_dir).context("setting up the reasoner")
}

/// Warnings of the library crates (retries, ignored cache entries) on stderr.
struct StderrLog;

static STDERR: StderrLog = StderrLog;

impl log::Log for StderrLog {
    fn enabled(&self, metadata: &log::Metadata) -> bool {
        metadata.level() <= log::Level::Warn
    }

    fn log(&self, record: &log::Record) {
        if self.enabled(record.metadata()) {
            eprintln!(
                "{}: {}",
                record.level().as_str().to_lowercase(),
                record.args()
            );
        }
    }

    fn flush(&self) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_config_file_gives_the_offline_reasoner() {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("infra/reasoner.toml");
        let data = std::env::temp_dir();
        assert_eq!(reasoner(Some(&file), &data).unwrap().name(), "offline");
        assert_eq!(reasoner(None, &data).unwrap().name(), "offline");
        assert_eq!(
            reasoner(Some(Path::new("")), &data).unwrap().name(),
            "offline"
        );
    }

    #[test]
    fn a_bad_config_file_is_a_clear_error() {
        let dir = std::env::temp_dir().join(format!("fmimic-rcli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("r.toml");
        std::fs::write(
            &file,
            "backend = \"openai\"\n[openai]\nbase_url = \"http://h/v1\"\n",
        )
        .unwrap();
        let e = reasoner(Some(&file), &dir).err().unwrap();
        assert!(format!("{e:#}").contains("model: required"), "{e:#}");
        let e = reasoner(Some(&dir.join("missing.toml")), &dir)
            .err()
            .unwrap();
        assert!(format!("{e:#}").contains("missing.toml"), "{e:#}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
