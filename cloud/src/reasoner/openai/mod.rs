//! The OpenAI-compatible reasoner: every call of the [`Reasoner`] trait as one chat completion
//! against `<base_url>/chat/completions` (OpenAI, vLLM, Ollama, llama.cpp server, …), asking
//! for JSON that follows the answer's schema (docs/REASONER.md).
//!
//! Per call: the cache first (re-validated); else the prompt (system text of the paper's step,
//! the inputs as JSON values, images as PNG data URLs) goes to the server; the answer is
//! parsed, deserialized and checked against the request; an invalid one goes back to the model
//! with the reason appended to the conversation, up to `max_retries` times, then the call fails
//! with [`ReasonerError::InvalidAnswer`] naming the field and the attempts. HTTP failures are
//! retried in [`client`] and end as [`ReasonerError::Unavailable`].

mod answer;
mod cache;
mod client;
mod config;
mod error;
mod prompts;
mod schema;

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use base64::Engine as _;
use fmimic_shared::reasoner::{
    ComparisonAnswer, ComparisonRequest, Correction, CorrectionRequest, GraspGrouping,
    GraspGroupingRequest, ManipulationConstraint, ManipulationConstraintRequest, PlanAnswer,
    PlanningRequest, Reasoner, ReasonerError, SemanticFilter, SemanticFilterRequest,
    SubtaskRecognition, SubtaskRecognitionRequest, TaskRecognition, TaskRecognitionRequest,
};
use fmimic_shared::validate::{self as v, Validate, ValidationError};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};

pub use answer::{BadAnswer, parse as parse_answer, strip_fences};
pub use cache::{AnswerCache, CacheStats, request_key};
pub use config::{OpenAiConfig, ResponseFormat};
pub use error::OpenAiError;
pub use prompts::{CallSpec, PROMPT_VERSION, Prompt};

use client::{ChatAnswer, ChatClient};

/// Subdirectory of the data directory holding cached answers.
pub const CACHE_DIR: &str = "reasoner-cache";

#[derive(Debug)]
pub struct OpenAiReasoner {
    config: OpenAiConfig,
    client: ChatClient,
    cache: Option<AnswerCache>,
    /// Cleared once the server has refused `json_schema`; `json_object` from then on.
    json_schema_accepted: AtomicBool,
}

impl OpenAiReasoner {
    /// A backend for `config`, caching under `cache_dir` (normally `<data dir>/reasoner-cache`)
    /// unless `config.cache` is off or no directory is given.
    pub fn new(config: OpenAiConfig, cache_dir: Option<&Path>) -> Result<Self, OpenAiError> {
        config.validate()?;
        let client = ChatClient::new(&config)?;
        let cache = match cache_dir {
            Some(dir) if config.cache => Some(AnswerCache::open(dir)?),
            _ => None,
        };
        Ok(Self {
            json_schema_accepted: AtomicBool::new(
                config.response_format == ResponseFormat::JsonSchema,
            ),
            config,
            client,
            cache,
        })
    }

    pub fn config(&self) -> &OpenAiConfig {
        &self.config
    }

    /// Hits, misses, stores and rejected entries of the answer cache (all zero without one).
    pub fn cache_stats(&self) -> CacheStats {
        self.cache
            .as_ref()
            .map(AnswerCache::stats)
            .unwrap_or_default()
    }

    /// The chat-completions body for a conversation.
    fn body(&self, prompt: &Prompt<'_>, messages: &[Value], schema: &Value) -> Value {
        let response_format = if self.json_schema_accepted.load(Ordering::Relaxed) {
            json!({
                "type": "json_schema",
                "json_schema": {"name": prompt.call.id, "strict": true, "schema": schema},
            })
        } else {
            json!({"type": "json_object"})
        };
        json!({
            "model": self.config.model,
            "messages": messages,
            "temperature": self.config.temperature,
            "seed": self.config.seed,
            "max_tokens": self.config.max_tokens,
            "response_format": response_format,
        })
    }

    /// System and user messages; images as `image_url` parts with PNG data URLs. The schema
    /// is spelled out in the text too, for servers that only take `json_object`.
    fn first_messages(prompt: &Prompt<'_>, schema: &Value) -> Vec<Value> {
        let text = format!(
            "{}\n\nAnswer schema (JSON Schema):\n{}",
            prompt.user, schema
        );
        let user_content = if prompt.images.is_empty() {
            Value::String(text)
        } else {
            let mut parts = vec![json!({"type": "text", "text": text})];
            for image in &prompt.images {
                let b64 = base64::engine::general_purpose::STANDARD.encode(image.png);
                parts.push(json!({
                    "type": "image_url",
                    "image_url": {"url": format!("data:image/png;base64,{b64}")},
                }));
            }
            Value::Array(parts)
        };
        vec![
            json!({"role": "system", "content": prompt.system}),
            json!({"role": "user", "content": user_content}),
        ]
    }

