//! Skill knowledge retrieval (paper "Skill knowledge retrieval"), per subtask:
//! (I) text-based retrieval — the N_t skills whose subtask text is most similar to the query
//! (the text encoder when one is given, else BM25); (II) semantic constraint filtering — the
//! reasoner keeps the N_Φ whose Φ_s fit; (III) visual matching — of those, the skill whose
//! master and slave objects are most similar to the perceived ones (here: shape descriptors of
//! the objects' bounding boxes and meshes, standing in for CLIP image similarity). Skills that
//! tie on all three (the same subtask text on the same objects, learned for two tasks: "grasp
//! the brush" of a sweep and of a spread) go to the one learned for the task asked for, by the
//! similarity of its task text to the instruction.

use std::collections::BTreeMap;

use fmimic_shared::model::{ObjectProperties, SkillStatus};
use fmimic_shared::reasoner::{Reasoner, SemanticFilterRequest, SkillCandidate};
use fmimic_shared::text::{Bm25, TextEmbedder, TextError, cosine};

use super::{ExecutorError, SkillRecord};
use crate::adapter::SceneObject;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetrievalParams {
    /// N_t: skills kept by text similarity (the paper's robustness study retrieves 12).
    pub text_top_n: usize,
    /// N_Φ: skills kept by the semantic filter.
    pub semantic_keep: usize,
}

impl Default for RetrievalParams {
    fn default() -> Self {
        Self {
            text_top_n: 12,
            semantic_keep: 4,
        }
    }
}

/// The chosen skill and how it was chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct Retrieved {
    pub skill: SkillRecord,
    pub text_score: f64,
    pub shape_similarity: f64,
    /// How many skills each step kept: text (N_t), semantic (N_Φ), objects present.
    pub kept: [usize; 3],
}

/// Similarity of `query` to each document: cosine of the embeddings, else BM25.
pub fn text_scores(
    query: &str,
    docs: &[&str],
    embedder: Option<&dyn TextEmbedder>,
) -> Result<Vec<f64>, TextError> {
    match embedder {
        Some(e) => {
            let mut texts = Vec::with_capacity(docs.len() + 1);
            texts.push(query);
            texts.extend_from_slice(docs);
            let v = e.embed(&texts)?;
            Ok(v[1..].iter().map(|d| cosine(&v[0], d)).collect())
        }
        None => Ok(Bm25::new(docs).scores(query)),
    }
}

/// Shape similarity of two objects in (0, 1]: 1 for the same mesh; else the geometric mean of
/// the ratios of their sorted bounding-box extents (scale- and orientation-aware, not
/// order-aware).
pub fn shape_similarity(a: &ObjectProperties, b: &ObjectProperties) -> f64 {
    if let (Some(ma), Some(mb)) = (&a.mesh, &b.mesh)
        && ma == mb
    {
        return 1.0;
    }
    let sorted = |s: [f64; 3]| {
        let mut s = s.map(|x| x.max(1e-4));
        s.sort_by(f64::total_cmp);
        s
    };
    let (sa, sb) = (sorted(a.bbox_size_m), sorted(b.bbox_size_m));
    (0..3)
        .map(|i| sa[i].min(sb[i]) / sa[i].max(sb[i]))
        .product::<f64>()
        .cbrt()
}

/// The newest version of each skill that is not retired.
fn usable(skills: &[SkillRecord]) -> Vec<&SkillRecord> {
    let mut newest: BTreeMap<&str, &SkillRecord> = BTreeMap::new();
    for s in skills.iter().filter(|s| s.status != SkillStatus::Retired) {
        let e = newest.entry(s.skill_id.as_str()).or_insert(s);
        if s.version > e.version {
            *e = s;
        }
    }
    newest.into_values().collect()
}

