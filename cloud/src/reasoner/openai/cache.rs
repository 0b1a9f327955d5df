//! Every accepted answer, stored by request hash so that a run replays without the server.
//!
//! Key = BLAKE3 of the canonical JSON (keys sorted) of {model, call, prompt version, request},
//! where the request's images are replaced by their BLAKE3 hashes. One file per answer,
//! `<dir>/<call>-<key>.json`, written to a temporary file and renamed into place. An entry is
//! never trusted blindly: unreadable, foreign or mismatched entries are ignored and reported,
//! and the caller re-validates the answer before using it.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

use super::error::OpenAiError;

/// Format of a cache entry.
const ENTRY_VERSION: u32 = 1;
/// Largest entry read back, bytes.
const MAX_ENTRY_BYTES: u64 = 16 * 1024 * 1024;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    entry_version: u32,
    key: String,
    call: String,
    model: String,
    prompt_version: u32,
    answer: Value,
}

/// What the cache did so far; `rejected` says which entries were ignored and why.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CacheStats {
    pub hits: u64,
    pub misses: u64,
    pub stored: u64,
    pub rejected: Vec<String>,
}

#[derive(Debug)]
pub struct AnswerCache {
    dir: PathBuf,
    stats: Mutex<CacheStats>,
    temp_counter: AtomicU64,
}

/// The same JSON with every object's keys in sorted order (whatever serde_json's map is).
pub fn canonical(value: &Value) -> Value {
    match value {
        Value::Object(map) => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            let mut out = Map::new();
            for k in keys {
                out.insert(k.clone(), canonical(&map[k]));
            }
            Value::Object(out)
        }
        Value::Array(items) => Value::Array(items.iter().map(canonical).collect()),
        other => other.clone(),
    }
}

/// The cache key of one request (hex BLAKE3). `request` must already carry image hashes
/// in place of image bytes.
pub fn request_key(model: &str, call: &str, prompt_version: u32, request: &Value) -> String {
    let keyed = canonical(&json!({
        "model": model,
        "call": call,
        "prompt_version": prompt_version,
        "request": request,
    }));
    blake3::hash(keyed.to_string().as_bytes())
        .to_hex()
        .to_string()
}

