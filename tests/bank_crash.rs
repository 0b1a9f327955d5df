//! The bank survives `kill -9` during inserts: nothing committed is lost, nothing is
//! half-written. A child `fmimic bank synth` inserts skills in a loop and prints a line after
//! each commit; it is killed with SIGKILL at random moments, several times over the same file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use fmimic_cloud::bank::{BANK_FILE, Bank, SkillFilter, synthetic};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One committed insert as the child reported it.
#[derive(Debug)]
struct Committed {
    skill_id: String,
    version: u32,
    hash: String,
}

fn parse(line: &str) -> Option<Committed> {
    let rest = line.strip_prefix("committed ")?;
    let (name, hash) = rest.split_once(' ')?;
    let (skill_id, version) = name.split_once('@')?;
    Some(Committed {
        skill_id: skill_id.to_owned(),
        version: version.parse().ok()?,
        hash: hash.to_owned(),
    })
}

#[test]
fn bank_survives_kill_9_during_inserts() {
    let dir = std::env::temp_dir().join(format!("fmimic-bank-crash-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(20_261_213);
    let mut all_committed = Vec::new();
    const ROUNDS: u64 = 8;
    for round in 0..ROUNDS {
        let mut child = Command::new(env!("CARGO_BIN_EXE_fmimic"))
            .arg("--data")
            .arg(&dir)
            // Odd rounds without the text model: shorter inserts, so the kill lands inside the
            // SQLite transaction more often; even rounds embed with MiniLM when available.
            .args([
                "bank",
                "--text",
                if round % 2 == 0 { "auto" } else { "bm25" },
            ])
            .args(["synth", "--count", "1000000", "--seed"])
            .arg(round.to_string())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        // Kill after the first commit (past start-up), at a random moment of the insert loop.
        let first = rx.recv_timeout(Duration::from_secs(120));
        assert!(first.is_ok(), "round {round}: no insert within 120 s");
        std::thread::sleep(Duration::from_millis(rng.random_range(0..400)));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        reader.join().unwrap();
        let lines: Vec<String> = first.into_iter().chain(rx.try_iter()).collect();
        let committed: Vec<Committed> = lines.iter().filter_map(|l| parse(l)).collect();
        assert!(!committed.is_empty());

        let bank = Bank::open(&dir.join(BANK_FILE)).unwrap();
        let report = bank.check().unwrap();
        assert!(report.is_ok(), "round {round} after kill: {report:?}");
        for c in &committed {
            let index: u64 = c.skill_id.rsplit('-').next().unwrap().parse().unwrap();
            let expected = synthetic::generate(round, index);
            let stored = bank.skill(&c.skill_id, Some(c.version)).unwrap();
            assert_eq!(stored.content_hash.as_str(), c.hash, "{c:?}");
            assert_eq!(stored.content, expected.content, "{c:?}");
            for m in &expected.meshes {
                assert_eq!(&bank.mesh(&m.content_hash()).unwrap(), m);
            }
        }
        // At most the one insert that committed before its line was printed is unreported.
        let series = format!("synth-{round}-");
        let stored = bank
            .skills(&SkillFilter::default())
            .unwrap()
            .into_iter()
            .filter(|s| s.skill_id.starts_with(&series))
            .count();
        assert!(
            (committed.len()..=committed.len() + 1).contains(&stored),
            "round {round}: {stored} stored, {} reported",
            committed.len()
        );
        eprintln!(
            "round {round}: killed after {} reported commits; {stored} stored",
            committed.len()
        );
        all_committed.extend(committed);
    }
    // Every earlier round's commits are still there at the end.
    let bank = Bank::open(&dir.join(BANK_FILE)).unwrap();
    for c in &all_committed {
        assert_eq!(
            bank.skill(&c.skill_id, Some(c.version))
                .unwrap()
                .content_hash
                .as_str(),
            c.hash
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
