//! `fmimic fleet bench retrieval|fanout`: the fleet's speed figures (docs/BENCHMARKS.md).
//!
//! - retrieval: N published synthetic skills; the same queries through the cloud service over
//!   loopback TCP (`<p>/bank/query`, a second Zenoh session) and through `Bank::retrieve` in
//!   process, in one run; p50 / p99 of each and their ratio.
//! - fanout: E edge agents (each its own Zenoh session, connected to the cloud's listener);
//!   skills published one at a time in the bank file; the time from the publishing commit to
//!   each edge's cache holding the event (record fetched, hash checked, committed); p50 / p99.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use clap::Subcommand;
use fmimic_cloud::bank::{Bank, synthetic};
use fmimic_cloud::service::{CloudOptions, CloudService, publish_without_validation};
use fmimic_edge::agent::{EdgeAgent, EdgeOptions, OpenLoopRunner};
use fmimic_edge::robot::{ZenohRobot, ZenohRobotTimeouts};
use fmimic_shared::model::SkillStatus;
use fmimic_shared::protocol::{Keys, RetrievalRequest, RetrievalResponse, decode, encode};
use zenoh::Wait;

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Retrieval over loopback against in-process `Bank::retrieve`.
    Retrieval {
        #[arg(long, default_value_t = 1000)]
        skills: u64,
        #[arg(long, default_value_t = 300)]
        queries: usize,
    },
    /// Bank-event fan-out to edge agents.
    Fanout {
        #[arg(long, default_value_t = 16)]
        edges: usize,
        #[arg(long, default_value_t = 40)]
        events: u64,
    },
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn summary(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (percentile(&v, 0.5), percentile(&v, 0.99))
}

fn free_endpoint() -> Result<String> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

fn session(listen: &[String], connect: &[String]) -> Result<zenoh::Session> {
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: String| {
        c.insert_json5(k, &v)
            .map_err(|e| anyhow::anyhow!("zenoh config {k}: {e}"))
    };
    set(&mut c, "mode", "\"peer\"".into())?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "listen/endpoints", serde_json::to_string(listen)?)?;
    set(&mut c, "connect/endpoints", serde_json::to_string(connect)?)?;
    zenoh::open(c)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening a zenoh session: {e}"))
}

fn fill_bank(path: &Path, count: u64) -> Result<()> {
    let mut bank = Bank::open(path)?;
    for i in 0..count {
        let s = synthetic::generate(42, i);
        let stored = bank.insert_skill(&s.skill_id, s.content, &s.meshes, crate::now_unix_ms())?;
        publish_without_validation(
            &mut bank,
            &stored.skill_id,
            stored.version,
            crate::now_unix_ms(),
        )?;
    }
    Ok(())
}

