//! Settings of the OpenAI-compatible backend (the `[openai]` table of the reasoner config,
//! `infra/reasoner.toml`). The API key is never stored: the config names the environment
//! variable that holds it.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::error::OpenAiError;

/// How the answer's shape is asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResponseFormat {
    /// `response_format: {type: "json_schema", json_schema: {strict: true, schema}}` (OpenAI,
    /// vLLM, Ollama ≥ 0.5). A server that rejects it gets `json_object` from then on.
    JsonSchema,
    /// `response_format: {type: "json_object"}`, the schema given in the prompt.
    JsonObject,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpenAiConfig {
    /// The API root; requests go to `<base_url>/chat/completions`.
    pub base_url: String,
    pub model: String,
    /// Name of the environment variable holding the API key (none for a local server).
    pub api_key_env: Option<String>,
    /// Limit on one HTTP request, connect to last byte, seconds.
    pub timeout_s: f64,
    /// Re-asks after an invalid answer (the error is appended to the conversation).
    pub max_retries: u32,
    /// Retries after HTTP 408 / 429 / 5xx, timeouts and connection failures.
    pub max_http_retries: u32,
    /// Backoff before HTTP retry n: min(max, initial · 2^(n-1)), jittered to [½, 1] of that.
    pub backoff_initial_ms: u64,
    pub backoff_max_ms: u64,
    pub temperature: f64,
    pub seed: u64,
    pub max_tokens: u32,
    pub response_format: ResponseFormat,
    /// Answers cached by request hash under `<data dir>/reasoner-cache/`; off forces fresh calls.
    pub cache: bool,
}

impl Default for OpenAiConfig {
    fn default() -> Self {
        Self {
            base_url: "http://localhost:8000/v1".into(),
            model: String::new(),
            api_key_env: None,
            timeout_s: 120.0,
            max_retries: 2,
            max_http_retries: 4,
            backoff_initial_ms: 500,
            backoff_max_ms: 30_000,
            temperature: 0.0,
            seed: 0,
            max_tokens: 4096,
            response_format: ResponseFormat::JsonSchema,
            cache: true,
        }
    }
}

/// Longest backoff a config may ask for.
const MAX_BACKOFF_MS: u64 = 10 * 60 * 1000;
/// Longest request timeout a config may ask for.
const MAX_TIMEOUT_S: f64 = 3600.0;

impl OpenAiConfig {
    pub fn validate(&self) -> Result<(), OpenAiError> {
        let bad = |field: &'static str, reason: String| Err(OpenAiError::Config { field, reason });
        if !(self.base_url.starts_with("http://") || self.base_url.starts_with("https://")) {
            return bad(
                "base_url",
                format!("{:?} is not an http:// or https:// URL", self.base_url),
            );
        }
        if self.model.trim().is_empty() {
            return bad("model", "required (the server's model name)".into());
        }
        if let Some(var) = &self.api_key_env
            && (var.is_empty() || var.contains('='))
        {
            return bad("api_key_env", format!("{var:?} is not a variable name"));
        }
        if !(self.timeout_s > 0.0 && self.timeout_s <= MAX_TIMEOUT_S) {
            return bad(
                "timeout_s",
                format!("{} outside (0, {MAX_TIMEOUT_S}]", self.timeout_s),
            );
        }
        if self.backoff_max_ms > MAX_BACKOFF_MS {
            return bad(
                "backoff_max_ms",
                format!("{} above {MAX_BACKOFF_MS}", self.backoff_max_ms),
            );
        }
        if self.backoff_initial_ms > self.backoff_max_ms {
            return bad(
                "backoff_initial_ms",
                format!(
                    "{} above backoff_max_ms {}",
                    self.backoff_initial_ms, self.backoff_max_ms
                ),
            );
        }
        if !(0.0..=2.0).contains(&self.temperature) {
            return bad(
                "temperature",
                format!("{} outside [0, 2]", self.temperature),
            );
        }
        if self.max_tokens == 0 {
            return bad("max_tokens", "must be at least 1".into());
        }
        Ok(())
    }

    /// `<base_url>/chat/completions`.
    pub fn endpoint(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }

    pub fn timeout(&self) -> Duration {
        Duration::from_secs_f64(self.timeout_s)
    }

    /// The key from the environment, if the config names a variable; an error if it is unset.
    pub fn api_key(&self) -> Result<Option<String>, OpenAiError> {
        match &self.api_key_env {
            None => Ok(None),
            Some(var) => match std::env::var(var) {
                Ok(key) if !key.is_empty() => Ok(Some(key)),
                _ => Err(OpenAiError::MissingApiKey { var: var.clone() }),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn valid() -> OpenAiConfig {
        OpenAiConfig {
            model: "m".into(),
            ..OpenAiConfig::default()
        }
    }

    #[test]
    fn bad_values_name_their_field() {
        assert!(valid().validate().is_ok());
        let cases: [(&str, OpenAiConfig); 5] = [
            ("model", OpenAiConfig::default()),
            (
                "base_url",
                OpenAiConfig {
                    base_url: "localhost:8000".into(),
                    ..valid()
                },
            ),
            (
                "timeout_s",
                OpenAiConfig {
                    timeout_s: f64::NAN,
                    ..valid()
                },
            ),
            (
                "backoff_initial_ms",
                OpenAiConfig {
                    backoff_initial_ms: 10,
                    backoff_max_ms: 5,
                    ..valid()
                },
            ),
            (
                "temperature",
                OpenAiConfig {
                    temperature: 3.0,
                    ..valid()
                },
            ),
        ];
        for (field, config) in cases {
            match config.validate() {
                Err(OpenAiError::Config { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }

    #[test]
    fn endpoint_joins_without_double_slash() {
        let c = OpenAiConfig {
            base_url: "http://h:1/v1/".into(),
            ..valid()
        };
        assert_eq!(c.endpoint(), "http://h:1/v1/chat/completions");
    }

    #[test]
    fn unset_key_variable_is_an_error() {
        let c = OpenAiConfig {
            api_key_env: Some("FMIMIC_TEST_KEY_THAT_IS_NEVER_SET".into()),
            ..valid()
        };
        assert!(matches!(
            c.api_key(),
            Err(OpenAiError::MissingApiKey { var }) if var == "FMIMIC_TEST_KEY_THAT_IS_NEVER_SET"
        ));
    }
}
