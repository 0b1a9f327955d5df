//! The HTTP side: one chat-completions POST, retried with bounded, jittered exponential backoff
//! on HTTP 408 / 429 / 5xx, timeouts and connection failures; any other 4xx fails at once with
//! the server's own message.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use serde_json::Value;
use ureq::tls::{TlsConfig, TlsProvider};

use super::config::OpenAiConfig;
use super::error::OpenAiError;

/// Largest response body read, bytes.
const MAX_RESPONSE_BYTES: u64 = 16 * 1024 * 1024;
/// Longest server error message kept in an error value, bytes.
const MAX_MESSAGE_BYTES: usize = 512;

/// What the model said in the first choice.
#[derive(Debug, Clone, PartialEq)]
pub struct ChatAnswer {
    pub content: Option<String>,
    /// Set when the model declined (OpenAI's `refusal` field).
    pub refusal: Option<String>,
    pub finish_reason: Option<String>,
}

#[derive(Debug, Deserialize)]
struct Completion {
    choices: Vec<Choice>,
}

#[derive(Debug, Deserialize)]
struct Choice {
    message: Message,
    #[serde(default)]
    finish_reason: Option<String>,
}

#[derive(Debug, Deserialize)]
struct Message {
    #[serde(default)]
    content: Option<String>,
    #[serde(default)]
    refusal: Option<String>,
}

/// One failed attempt: retry it (after backoff, or the server's Retry-After), or give up.
enum Attempt {
    Retry {
        reason: String,
        retry_after: Option<Duration>,
    },
    Fatal {
        status: u16,
        message: String,
    },
}

pub struct ChatClient {
    agent: ureq::Agent,
    endpoint: String,
    api_key: Option<String>,
    max_http_retries: u32,
    backoff_initial: Duration,
    backoff_max: Duration,
    jitter: Mutex<ChaCha8Rng>,
}

impl std::fmt::Debug for ChatClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The key stays out of logs.
        f.debug_struct("ChatClient")
            .field("endpoint", &self.endpoint)
            .field("api_key", &self.api_key.as_ref().map(|_| "<set>"))
            .finish_non_exhaustive()
    }
}

impl ChatClient {
    pub fn new(config: &OpenAiConfig) -> Result<Self, OpenAiError> {
        // ring rather than aws-lc-rs: a far lighter build. rustls marks ring's provider
        // deprecated for lacking post-quantum key exchange, which prompts to an inference
        // server do not need.
        #[allow(deprecated)]
        let provider = rustls::crypto::ring::default_provider();
        let tls = TlsConfig::builder()
            .provider(TlsProvider::Rustls)
            .unversioned_rustls_crypto_provider(Arc::new(provider))
            .build();
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(config.timeout()))
            .http_status_as_error(false)
            .tls_config(tls)
            .user_agent(concat!("fmimic/", env!("CARGO_PKG_VERSION")))
            .build()
            .into();
        Ok(Self {
            agent,
            endpoint: config.endpoint(),
            api_key: config.api_key()?,
            max_http_retries: config.max_http_retries,
            backoff_initial: Duration::from_millis(config.backoff_initial_ms),
            backoff_max: Duration::from_millis(config.backoff_max_ms),
            jitter: Mutex::new(ChaCha8Rng::seed_from_u64(config.seed)),
        })
    }

    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// POSTs `body` until it gets a 200 with a well-formed completion, or a fatal status, or
    /// the retries run out.
    pub fn complete(&self, call: &'static str, body: &Value) -> Result<ChatAnswer, OpenAiError> {
        let bytes = serde_json::to_vec(body).map_err(|e| OpenAiError::Unreachable {
            call,
            url: self.endpoint.clone(),
            attempts: 0,
            last: format!("request not serializable: {e}"),
        })?;
        let mut attempt = 0u32;
        loop {
            attempt += 1;
            let (reason, retry_after) = match self.post_once(&bytes) {
                Ok(answer) => return Ok(answer),
                Err(Attempt::Fatal { status, message }) => {
                    return Err(OpenAiError::Refused {
                        call,
                        url: self.endpoint.clone(),
                        status,
                        message,
                    });
                }
                Err(Attempt::Retry {
                    reason,
                    retry_after,
                }) => (reason, retry_after),
            };
            if attempt > self.max_http_retries {
                return Err(OpenAiError::Unreachable {
                    call,
                    url: self.endpoint.clone(),
                    attempts: attempt,
                    last: reason,
                });
            }
            let wait = retry_after
                .map(|d| d.min(self.backoff_max))
                .unwrap_or_else(|| self.backoff(attempt));
            log::warn!(
                "{call}: {reason}; retry {attempt}/{} in {wait:?}",
                self.max_http_retries
            );
            std::thread::sleep(wait);
        }
    }

    /// min(max, initial · 2^(n-1)) scaled by a factor in [½, 1] ("equal jitter"), so that
    /// clients that failed together do not retry together.
    fn backoff(&self, attempt: u32) -> Duration {
        let exp = self
            .backoff_initial
            .saturating_mul(1u32 << (attempt - 1).min(30));
        let cap = exp.min(self.backoff_max);
        let factor = match self.jitter.lock() {
            Ok(mut rng) => rng.random_range(0.5..=1.0),
            Err(_) => 1.0,
        };
        cap.mul_f64(factor)
    }

    fn post_once(&self, body: &[u8]) -> Result<ChatAnswer, Attempt> {
        let mut request = self
            .agent
            .post(&self.endpoint)
            .header("Content-Type", "application/json");
        if let Some(key) = &self.api_key {
            request = request.header("Authorization", format!("Bearer {key}"));
        }
        let mut response = request.send(body).map_err(transport_failure)?;
        let status = response.status().as_u16();
        let retry_after = response
            .headers()
            .get("retry-after")
            .and_then(|v| v.to_str().ok())
            .and_then(|s| s.trim().parse::<u64>().ok())
            .map(Duration::from_secs);
        let text = response
            .body_mut()
            .with_config()
            .limit(MAX_RESPONSE_BYTES)
            .read_to_string()
            .map_err(transport_failure)?;
        match status {
            200..=299 => parse_completion(&text),
            408 | 429 | 500..=599 => Err(Attempt::Retry {
                reason: format!("HTTP {status}: {}", server_message(&text)),
                retry_after,
            }),
            _ => Err(Attempt::Fatal {
                status,
                message: server_message(&text),
            }),
        }
    }
}

