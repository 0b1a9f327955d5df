//! Which reasoner answers the VLM calls, from a TOML file (commented default:
//! `infra/reasoner.toml`). Unknown fields are refused.

use std::path::{Path, PathBuf};

use fmimic_shared::reasoner::Reasoner;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::OfflineReasoner;
use super::openai::{CACHE_DIR, OpenAiConfig, OpenAiError, OpenAiReasoner};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// Deterministic, no network (the default).
    #[default]
    Offline,
    /// An OpenAI-compatible chat-completions server (`[openai]` table).
    Openai,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReasonerConfig {
    #[serde(default)]
    pub backend: Backend,
    #[serde(default)]
    pub openai: Option<OpenAiConfig>,
}

#[derive(Debug, Error)]
pub enum ReasonerConfigError {
    #[error("reasoner config {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("reasoner config {}: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    #[error("reasoner config: backend = \"openai\" needs an [openai] table")]
    MissingOpenAiTable,
    #[error(transparent)]
    OpenAi(#[from] OpenAiError),
}

impl ReasonerConfig {
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ReasonerConfigError> {
        toml::from_str(text).map_err(|e| ReasonerConfigError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })
    }

    pub fn load(path: &Path) -> Result<Self, ReasonerConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ReasonerConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml(&text, path)
    }
}

/// The configured backend; the OpenAI one caches answers under `<data_dir>/reasoner-cache/`.
pub fn reasoner_from_config(
    config: &ReasonerConfig,
    data_dir: &Path,
) -> Result<Box<dyn Reasoner>, ReasonerConfigError> {
    match config.backend {
        Backend::Offline => Ok(Box::new(OfflineReasoner::default())),
        Backend::Openai => {
            let openai = config
                .openai
                .clone()
                .ok_or(ReasonerConfigError::MissingOpenAiTable)?;
            let cache_dir = data_dir.join(CACHE_DIR);
            Ok(Box::new(OpenAiReasoner::new(openai, Some(&cache_dir))?))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reasoner::openai::ResponseFormat;

    const DEFAULT_CONFIG: &str = include_str!("../../../infra/reasoner.toml");

    #[test]
    fn the_commented_default_config_parses() {
        let path = Path::new("infra/reasoner.toml");
        let config = ReasonerConfig::from_toml(DEFAULT_CONFIG, path).unwrap();
        assert_eq!(config.backend, Backend::Offline);
        let openai = config.openai.unwrap();
        assert_eq!(
            openai,
            OpenAiConfig {
                model: openai.model.clone(),
                api_key_env: openai.api_key_env.clone(),
                ..OpenAiConfig::default()
            }
        );
        assert_eq!(openai.response_format, ResponseFormat::JsonSchema);
        assert!(openai.validate().is_ok());
    }

    #[test]
    fn unknown_fields_are_refused() {
        let path = Path::new("r.toml");
        let top = ReasonerConfig::from_toml("backend = \"offline\"\nverbose = true\n", path);
        assert!(
            matches!(top, Err(ReasonerConfigError::Parse { message, .. }) if message.contains("verbose"))
        );
        let nested = ReasonerConfig::from_toml(
            "backend = \"openai\"\n[openai]\nmodel = \"m\"\ntemprature = 0.0\n",
            path,
        );
        assert!(
            matches!(nested, Err(ReasonerConfigError::Parse { message, .. }) if message.contains("temprature"))
        );
        let backend = ReasonerConfig::from_toml("backend = \"gpt\"\n", path);
        assert!(backend.is_err());
    }

    #[test]
    fn backends_are_built_from_the_config() {
        let dir = std::env::temp_dir().join(format!("fmimic-rcfg-{}", std::process::id()));
        let offline = reasoner_from_config(&ReasonerConfig::default(), &dir).unwrap();
        assert_eq!(offline.name(), "offline");
        let openai = ReasonerConfig {
            backend: Backend::Openai,
            openai: Some(OpenAiConfig {
                model: "qwen2.5-vl".into(),
                ..OpenAiConfig::default()
            }),
        };
        let r = reasoner_from_config(&openai, &dir).unwrap();
        assert_eq!(r.name(), "openai:qwen2.5-vl");
        assert!(dir.join(CACHE_DIR).is_dir());
        let missing = ReasonerConfig {
            backend: Backend::Openai,
            openai: None,
        };
        assert!(matches!(
            reasoner_from_config(&missing, &dir),
            Err(ReasonerConfigError::MissingOpenAiTable)
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
