//! From the model's text to a checked answer: strip Markdown fences, parse JSON, deserialize
//! into the answer type (naming the path of a missing or mistyped field), then the answer's own
//! checks. Every failure is a [`BadAnswer`] naming the field, which goes back to the model.

use fmimic_shared::validate::ValidationError;
use serde::de::DeserializeOwned;

/// Why one answer was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct BadAnswer {
    /// JSON path of the offending value (`groups[1].members`), `answer` for the whole.
    pub field: String,
    pub reason: String,
}

impl std::fmt::Display for BadAnswer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl BadAnswer {
    pub fn whole(reason: impl Into<String>) -> Self {
        Self {
            field: "answer".into(),
            reason: reason.into(),
        }
    }
}

impl From<ValidationError> for BadAnswer {
    fn from(e: ValidationError) -> Self {
        let (field, reason) = match e {
            ValidationError::NonFinite { field } => (field, "non-finite value".to_owned()),
            ValidationError::TooLong { field, len, max } => {
                (field, format!("{len} bytes, at most {max} allowed"))
            }
            ValidationError::TooMany { field, len, max } => {
                (field, format!("{len} items, at most {max} allowed"))
            }
            ValidationError::Invalid { field, reason } => (field, reason),
            other @ ValidationError::WrongVersion { .. } => ("answer".into(), other.to_string()),
        };
        Self { field, reason }
    }
}

/// The JSON inside a ```json … ``` fence if the text has one, else the trimmed text.
pub fn strip_fences(text: &str) -> &str {
    let t = text.trim();
    let Some(start) = t.find("```") else {
        return t;
    };
    let after = &t[start + 3..];
    // The info string ("json", "JSON", …) runs to the end of the fence's line.
    let body = match after.find('\n') {
        Some(nl) => &after[nl + 1..],
        None => after,
    };
    match body.rfind("```") {
        Some(end) => body[..end].trim(),
        None => body.trim(),
    }
}

/// Parses and deserializes an answer; a missing field is named by its full path.
pub fn parse<A: DeserializeOwned>(text: &str) -> Result<A, BadAnswer> {
    let json = strip_fences(text);
    if json.is_empty() {
        return Err(BadAnswer::whole("empty answer"));
    }
    let mut de = serde_json::Deserializer::from_str(json);
    let answer = serde_path_to_error::deserialize::<_, A>(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let reason = inner.to_string();
        let base = if path == "." { String::new() } else { path };
        // serde reports a missing field at its parent; name the field itself.
        let field = match reason
            .strip_prefix("missing field `")
            .and_then(|r| r.split('`').next())
        {
            Some(name) if base.is_empty() => name.to_owned(),
            Some(name) => format!("{base}.{name}"),
            None if base.is_empty() => "answer".to_owned(),
            None => base,
        };
        BadAnswer { field, reason }
    })?;
    de.end()
        .map_err(|e| BadAnswer::whole(format!("text after the JSON value: {e}")))?;
    Ok(answer)
}

#[cfg(test)]
mod tests {
    use fmimic_shared::reasoner::{GraspGrouping, SemanticFilter};

    use super::*;

    #[test]
    fn fences_are_stripped() {
        assert_eq!(strip_fences("```json\n{\"a\":1}\n```"), "{\"a\":1}");
        assert_eq!(strip_fences("Sure:\n```\n{}\n```\nDone."), "{}");
        assert_eq!(strip_fences("  {\"a\":1} "), "{\"a\":1}");
    }

    #[test]
    fn errors_name_the_field() {
        let e = parse::<GraspGrouping>(r#"{"semantic":{"text":"t","groups":[]}}"#).unwrap_err();
        assert_eq!(e.field, "groups");
        assert!(e.reason.contains("missing field"), "{e}");

        let e = parse::<GraspGrouping>(
            r#"{"semantic":{"text":"t","groups":[]},"groups":[{"part":"rim","members":"0"}]}"#,
        )
        .unwrap_err();
        assert_eq!(e.field, "groups[0].members");
        assert!(e.reason.contains("invalid type"), "{e}");

        let e = parse::<GraspGrouping>(r#"{"semantic":{"groups":[]},"groups":[]}"#).unwrap_err();
        assert_eq!(e.field, "semantic.text");

        // Truncated JSON is reported where it broke off.
        let e = parse::<SemanticFilter>("{\"keep\": [0,").unwrap_err();
        assert_eq!(e.field, "keep");
        assert!(e.reason.contains("EOF"), "{e}");
        let e = parse::<SemanticFilter>("keep: 0").unwrap_err();
        assert_eq!(e.field, "answer");

        let e = parse::<SemanticFilter>("{\"keep\": []} and more").unwrap_err();
        assert!(e.reason.contains("after the JSON"), "{e}");

        let e = parse::<SemanticFilter>(r#"{"keep": [], "why": "x"}"#).unwrap_err();
        assert!(e.reason.contains("unknown field"), "{e}");
    }
}