pub fn bench(command: BenchCommand) -> Result<()> {
    let dir = std::env::temp_dir().join(format!("fmimic-fleet-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let result = match command {
        BenchCommand::Retrieval { skills, queries } => retrieval(&dir, skills, queries),
        BenchCommand::Fanout { edges, events } => fanout(&dir, edges, events),
    };
    std::fs::remove_dir_all(&dir).ok();
    result
}

fn retrieval(dir: &Path, count: u64, queries: usize) -> Result<()> {
    let bank_path = dir.join("bank.sqlite");
    fill_bank(&bank_path, count)?;
    let texts: Vec<String> = (0..queries as u64)
        .map(|i| synthetic::generate(99, i).content.subtask_text)
        .collect();
    let top = 10usize;

    let endpoint = free_endpoint()?;
    let cloud_session = session(std::slice::from_ref(&endpoint), &[])?;
    let _cloud = CloudService::start(
        cloud_session,
        Bank::open(&bank_path)?,
        CloudOptions::default(),
    )?;
    let client = session(&[], std::slice::from_ref(&endpoint))?;
    let key = Keys::default().bank_query();
    let ask = |i: usize, text: &str| -> Result<RetrievalResponse> {
        let request = RetrievalRequest {
            schema_version: 1,
            request_id: i as u64,
            task_text: String::new(),
            subtask_text: text.to_owned(),
            phase: None,
            master: None,
            slave: None,
            top_text: top as u32,
            top_semantic: top as u32,
        };
        let replies = client
            .get(&key)
            .payload(encode(&request)?)
            .timeout(Duration::from_secs(10))
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let reply = replies
            .recv()
            .map_err(|e| anyhow::anyhow!("no reply: {e}"))?;
        let sample = reply
            .result()
            .map_err(|e| anyhow::anyhow!("refused: {:?}", e.payload().to_bytes()))?;
        Ok(decode(&sample.payload().to_bytes())?)
    };
    // Routes come up after the sessions open: wait for the first answer.
    let deadline = Instant::now() + Duration::from_secs(20);
    while ask(0, &texts[0]).is_err() {
        if Instant::now() > deadline {
            bail!("the cloud service did not answer");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let local = Bank::open(&bank_path)?;
    let mut remote_s = Vec::new();
    let mut local_s = Vec::new();
    for (i, text) in texts.iter().enumerate() {
        let t = Instant::now();
        let r = ask(i, text)?;
        remote_s.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let l = local.retrieve(text, top, Some(SkillStatus::Published))?;
        local_s.push(t.elapsed().as_secs_f64());
        let same = r
            .ranked
            .iter()
            .map(|s| &s.skill_id)
            .eq(l.iter().map(|(s, _)| &s.skill_id));
        if !same {
            bail!("query {i}: the service ranked differently from the bank");
        }
    }
    let (rp50, rp99) = summary(remote_s);
    let (lp50, lp99) = summary(local_s);
    println!("retrieval, {count} published skills, {queries} queries, top {top} (BM25):");
    println!(
        "  over loopback (bank/query): p50 {:.2} ms  p99 {:.2} ms",
        rp50 * 1e3,
        rp99 * 1e3
    );
    println!(
        "  in process (Bank::retrieve): p50 {:.2} ms  p99 {:.2} ms",
        lp50 * 1e3,
        lp99 * 1e3
    );
    println!(
        "  ratio loopback / in process: p50 {:.2}  p99 {:.2}",
        rp50 / lp50,
        rp99 / lp99
    );
    Ok(())
}

fn fanout(dir: &Path, edges: usize, events: u64) -> Result<()> {
    let bank_path = dir.join("bank.sqlite");
    let mut writer = Bank::open(&bank_path)?;
    let mut versions = Vec::new();
    for i in 0..events {
        let s = synthetic::generate(43, i);
        let stored =
            writer.insert_skill(&s.skill_id, s.content, &s.meshes, crate::now_unix_ms())?;
        versions.push((stored.skill_id, stored.version));
    }
    let endpoint = free_endpoint()?;
    let cloud_session = session(std::slice::from_ref(&endpoint), &[])?;
    let _cloud = CloudService::start(
        cloud_session,
        Bank::open(&bank_path)?,
        CloudOptions::default(),
    )?;
    let keys = Keys::default();
    let mut agents = Vec::new();
    for e in 0..edges {
        let robot = format!("bench{e}");
        let s = session(&[], std::slice::from_ref(&endpoint))?;
        // The robot is never driven here; its bridge need not exist.
        let zrobot = ZenohRobot::new(s.clone(), &keys, &robot, ZenohRobotTimeouts::default())?;
        let mut options = EdgeOptions::new(&robot);
        // Only live events are measured: no periodic catch-up during the run.
        options.resync_period = Duration::from_secs(3600);
        agents.push(EdgeAgent::start(
            s,
            Box::new(zrobot),
            &dir.join(format!("{robot}.sqlite")),
            Arc::new(OpenLoopRunner::default()),
            options,
        )?);
    }
    std::thread::sleep(Duration::from_secs(2));
    let mut per_edge = Vec::new();
    let mut per_event = Vec::new();
    for (skill_id, version) in &versions {
        let t0 = Instant::now();
        publish_without_validation(&mut writer, skill_id, *version, crate::now_unix_ms())?;
        let seq = writer.last_event_seq()?;
        let mut seen = vec![None; edges];
        let deadline = Instant::now() + Duration::from_secs(10);
        while seen.iter().any(Option::is_none) {
            for (i, a) in agents.iter().enumerate() {
                if seen[i].is_none() && a.with_cache(|c| c.last_seq().unwrap_or(0)) >= seq {
                    seen[i] = Some(t0.elapsed().as_secs_f64());
                }
            }
            if Instant::now() > deadline {
                bail!("event {seq} did not reach every edge within 10 s");
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        let seen: Vec<f64> = seen.into_iter().flatten().collect();
        per_event.push(seen.iter().copied().fold(0.0, f64::max));
        per_edge.extend(seen);
        std::thread::sleep(Duration::from_millis(20));
    }
    let (p50, p99) = summary(per_edge);
    let (a50, a99) = summary(per_event);
    println!("bank-event fan-out, {edges} edges, {events} publications:");
    println!(
        "  commit → one edge's cache: p50 {:.1} ms  p99 {:.1} ms",
        p50 * 1e3,
        p99 * 1e3
    );
    println!(
        "  commit → every edge's cache: p50 {:.1} ms  p99 {:.1} ms",
        a50 * 1e3,
        a99 * 1e3
    );
    drop(agents);
    Ok(())
}
