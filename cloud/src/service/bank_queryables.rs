//! The bank's records and retrieval as queryables: `<p>/bank/skills/**`, `<p>/bank/plans/*`,
//! `<p>/bank/query`, `<p>/bank/events/since/<seq>`.

use std::sync::Arc;
use std::thread::JoinHandle;

use fmimic_shared::model::{ObjectProperties, SkillStatus};
use fmimic_shared::protocol::{
    Message, RankedSkill, RetrievalRequest, RetrievalResponse, decode, encode,
};
use fmimic_shared::validate::SCHEMA_VERSION;
use zenoh::Wait;
use zenoh::key_expr::KeyExpr;
use zenoh::query::Query;

use super::error::zenoh_err;
use super::{POLL, ServiceError, Shared, spawn_loop};
use crate::bank::SkillFilter;

/// Most events one since-query returns; the edge asks again from the last one it got.
pub(crate) const MAX_EVENTS_PER_QUERY: usize = 10_000;

/// Declares a queryable on `key` and serves it with `handle` on its own thread.
pub(crate) fn serve_queryable(
    shared: &Arc<Shared>,
    name: &str,
    key: String,
    handle: impl Fn(&Arc<Shared>, &Query) + Send + 'static,
) -> Result<JoinHandle<()>, ServiceError> {
    let queryable = shared
        .session
        .declare_queryable(key.clone())
        .wait()
        .map_err(zenoh_err(format!("declaring the queryable {key}")))?;
    spawn_loop(shared, name, move |shared| {
        match queryable.recv_timeout(POLL) {
            Ok(Some(query)) => {
                handle(shared, &query);
                true
            }
            Ok(None) => true,
            Err(_) => false,
        }
    })
}

/// Replies an encoded message on `key`; a failed reply is logged (the querier timed out).
pub(crate) fn reply<M: Message>(query: &Query, key: &str, message: &M) {
    match encode(message) {
        Ok(bytes) => {
            if let Err(e) = query.reply(key, bytes).wait() {
                log::warn!("reply on {key}: {e}");
            }
        }
        Err(e) => reply_error(query, &format!("cannot encode the reply: {e}")),
    }
}

pub(crate) fn reply_error(query: &Query, reason: &str) {
    if let Err(e) = query.reply_err(reason.to_owned()).wait() {
        log::warn!("error reply on {}: {e}", query.key_expr());
    }
}

/// Refuses a query: logged, counted, answered with an error reply.
pub(crate) fn refuse(shared: &Shared, query: &Query, reason: &str) {
    shared.refuse(query.key_expr().as_str(), reason);
    reply_error(query, reason);
}

fn payload(query: &Query) -> Vec<u8> {
    query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default()
}

fn intersects(query: &Query, key: &str) -> bool {
    KeyExpr::try_from(key).is_ok_and(|k| query.key_expr().intersects(&k))
}

pub(crate) fn spawn_skills(shared: &Arc<Shared>) -> Result<JoinHandle<()>, ServiceError> {
    serve_queryable(shared, "skills", shared.keys.bank_skills_all(), |s, q| {
        serve_skills(s, q)
    })
}

/// Every stored version whose key the query names (exact, or by wildcard).
fn serve_skills(shared: &Shared, query: &Query) {
    let key = query.key_expr().as_str().to_owned();
    let result = match shared.keys.parse_bank_skill(&key) {
        Some((skill_id, version)) => shared
            .bank()
            .skill(&skill_id, Some(version))
            .map(|s| vec![s]),
        None => shared.bank().skills(&SkillFilter::default()),
    };
    match result {
        Ok(skills) => {
            for s in skills {
                let Ok(k) = shared.keys.bank_skill(&s.skill_id, s.version) else {
                    continue;
                };
                if intersects(query, &k) {
                    reply(query, &k, &s);
                }
            }
        }
        Err(crate::bank::BankError::UnknownSkill { .. }) => {}
        Err(e) => refuse(shared, query, &e.to_string()),
    }
}

pub(crate) fn spawn_plans(shared: &Arc<Shared>) -> Result<JoinHandle<()>, ServiceError> {
    serve_queryable(shared, "plans", shared.keys.bank_plans_all(), |s, q| {
        serve_plans(s, q)
    })
}

fn serve_plans(shared: &Shared, query: &Query) {
    let key = query.key_expr().as_str().to_owned();
    let result = match shared.keys.parse_bank_plan(&key) {
        Some(plan_id) => shared.bank().plan(&plan_id).map(|p| vec![p]),
        None => shared.bank().plans(),
    };
    match result {
        Ok(plans) => {
            for p in plans {
                let Ok(k) = shared.keys.bank_plan(&p.plan_id) else {
                    continue;
                };
                if intersects(query, &k) {
                    reply(query, &k, &p);
                }
            }
        }
        Err(crate::bank::BankError::UnknownPlan { .. }) => {}
        Err(e) => refuse(shared, query, &e.to_string()),
    }
}

