//! Run reports from the edges on `<p>/fleet/<robot>/reports/<run>`: a put is stored; a query
//! with the report as payload is stored and acknowledged with a `ReportAck` (the edge deletes
//! its outbox row only then). The bank keeps one row per run id, so a report sent twice (a
//! crash between the put and the outbox delete) counts once.

use std::sync::Arc;
use std::thread::JoinHandle;

use fmimic_shared::model::RunReport;
use fmimic_shared::protocol::{ReportAck, decode};
use fmimic_shared::validate::SCHEMA_VERSION;
use zenoh::Wait;
use zenoh::query::Query;

use super::bank_queryables::{refuse, reply, serve_queryable};
use super::error::zenoh_err;
use super::{POLL, ServiceError, Shared, now_unix_ms, spawn_loop};
use crate::bank::ReportStored;

/// Checks and stores the report sent on `key`.
fn store(shared: &Shared, key: &str, bytes: &[u8]) -> Result<ReportAck, String> {
    let (robot, run_id) = shared
        .keys
        .parse_fleet_report(key)
        .ok_or_else(|| format!("{key} is not a report key"))?;
    let report: RunReport = decode(bytes).map_err(|e| e.to_string())?;
    if report.robot != robot || report.run_id != run_id {
        return Err(format!(
            "report of {}/{} sent on the key of {robot}/{run_id}",
            report.robot, report.run_id
        ));
    }
    let stored = shared
        .bank()
        .insert_report(&report, now_unix_ms())
        .map_err(|e| e.to_string())?;
    let duplicate = stored == ReportStored::Duplicate;
    log::info!(
        "report {run_id} from {robot}: {:?}{}",
        report.outcome,
        if duplicate { " (duplicate)" } else { "" }
    );
    Ok(ReportAck {
        schema_version: SCHEMA_VERSION,
        run_id,
        duplicate,
    })
}

fn serve_report_query(shared: &Shared, query: &Query) {
    let key = query.key_expr().as_str().to_owned();
    let bytes = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    match store(shared, &key, &bytes) {
        Ok(ack) => reply(query, &key, &ack),
        Err(reason) => refuse(shared, query, &reason),
    }
}

pub(crate) fn spawn(shared: &Arc<Shared>) -> Result<Vec<JoinHandle<()>>, ServiceError> {
    let key = shared.keys.fleet_reports_all();
    let subscriber = shared
        .session
        .declare_subscriber(key.clone())
        .wait()
        .map_err(zenoh_err(format!("declaring the subscriber {key}")))?;
    let puts = spawn_loop(shared, "reports", move |shared| {
        match subscriber.recv_timeout(POLL) {
            Ok(Some(sample)) => {
                let key = sample.key_expr().as_str().to_owned();
                if let Err(reason) = store(shared, &key, &sample.payload().to_bytes()) {
                    shared.refuse(&key, &reason);
                }
                true
            }
            Ok(None) => true,
            Err(_) => false,
        }
    })?;
    let queries = serve_queryable(shared, "report-acks", key, |s, q| serve_report_query(s, q))?;
    Ok(vec![puts, queries])
}
