//! Fleet membership from the edges' liveliness tokens `<p>/fleet/<robot>`, and the service's
//! status on `<p>/cloud/<name>/status` (JSON: members, report totals, last event, refusals).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;

use fmimic_shared::validate;
use zenoh::Wait;
use zenoh::query::Query;
use zenoh::sample::SampleKind;

use super::bank_queryables::refuse;
use super::error::zenoh_err;
use super::{POLL, ServiceError, Shared, now_unix_ms, spawn_loop};

pub(crate) fn spawn(shared: &Arc<Shared>) -> Result<JoinHandle<()>, ServiceError> {
    let key = shared.keys.fleet_all();
    let subscriber = shared
        .session
        .liveliness()
        .declare_subscriber(key.clone())
        .history(true)
        .wait()
        .map_err(zenoh_err(format!("subscribing to liveliness {key}")))?;
    let prefix = format!("{}/fleet/", shared.keys.prefix());
    spawn_loop(shared, "fleet", move |shared| {
        match subscriber.recv_timeout(POLL) {
            Ok(Some(sample)) => {
                let key = sample.key_expr().as_str();
                let robot = key.strip_prefix(&prefix).unwrap_or("");
                if validate::name("robot", robot).is_err() {
                    shared.refuse(key, "not a fleet member token");
                    return true;
                }
                let mut members = shared.members.lock().unwrap_or_else(|p| p.into_inner());
                match sample.kind() {
                    SampleKind::Put => {
                        log::info!("fleet: {robot} joined");
                        members.insert(robot.to_owned(), now_unix_ms());
                    }
                    SampleKind::Delete => {
                        log::info!("fleet: {robot} left");
                        members.remove(robot);
                    }
                }
                true
            }
            Ok(None) => true,
            Err(_) => false,
        }
    })
}

pub(crate) fn spawn_status(shared: &Arc<Shared>) -> Result<JoinHandle<()>, ServiceError> {
    let key = shared.keys.cloud_status(&shared.options.name)?;
    super::bank_queryables::serve_queryable(shared, "status", key, |s, q| serve_status(s, q))
}

fn serve_status(shared: &Shared, query: &Query) {
    let members: Vec<String> = shared
        .members
        .lock()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default();
    let (totals, last_seq, stats) = {
        let bank = shared.bank();
        (
            bank.report_totals(),
            bank.last_event_seq(),
            bank.skill_fleet_stats(),
        )
    };
    let (totals, last_seq, stats) = match (totals, last_seq, stats) {
        (Ok(t), Ok(s), Ok(st)) => (t, s, st),
        (Err(e), _, _) | (_, Err(e), _) | (_, _, Err(e)) => {
            return refuse(shared, query, &e.to_string());
        }
    };
    let status = serde_json::json!({
        "name": shared.options.name,
        "members": members,
        "reports": totals,
        "skill_stats": stats,
        "last_event_seq": last_seq,
        "refused_messages": shared.refused.load(Ordering::Relaxed),
    });
    let key = query.key_expr().as_str().to_owned();
    if let Err(e) = query.reply(key, status.to_string()).wait() {
        log::warn!("status reply: {e}");
    }
}
