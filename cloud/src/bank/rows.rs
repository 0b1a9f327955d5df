//! Encoding of records into rows and back: CBOR for content with floats (hashed bytes, exact),
//! JSON for the small text-only parts a person may read with `sqlite3`.

use fmimic_shared::model::{ContentHash, Phase, Skill, SkillStatus, ValidationSummary};
use rusqlite::Row;
use serde::Serialize;
use serde::de::DeserializeOwned;

use super::BankError;

pub fn cbor<T: Serialize>(what: &str, value: &T) -> Result<Vec<u8>, BankError> {
    let mut buf = Vec::new();
    ciborium::into_writer(value, &mut buf).map_err(|e| BankError::Encode {
        what: what.to_owned(),
        reason: e.to_string(),
    })?;
    Ok(buf)
}

pub fn from_cbor<T: DeserializeOwned>(what: &str, bytes: &[u8]) -> Result<T, BankError> {
    ciborium::from_reader(bytes).map_err(|e| BankError::Corrupt {
        what: what.to_owned(),
        reason: e.to_string(),
    })
}

/// A stored `blake3:<hex>` string as a [`ContentHash`], checked for form.
pub fn hash_from_str(what: &str, s: String) -> Result<ContentHash, BankError> {
    use fmimic_shared::validate::Validate;
    let corrupt = |reason: String| BankError::Corrupt {
        what: what.to_owned(),
        reason,
    };
    let h: ContentHash =
        serde_json::from_value(serde_json::Value::String(s)).map_err(|e| corrupt(e.to_string()))?;
    h.validate().map_err(|e| corrupt(e.to_string()))?;
    Ok(h)
}

pub fn status_str(s: SkillStatus) -> &'static str {
    match s {
        SkillStatus::Candidate => "candidate",
        SkillStatus::Validated => "validated",
        SkillStatus::Published => "published",
        SkillStatus::Retired => "retired",
    }
}

pub fn parse_status(s: &str) -> Option<SkillStatus> {
    Some(match s {
        "candidate" => SkillStatus::Candidate,
        "validated" => SkillStatus::Validated,
        "published" => SkillStatus::Published,
        "retired" => SkillStatus::Retired,
        _ => return None,
    })
}

pub fn phase_str(p: Phase) -> String {
    serde_json::to_value(p)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_else(|| format!("{p:?}").to_lowercase())
}

pub fn to_i64(what: &'static str, value: u64) -> Result<i64, BankError> {
    i64::try_from(value).map_err(|_| BankError::OutOfRange { what, value })
}

/// Columns of a skill row, in the order [`RawSkill::from_row`] reads them.
pub const SKILL_COLUMNS: &str = "skill_id, version, schema_version, content_hash, \
     created_unix_ms, supersedes, status, validation, content";

/// A skill row as stored, before its content is checked and decoded.
#[derive(Debug)]
pub struct RawSkill {
    pub skill_id: String,
    pub version: u32,
    pub schema_version: u32,
    pub content_hash: String,
    pub created_unix_ms: i64,
    pub supersedes: Option<u32>,
    pub status: String,
    pub validation: Option<String>,
    pub content: Vec<u8>,
}

impl RawSkill {
    pub fn from_row(r: &Row<'_>) -> rusqlite::Result<Self> {
        Ok(Self {
            skill_id: r.get(0)?,
            version: r.get(1)?,
            schema_version: r.get(2)?,
            content_hash: r.get(3)?,
            created_unix_ms: r.get(4)?,
            supersedes: r.get(5)?,
            status: r.get(6)?,
            validation: r.get(7)?,
            content: r.get(8)?,
        })
    }

    /// The skill, after checking that the stored bytes hash to the stored content hash.
    pub fn decode(self) -> Result<Skill, BankError> {
        let what = format!("skill {}@{}", self.skill_id, self.version);
        let corrupt = |reason: String| BankError::Corrupt {
            what: what.clone(),
            reason,
        };
        let actual = ContentHash::of_bytes(&self.content);
        if actual.as_str() != self.content_hash {
            return Err(corrupt(format!(
                "content hashes to {actual}, the row says {}",
                self.content_hash
            )));
        }
        let status = parse_status(&self.status)
            .ok_or_else(|| corrupt(format!("unknown status {:?}", self.status)))?;
        let validation: Option<ValidationSummary> = match &self.validation {
            None => None,
            Some(text) => {
                Some(serde_json::from_str(text).map_err(|e| corrupt(format!("validation: {e}")))?)
            }
        };
        let created_unix_ms = u64::try_from(self.created_unix_ms)
            .map_err(|_| corrupt(format!("created_unix_ms {}", self.created_unix_ms)))?;
        Ok(Skill {
            schema_version: self.schema_version,
            content: from_cbor(&what, &self.content)?,
            skill_id: self.skill_id,
            version: self.version,
            status,
            content_hash: actual,
            created_unix_ms,
            supersedes: self.supersedes,
            validation,
        })
    }
}