    /// One call: cache, then up to 1 + `max_retries` answers, each parsed and checked.
    fn ask<A>(
        &self,
        prompt: Prompt<'_>,
        schema: Value,
        check: impl Fn(&A) -> Result<(), ValidationError>,
    ) -> Result<A, ReasonerError>
    where
        A: DeserializeOwned + Serialize,
    {
        let call = prompt.call;
        let key = request_key(
            &self.config.model,
            call.id,
            PROMPT_VERSION,
            &prompt.keyed_request(),
        );
        let accept = |text: &str| -> Result<A, BadAnswer> {
            let answer: A = answer::parse(text)?;
            check(&answer)?;
            Ok(answer)
        };
        if let Some(cache) = &self.cache
            && let Some(stored) = cache.load(call.id, &self.config.model, PROMPT_VERSION, &key)
        {
            match accept(&stored.to_string()) {
                Ok(answer) => {
                    cache.mark_hit();
                    return Ok(answer);
                }
                Err(bad) => cache.reject(call.id, &key, &format!("answer fails its checks: {bad}")),
            }
        }

        let mut messages = Self::first_messages(&prompt, &schema);
        let attempts = 1 + self.config.max_retries;
        let mut last = BadAnswer::whole("no answer");
        for attempt in 1..=attempts {
            let reply = self.complete(&prompt, &messages, &schema)?;
            let result = match (&reply.content, &reply.refusal) {
                (Some(text), _) => accept(text).map_err(|mut bad| {
                    if reply.finish_reason.as_deref() == Some("length") {
                        bad.reason
                            .push_str(" (the answer was cut off at max_tokens)");
                    }
                    bad
                }),
                (None, Some(refusal)) => Err(BadAnswer::whole(format!("refused: {refusal}"))),
                (None, None) => Err(BadAnswer::whole("empty answer")),
            };
            match result {
                Ok(answer) => {
                    self.store(call, &key, &answer);
                    return Ok(answer);
                }
                Err(bad) => {
                    log::warn!("{}: answer {attempt}/{attempts} invalid: {bad}", call.name);
                    messages.push(json!({
                        "role": "assistant",
                        "content": reply.content.clone().unwrap_or_default(),
                    }));
                    messages.push(json!({
                        "role": "user",
                        "content": format!(
                            "Your answer was invalid because {bad}. Answer again with one JSON \
                    object that follows the schema and fixes this."
                        ),
                    }));
                    last = bad;
                }
            }
        }
        Err(OpenAiError::InvalidAnswer {
            call: call.name,
            field: last.field,
            reason: last.reason,
            attempts,
        }
        .into_reasoner_error(call.name))
    }

    /// One completion; a server that refuses `json_schema` is asked again with `json_object`.
    fn complete(
        &self,
        prompt: &Prompt<'_>,
        messages: &[Value],
        schema: &Value,
    ) -> Result<ChatAnswer, ReasonerError> {
        let call = prompt.call.name;
        match self
            .client
            .complete(call, &self.body(prompt, messages, schema))
        {
            Err(OpenAiError::Refused {
                status: 400,
                message,
                ..
            }) if self.json_schema_accepted.load(Ordering::Relaxed)
                && rejects_json_schema(&message) =>
            {
                log::warn!(
                    "{call}: {} refused json_schema ({message}); using json_object from now on",
                    self.client.endpoint()
                );
                self.json_schema_accepted.store(false, Ordering::Relaxed);
                self.client
                    .complete(call, &self.body(prompt, messages, schema))
                    .map_err(|e| e.into_reasoner_error(call))
            }
            other => other.map_err(|e| e.into_reasoner_error(call)),
        }
    }

    fn store<A: Serialize>(&self, call: CallSpec, key: &str, answer: &A) {
        let Some(cache) = &self.cache else { return };
        let stored = serde_json::to_value(answer)
            .map_err(std::io::Error::other)
            .and_then(|value| {
                cache.store(call.id, &self.config.model, PROMPT_VERSION, key, &value)
            });
        if let Err(e) = stored {
            // The answer is good; only its replay is lost.
            log::warn!(
                "{}: answer not cached in {}: {e}",
                call.name,
                cache.dir().display()
            );
        }
    }
}

/// Whether a 400's message says the server does not take `response_format: json_schema`.
fn rejects_json_schema(message: &str) -> bool {
    let m = message.to_ascii_lowercase();
    m.contains("json_schema") || m.contains("response_format")
}

