//! Retrieval step I of the paper ("Text-based retrieval"): the skills whose subtask text
//! T̂_τi is most similar to the queried subtask description. Similarity is the cosine of
//! text embeddings stored per skill version and model, or BM25 when no model is loaded.
//! Steps II (semantic filtering) and III (object similarity) work on this step's top N_t.

use fmimic_shared::model::{Skill, SkillContent, SkillStatus};
use fmimic_shared::text::{Bm25, cosine};
use rusqlite::{Transaction, params};

use super::rows;
use super::{Bank, BankError};

/// Weight of the task text T_t beside the subtask text in a skill's score:
/// score = (1 − w)·sim(query, subtask) + w·sim(query, task). The paper ranks by the subtask;
/// the task text breaks near-ties between skills of different tasks.
pub const TASK_TEXT_WEIGHT: f64 = 0.25;
/// The model name reported when ranking by BM25.
pub const BM25_MODEL: &str = "bm25";

/// The embeddings of one skill version's texts.
#[derive(Debug, Clone)]
pub(super) struct Embedded {
    pub model: String,
    pub subtask: Vec<f32>,
    pub task: Vec<f32>,
}

fn f32s_to_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn bytes_to_f32s(what: &str, dim: usize, b: &[u8]) -> Result<Vec<f32>, BankError> {
    if b.len() != dim * 4 {
        return Err(BankError::Corrupt {
            what: what.to_owned(),
            reason: format!("{} bytes for {dim} floats", b.len()),
        });
    }
    Ok(b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

pub(super) fn write_embeddings(
    tx: &Transaction<'_>,
    skill_id: &str,
    version: u32,
    e: &Embedded,
) -> Result<(), BankError> {
    for (field, vector) in [("subtask", &e.subtask), ("task", &e.task)] {
        tx.execute(
            "INSERT INTO skill_embeddings (skill_id, version, model, field, dim, vector)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)
             ON CONFLICT (skill_id, version, model, field) DO NOTHING",
            params![
                skill_id,
                version,
                e.model,
                field,
                vector.len() as i64,
                f32s_to_bytes(vector)
            ],
        )?;
    }
    Ok(())
}

/// A retrieval candidate: the newest version of a skill among those with the wanted status.
struct Candidate {
    skill_id: String,
    version: u32,
    task_text: String,
    subtask_text: String,
    subtask_vec: Option<Vec<f32>>,
    task_vec: Option<Vec<f32>>,
}

impl Bank {
    /// The embeddings of a skill's texts with the bank's model (None without a model).
    pub(super) fn embed_content(
        &self,
        content: &SkillContent,
    ) -> Result<Option<Embedded>, BankError> {
        let Some(embedder) = &self.embedder else {
            return Ok(None);
        };
        let mut v = embedder.embed(&[&content.subtask_text, &content.task_text])?;
        let task = v.pop().unwrap_or_default();
        let subtask = v.pop().unwrap_or_default();
        Ok(Some(Embedded {
            model: embedder.model().to_owned(),
            subtask,
            task,
        }))
    }

    /// The model retrieval ranks with: the embedder's name, else [`BM25_MODEL`].
    pub fn retrieval_model(&self) -> &str {
        self.embedder.as_ref().map_or(BM25_MODEL, |e| e.model())
    }

    fn candidates(&self, status: Option<SkillStatus>) -> Result<Vec<Candidate>, BankError> {
        let model = self.embedder.as_ref().map(|e| e.model().to_owned());
        let mut stmt = self.conn.prepare_cached(
            "SELECT s.skill_id, s.version, s.task_text, s.subtask_text,
                    es.dim, es.vector, et.dim, et.vector
             FROM skills s
             LEFT JOIN skill_embeddings es ON es.skill_id = s.skill_id
                  AND es.version = s.version AND es.model = ?2 AND es.field = 'subtask'
             LEFT JOIN skill_embeddings et ON et.skill_id = s.skill_id
                  AND et.version = s.version AND et.model = ?2 AND et.field = 'task'
             WHERE (?1 IS NULL OR s.status = ?1)
               AND s.version = (SELECT MAX(t.version) FROM skills t
                    WHERE t.skill_id = s.skill_id AND (?1 IS NULL OR t.status = ?1))
             ORDER BY s.skill_id",
        )?;
        type Row = (
            String,
            u32,
            String,
            String,
            Option<i64>,
            Option<Vec<u8>>,
            Option<i64>,
            Option<Vec<u8>>,
        );
        let raw: Vec<Row> = stmt
            .query_map(params![status.map(rows::status_str), model], |r| {
                Ok((
                    r.get(0)?,
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                    r.get(6)?,
                    r.get(7)?,
                ))
            })?
            .collect::<Result<_, _>>()?;
        let decode = |what: String, dim: Option<i64>, b: Option<Vec<u8>>| match (dim, b) {
            (Some(d), Some(b)) => bytes_to_f32s(&what, d.max(0) as usize, &b).map(Some),
            _ => Ok(None),
        };
        raw.into_iter()
            .map(
                |(skill_id, version, task_text, subtask_text, ds, vs, dt, vt)| {
                    let what = format!("embedding of {skill_id}@{version}");
                    Ok(Candidate {
                        subtask_vec: decode(what.clone(), ds, vs)?,
                        task_vec: decode(what, dt, vt)?,
                        skill_id,
                        version,
                        task_text,
                        subtask_text,
                    })
                },
            )
            .collect()
    }

    /// The `top_n` skills whose texts are most similar to `text`, best first, with their
    /// scores; one version per skill (the newest with `status`, any status when `None`).
    pub fn retrieve(
        &self,
        text: &str,
        top_n: usize,
        status: Option<SkillStatus>,
    ) -> Result<Vec<(Skill, f64)>, BankError> {
        let mut candidates = self.candidates(status)?;
        let w = TASK_TEXT_WEIGHT;
        let scores: Vec<f64> = match &self.embedder {
            Some(embedder) => {
                // Versions stored before this model was loaded are embedded now (not stored:
                // `index_embeddings` does that).
                let missing: Vec<&str> = candidates
                    .iter()
                    .filter(|c| c.subtask_vec.is_none() || c.task_vec.is_none())
                    .flat_map(|c| [c.subtask_text.as_str(), c.task_text.as_str()])
                    .collect();
                if !missing.is_empty() {
                    let mut vectors = embedder.embed(&missing)?.into_iter();
                    for c in candidates
                        .iter_mut()
                        .filter(|c| c.subtask_vec.is_none() || c.task_vec.is_none())
                    {
                        c.subtask_vec = vectors.next();
                        c.task_vec = vectors.next();
                    }
                }
                let q = embedder.embed(&[text])?.pop().unwrap_or_default();
                candidates
                    .iter()
                    .map(|c| {
                        let s = c.subtask_vec.as_deref().map_or(0.0, |v| cosine(&q, v));
                        let t = c.task_vec.as_deref().map_or(0.0, |v| cosine(&q, v));
                        (1.0 - w) * s + w * t
                    })
                    .collect()
            }
            None => {
                let subtask = Bm25::new(
                    &candidates
                        .iter()
                        .map(|c| c.subtask_text.as_str())
                        .collect::<Vec<_>>(),
                );
                let task = Bm25::new(
                    &candidates
                        .iter()
                        .map(|c| c.task_text.as_str())
                        .collect::<Vec<_>>(),
                );
                subtask
                    .scores(text)
                    .into_iter()
                    .zip(task.scores(text))
                    .map(|(s, t)| (1.0 - w) * s + w * t)
                    .collect()
            }
        };
        let mut order: Vec<usize> = (0..candidates.len()).collect();
        order.sort_by(|&a, &b| {
            scores[b]
                .total_cmp(&scores[a])
                .then_with(|| candidates[a].skill_id.cmp(&candidates[b].skill_id))
        });
        order
            .into_iter()
            .take(top_n)
            .map(|i| {
                let c = &candidates[i];
                Ok((self.skill(&c.skill_id, Some(c.version))?, scores[i]))
            })
            .collect()
    }

    /// Stores the embeddings every skill version lacks for the bank's model; returns how many
    /// versions were embedded (0 without a model).
    pub fn index_embeddings(&mut self) -> Result<usize, BankError> {
        let Some(embedder) = self.embedder.clone() else {
            return Ok(0);
        };
        let model = embedder.model().to_owned();
        let missing: Vec<(String, u32, String, String)> = {
            let mut stmt = self.conn.prepare(
                "SELECT s.skill_id, s.version, s.subtask_text, s.task_text FROM skills s
                 WHERE (SELECT COUNT(*) FROM skill_embeddings e WHERE e.skill_id = s.skill_id
                        AND e.version = s.version AND e.model = ?1) < 2
                 ORDER BY s.skill_id, s.version",
            )?;
            stmt.query_map([&model], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?))
            })?
            .collect::<Result<_, _>>()?
        };
        for chunk in missing.chunks(256) {
            let texts: Vec<&str> = chunk
                .iter()
                .flat_map(|(_, _, s, t)| [s.as_str(), t.as_str()])
                .collect();
            let mut vectors = embedder.embed(&texts)?.into_iter();
            let tx = self.conn.transaction()?;
            for (skill_id, version, _, _) in chunk {
                let e = Embedded {
                    model: model.clone(),
                    subtask: vectors.next().unwrap_or_default(),
                    task: vectors.next().unwrap_or_default(),
                };
                write_embeddings(&tx, skill_id, *version, &e)?;
            }
            tx.commit()?;
        }
        Ok(missing.len())
    }
}