/// The three-step retrieval of a skill for `subtask` in `scene`.
pub fn retrieve_skill(
    subtask: &str,
    instruction: &str,
    scene: &[SceneObject],
    skills: &[SkillRecord],
    embedder: Option<&dyn TextEmbedder>,
    reasoner: &dyn Reasoner,
    params: &RetrievalParams,
) -> Result<Retrieved, ExecutorError> {
    let no_skill = |reason: String| ExecutorError::NoSkill {
        subtask: subtask.to_owned(),
        reason,
    };
    let pool = usable(skills);
    if pool.is_empty() {
        return Err(no_skill("the skill source holds no usable skill".into()));
    }
    // (I) text similarity, top N_t (skills sharing nothing with the query are dropped).
    let docs: Vec<&str> = pool
        .iter()
        .map(|s| s.content.subtask_text.as_str())
        .collect();
    let scores =
        text_scores(subtask, &docs, embedder).map_err(|source| ExecutorError::TextSimilarity {
            subtask: subtask.to_owned(),
            source,
        })?;
    let mut order: Vec<usize> = (0..pool.len()).filter(|&i| scores[i] > 0.0).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
    order.truncate(params.text_top_n.max(1));
    if order.is_empty() {
        return Err(no_skill(format!(
            "no skill's subtask text is similar to it ({} skills)",
            pool.len()
        )));
    }
    // (II) semantic constraint filtering by the reasoner, N_Φ.
    let request = SemanticFilterRequest {
        subtask_text: subtask.to_owned(),
        candidates: order
            .iter()
            .map(|&i| SkillCandidate {
                skill_id: pool[i].skill_id.clone(),
                version: pool[i].version,
                subtask_text: pool[i].content.subtask_text.clone(),
                semantic: pool[i].content.semantic.clone(),
            })
            .collect(),
        keep: params.semantic_keep.max(1),
    };
    let filter =
        reasoner
            .filter_semantic(&request)
            .map_err(|source| ExecutorError::SemanticFilter {
                subtask: subtask.to_owned(),
                source,
            })?;
    filter
        .check(&request)
        .map_err(|e| ExecutorError::InvalidSemanticFilter {
            subtask: subtask.to_owned(),
            reason: e.to_string(),
        })?;
    let kept: Vec<usize> = filter.keep.iter().map(|&k| order[k]).collect();
    // (III) object similarity: the skill's objects must be in the scene; the most similar wins
    // (ties keep the semantic filter's order). Objects without perceived properties match
    // fully: only their presence is known.
    let mut tied: Vec<(usize, f64)> = Vec::new();
    let mut present = 0;
    for &i in &kept {
        let c = &pool[i].content;
        let mut sims = Vec::new();
        let mut missing = false;
        for o in [&c.master, &c.slave] {
            if o.category == "gripper" || o.name == "gripper" {
                continue;
            }
            match scene.iter().find(|s| s.name == o.name) {
                Some(s) => sims.push(
                    s.properties
                        .as_ref()
                        .map_or(1.0, |p| shape_similarity(o, p)),
                ),
                None => missing = true,
            }
        }
        if missing {
            continue;
        }
        present += 1;
        let sim = if sims.is_empty() {
            1.0
        } else {
            sims.iter().sum::<f64>() / sims.len() as f64
        };
        match tied.first() {
            Some(&(_, b)) if sim > b + 1e-12 => tied = vec![(i, sim)],
            Some(&(_, b)) if sim >= b - 1e-12 => tied.push((i, sim)),
            Some(_) => {}
            None => tied.push((i, sim)),
        }
    }
    // Ties: the skill learned for the task asked for (ties again keep the filter's order).
    let best = if tied.len() > 1 {
        let tasks: Vec<&str> = tied
            .iter()
            .map(|&(i, _)| pool[i].content.task_text.as_str())
            .collect();
        let by_task = text_scores(instruction, &tasks, embedder).map_err(|source| {
            ExecutorError::TextSimilarity {
                subtask: subtask.to_owned(),
                source,
            }
        })?;
        let mut pick = 0;
        for k in 1..tied.len() {
            if by_task[k] > by_task[pick] + 1e-12 {
                pick = k;
            }
        }
        tied.get(pick).copied()
    } else {
        tied.first().copied()
    };
    let (i, sim) = best.ok_or_else(|| {
        no_skill(format!(
            "the objects of the {} skills kept by the semantic filter ({}) are not in the scene",
            kept.len(),
            kept.iter()
                .map(|&i| pool[i].skill_id.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })?;
    Ok(Retrieved {
        skill: pool[i].clone(),
        text_score: scores[i],
        shape_similarity: sim,
        kept: [order.len(), kept.len(), present],
    })
}