pub(crate) fn spawn_retrieval(shared: &Arc<Shared>) -> Result<JoinHandle<()>, ServiceError> {
    serve_queryable(shared, "query", shared.keys.bank_query(), |s, q| {
        serve_retrieval(s, q)
    })
}

/// Shape similarity of two objects' bounding boxes: the product over sorted extents of
/// min / max (1 for equal boxes, towards 0 for very different ones).
fn bbox_similarity(a: &ObjectProperties, b: &ObjectProperties) -> f64 {
    let sorted = |o: &ObjectProperties| {
        let mut s = o.bbox_size_m;
        s.sort_by(f64::total_cmp);
        s
    };
    let (sa, sb) = (sorted(a), sorted(b));
    sa.iter()
        .zip(&sb)
        .map(|(x, y)| {
            let (lo, hi) = if x < y { (*x, *y) } else { (*y, *x) };
            if hi <= 0.0 { 1.0 } else { lo / hi }
        })
        .product()
}

/// The paper's retrieval over the published skills: step I, text similarity, keeps N_t;
/// the best N_Φ of those by text stand in for step II (the semantic filter is the reasoner's,
/// on the edge); step III orders them by object-shape similarity to the given master / slave.
fn serve_retrieval(shared: &Shared, query: &Query) {
    let request: RetrievalRequest = match decode(&payload(query)) {
        Ok(r) => r,
        Err(e) => return refuse(shared, query, &e.to_string()),
    };
    let text = if request.subtask_text.trim().is_empty() {
        request.task_text.clone()
    } else {
        format!("{} {}", request.subtask_text, request.task_text)
    };
    let found = shared.bank().retrieve(
        &text,
        request.top_text as usize,
        Some(SkillStatus::Published),
    );
    let found = match found {
        Ok(f) => f,
        Err(e) => return refuse(shared, query, &e.to_string()),
    };
    let mut ranked: Vec<RankedSkill> = found
        .into_iter()
        .filter(|(s, _)| request.phase.is_none_or(|p| p == s.content.phase))
        .take(request.top_semantic as usize)
        .map(|(s, text_score)| {
            let scores: Vec<f64> = [
                request
                    .master
                    .as_ref()
                    .map(|m| bbox_similarity(m, &s.content.master)),
                request
                    .slave
                    .as_ref()
                    .map(|m| bbox_similarity(m, &s.content.slave)),
            ]
            .into_iter()
            .flatten()
            .collect();
            let shape_score = if scores.is_empty() {
                0.0
            } else {
                scores.iter().sum::<f64>() / scores.len() as f64
            };
            RankedSkill {
                skill_id: s.skill_id,
                version: s.version,
                content_hash: s.content_hash,
                text_score,
                shape_score,
            }
        })
        .collect();
    if request.master.is_some() || request.slave.is_some() {
        // Stable: equal shapes keep their text order.
        ranked.sort_by(|a, b| b.shape_score.total_cmp(&a.shape_score));
    }
    let key = shared.keys.bank_query();
    reply(
        query,
        &key,
        &RetrievalResponse {
            schema_version: SCHEMA_VERSION,
            request_id: request.request_id,
            ranked,
        },
    );
}

pub(crate) fn spawn_events_since(shared: &Arc<Shared>) -> Result<JoinHandle<()>, ServiceError> {
    serve_queryable(
        shared,
        "events-since",
        shared.keys.bank_events_since_all(),
        |s, q| serve_events_since(s, q),
    )
}

/// Up to [`MAX_EVENTS_PER_QUERY`] events after the key's `seq`, one reply each, oldest first.
fn serve_events_since(shared: &Shared, query: &Query) {
    let key = query.key_expr().as_str().to_owned();
    let Some(after_seq) = shared.keys.parse_bank_events_since(&key) else {
        return refuse(shared, query, &format!("{key}: expected .../since/<seq>"));
    };
    match shared.bank().events_since(after_seq, MAX_EVENTS_PER_QUERY) {
        Ok(events) => {
            for e in &events {
                reply(query, &key, e);
            }
        }
        Err(e) => refuse(shared, query, &e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    fn object(size: [f64; 3]) -> ObjectProperties {
        ObjectProperties {
            name: "o".into(),
            category: "o".into(),
            bbox_size_m: size,
            object_from_bbox: Isometry3::identity(),
            mesh: None,
            perceived_symmetry: None,
        }
    }

    #[test]
    fn bbox_similarity_is_one_for_equal_boxes_and_ignores_axis_order() {
        let a = object([0.1, 0.2, 0.3]);
        assert!((bbox_similarity(&a, &object([0.3, 0.1, 0.2])) - 1.0).abs() < 1e-12);
        // Sorted extents (0.1, 0.15, 0.2) against (0.1, 0.2, 0.3): 1 · 0.75 · 2/3 = 0.5.
        let s = bbox_similarity(&a, &object([0.1, 0.2, 0.15]));
        assert!((s - 0.5).abs() < 1e-9, "{s}");
    }
}