fn bad_request(call: CallSpec, e: prompts::BadRequest) -> ReasonerError {
    ReasonerError::MissingInput {
        call: call.name,
        what: e.what,
    }
}

/// Task recognition has no checks of its own in the trait: names must be key-safe, relations
/// must point at listed objects, and objects must be among the detections when there are any.
fn check_task_recognition(
    answer: &TaskRecognition,
    request: &TaskRecognitionRequest,
) -> Result<(), ValidationError> {
    v::text("task_text", &answer.task_text, v::MAX_TEXT_BYTES)?;
    if answer.task_text.trim().is_empty() {
        return Err(ValidationError::Invalid {
            field: "task_text".into(),
            reason: "empty instruction".into(),
        });
    }
    v::items("objects", answer.objects.len(), 1024)?;
    for (i, o) in answer.objects.iter().enumerate() {
        v::name(&format!("objects[{i}].name"), &o.name)?;
        if !request.detections.is_empty() && !request.detections.iter().any(|d| d.label == o.name) {
            return Err(ValidationError::Invalid {
                field: format!("objects[{i}].name"),
                reason: format!("{} is not among the detections", o.name),
            });
        }
        for (j, r) in o.relations.iter().enumerate() {
            if !answer.objects.iter().any(|p| p.name == r.other) || r.other == o.name {
                return Err(ValidationError::Invalid {
                    field: format!("objects[{i}].relations[{j}].other"),
                    reason: format!("{} is not another task object", r.other),
                });
            }
        }
    }
    Ok(())
}

impl Reasoner for OpenAiReasoner {
    fn name(&self) -> String {
        format!("openai:{}", self.config.model)
    }

    fn recognize_task(
        &self,
        request: &TaskRecognitionRequest,
    ) -> Result<TaskRecognition, ReasonerError> {
        let prompt = prompts::task_recognition(request)
            .map_err(|e| bad_request(prompts::TASK_RECOGNITION, e))?;
        self.ask(prompt, schema::task_recognition(), |a: &TaskRecognition| {
            check_task_recognition(a, request)
        })
    }

    fn recognize_subtasks(
        &self,
        request: &SubtaskRecognitionRequest,
    ) -> Result<SubtaskRecognition, ReasonerError> {
        let prompt = prompts::subtask_recognition(request)
            .map_err(|e| bad_request(prompts::SUBTASK_RECOGNITION, e))?;
        self.ask(
            prompt,
            schema::subtask_recognition(),
            |a: &SubtaskRecognition| a.check(request),
        )
    }

    fn group_grasps(&self, request: &GraspGroupingRequest) -> Result<GraspGrouping, ReasonerError> {
        let prompt = prompts::grasp_grouping(request)
            .map_err(|e| bad_request(prompts::GRASP_GROUPING, e))?;
        self.ask(prompt, schema::grasp_grouping(), |a: &GraspGrouping| {
            a.check(request)
        })
    }

    fn manipulation_constraint(
        &self,
        request: &ManipulationConstraintRequest,
    ) -> Result<ManipulationConstraint, ReasonerError> {
        let prompt = prompts::manipulation_constraint(request)
            .map_err(|e| bad_request(prompts::MANIPULATION_CONSTRAINT, e))?;
        self.ask(
            prompt,
            schema::manipulation_constraint(),
            ManipulationConstraint::validate,
        )
    }

    fn plan(&self, request: &PlanningRequest) -> Result<PlanAnswer, ReasonerError> {
        let prompt = prompts::planning(request).map_err(|e| bad_request(prompts::PLANNING, e))?;
        self.ask(prompt, schema::plan(), |a: &PlanAnswer| a.check(request))
    }

    fn filter_semantic(
        &self,
        request: &SemanticFilterRequest,
    ) -> Result<SemanticFilter, ReasonerError> {
        let prompt = prompts::semantic_filter(request)
            .map_err(|e| bad_request(prompts::SEMANTIC_FILTER, e))?;
        self.ask(prompt, schema::semantic_filter(), |a: &SemanticFilter| {
            a.check(request)
        })
    }

    fn compare(&self, request: &ComparisonRequest) -> Result<ComparisonAnswer, ReasonerError> {
        let prompt = prompts::comparison(request)
            .map_err(|e| bad_request(prompts::ITERATIVE_COMPARISON, e))?;
        self.ask(prompt, schema::comparison(), ComparisonAnswer::validate)
    }

    fn correct(&self, request: &CorrectionRequest) -> Result<Correction, ReasonerError> {
        let prompt = prompts::correction(request)
            .map_err(|e| bad_request(prompts::FAILURE_CORRECTION, e))?;
        self.ask(prompt, schema::correction(), Correction::validate)
    }
}