fn transport_failure(e: ureq::Error) -> Attempt {
    let reason = match &e {
        ureq::Error::Timeout(t) => format!("timed out ({t})"),
        other => other.to_string(),
    };
    Attempt::Retry {
        reason,
        retry_after: None,
    }
}

/// A 2xx whose body is no chat completion is a server fault: retried like a 5xx.
fn parse_completion(text: &str) -> Result<ChatAnswer, Attempt> {
    let completion: Completion = serde_json::from_str(text).map_err(|e| Attempt::Retry {
        reason: format!("malformed completion ({e}): {}", truncate(text)),
        retry_after: None,
    })?;
    let Some(choice) = completion.choices.into_iter().next() else {
        return Err(Attempt::Retry {
            reason: "completion without choices".into(),
            retry_after: None,
        });
    };
    Ok(ChatAnswer {
        content: choice.message.content,
        refusal: choice.message.refusal,
        finish_reason: choice.finish_reason,
    })
}

/// The `error.message` of an OpenAI-style error body, else the body itself (truncated).
fn server_message(text: &str) -> String {
    let from_json = serde_json::from_str::<Value>(text).ok().and_then(|v| {
        let e = v.get("error")?;
        e.get("message")
            .and_then(Value::as_str)
            .or_else(|| e.as_str())
            .map(str::to_owned)
    });
    truncate(&from_json.unwrap_or_else(|| text.to_owned()))
}

fn truncate(s: &str) -> String {
    if s.len() <= MAX_MESSAGE_BYTES {
        return s.to_owned();
    }
    let mut end = MAX_MESSAGE_BYTES;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &s[..end])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_within_jitter_and_stays_bounded() {
        let config = OpenAiConfig {
            model: "m".into(),
            backoff_initial_ms: 100,
            backoff_max_ms: 1000,
            ..OpenAiConfig::default()
        };
        let client = ChatClient::new(&config).unwrap();
        for (attempt, nominal_ms) in [(1, 100.0), (2, 200.0), (3, 400.0), (4, 800.0), (5, 1000.0)] {
            for _ in 0..20 {
                let ms = client.backoff(attempt).as_secs_f64() * 1000.0;
                assert!(
                    (nominal_ms * 0.5 - 1e-9..=nominal_ms + 1e-9).contains(&ms),
                    "attempt {attempt}: {ms} ms"
                );
            }
        }
        // Far past the cap the shift saturates instead of overflowing.
        assert!(client.backoff(64) <= Duration::from_millis(1000));
    }

    #[test]
    fn server_messages_come_from_the_error_object() {
        assert_eq!(
            server_message(r#"{"error":{"message":"Incorrect API key","type":"invalid"}}"#),
            "Incorrect API key"
        );
        assert_eq!(
            server_message(r#"{"error":"model not found"}"#),
            "model not found"
        );
        assert_eq!(server_message("plain text"), "plain text");
        assert!(server_message(&"é".repeat(1000)).len() <= MAX_MESSAGE_BYTES + 3);
    }
}