impl AnswerCache {
    pub fn open(dir: &Path) -> Result<Self, OpenAiError> {
        std::fs::create_dir_all(dir).map_err(|source| OpenAiError::CacheDir {
            dir: dir.to_owned(),
            source,
        })?;
        Ok(Self {
            dir: dir.to_owned(),
            stats: Mutex::new(CacheStats::default()),
            temp_counter: AtomicU64::new(0),
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn path_of(&self, call: &str, key: &str) -> PathBuf {
        self.dir.join(format!("{call}-{key}.json"))
    }

    pub fn stats(&self) -> CacheStats {
        self.stats.lock().map(|s| s.clone()).unwrap_or_default()
    }

    fn update(&self, f: impl FnOnce(&mut CacheStats)) {
        if let Ok(mut s) = self.stats.lock() {
            f(&mut s);
        }
    }

    /// Ignores the entry (a miss) and says why: a log warning and [`CacheStats::rejected`].
    pub fn reject(&self, call: &str, key: &str, reason: &str) {
        let line = format!("{}: {reason}", self.path_of(call, key).display());
        log::warn!("reasoner cache entry ignored: {line}");
        self.update(|s| {
            s.misses += 1;
            s.rejected.push(line);
        });
    }

    /// Counts a loaded answer that passed the call's checks.
    pub fn mark_hit(&self) {
        self.update(|s| s.hits += 1);
    }

    /// The stored answer for this key, if a sound entry exists. The answer still has to pass
    /// the call's checks: then call [`AnswerCache::mark_hit`], else [`AnswerCache::reject`].
    pub fn load(&self, call: &str, model: &str, prompt_version: u32, key: &str) -> Option<Value> {
        let path = self.path_of(call, key);
        let text = match read_bounded(&path) {
            Ok(Some(t)) => t,
            Ok(None) => {
                self.update(|s| s.misses += 1);
                return None;
            }
            Err(reason) => {
                self.reject(call, key, &reason);
                return None;
            }
        };
        let entry: Entry = match serde_json::from_str(&text) {
            Ok(e) => e,
            Err(e) => {
                self.reject(call, key, &format!("not a cache entry: {e}"));
                return None;
            }
        };
        let mismatch = if entry.entry_version != ENTRY_VERSION {
            Some(format!("entry version {}", entry.entry_version))
        } else if entry.key != key {
            Some(format!("holds key {}", entry.key))
        } else if entry.call != call || entry.model != model {
            Some(format!("holds {} / {}", entry.call, entry.model))
        } else if entry.prompt_version != prompt_version {
            Some(format!("prompt version {}", entry.prompt_version))
        } else {
            None
        };
        if let Some(m) = mismatch {
            self.reject(call, key, &format!("does not match the request ({m})"));
            return None;
        }
        Some(entry.answer)
    }

    /// Writes the entry atomically: a temporary file in the same directory, then a rename.
    pub fn store(
        &self,
        call: &str,
        model: &str,
        prompt_version: u32,
        key: &str,
        answer: &Value,
    ) -> std::io::Result<()> {
        let entry = Entry {
            entry_version: ENTRY_VERSION,
            key: key.to_owned(),
            call: call.to_owned(),
            model: model.to_owned(),
            prompt_version,
            answer: answer.clone(),
        };
        let bytes = serde_json::to_vec_pretty(&entry).map_err(std::io::Error::other)?;
        let n = self.temp_counter.fetch_add(1, Ordering::Relaxed);
        let temp = self
            .dir
            .join(format!(".{call}-{key}.{}.{n}.tmp", std::process::id()));
        let written = (|| {
            let mut f = std::fs::File::create(&temp)?;
            f.write_all(&bytes)?;
            f.sync_all()?;
            std::fs::rename(&temp, self.path_of(call, key))
        })();
        if written.is_err() {
            // Best effort: a leftover temp file is harmless (never read).
            let _ = std::fs::remove_file(&temp);
        }
        written?;
        self.update(|s| s.stored += 1);
        Ok(())
    }
}

/// The file's text; `None` when it does not exist; an error string when unreadable or too big.
fn read_bounded(path: &Path) -> Result<Option<String>, String> {
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("unreadable: {e}")),
    };
    if meta.len() > MAX_ENTRY_BYTES {
        return Err(format!("{} bytes, at most {MAX_ENTRY_BYTES}", meta.len()));
    }
    std::fs::read_to_string(path)
        .map(Some)
        .map_err(|e| format!("unreadable: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("fmimic-cache-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn keys_ignore_key_order_and_see_every_input() {
        let a = json!({"x": 1, "y": {"b": 2, "a": [1, 2]}});
        let b: Value = serde_json::from_str(r#"{"y": {"a": [1, 2], "b": 2}, "x": 1}"#).unwrap();
        let k = request_key("m", "plan", 1, &a);
        assert_eq!(k, request_key("m", "plan", 1, &b));
        assert_eq!(k.len(), 64);
        assert_ne!(k, request_key("m2", "plan", 1, &a));
        assert_ne!(k, request_key("m", "correct", 1, &a));
        assert_ne!(k, request_key("m", "plan", 2, &a));
        assert_ne!(k, request_key("m", "plan", 1, &json!({"x": 1})));
    }

    #[test]
    fn stored_answers_load_and_bad_entries_are_reported() {
        let dir = temp_dir("roundtrip");
        let cache = AnswerCache::open(&dir).unwrap();
        let answer = json!({"keep": [0]});
        assert_eq!(cache.load("semantic_filter", "m", 1, "k1"), None);
        cache
            .store("semantic_filter", "m", 1, "k1", &answer)
            .unwrap();
        assert_eq!(cache.load("semantic_filter", "m", 1, "k1"), Some(answer));
        cache.mark_hit();
        // The same file under another model or prompt version is not this request's answer.
        assert_eq!(cache.load("semantic_filter", "m2", 1, "k1"), None);
        // No temp files left behind.
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names, vec!["semantic_filter-k1.json".to_owned()]);

        std::fs::write(
            cache.path_of("semantic_filter", "k1"),
            "{\"entry_version\": 1,",
        )
        .unwrap();
        assert_eq!(cache.load("semantic_filter", "m", 1, "k1"), None);
        let stats = cache.stats();
        assert_eq!((stats.hits, stats.misses, stats.stored), (1, 3, 1));
        assert_eq!(stats.rejected.len(), 2, "{:?}", stats.rejected);
        assert!(stats.rejected[1].contains("not a cache entry"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
