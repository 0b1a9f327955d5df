//! Retrieval speed with N synthetic skills (docs/BENCHMARKS.md "Bank — text retrieval").
//!
//!     cargo run --release -p fmimic-cloud --features minilm --example bank_retrieval -- 1000
//!
//! Fills an in-memory bank with N synthetic skills (embedded at insert when MiniLM is found),
//! then times `Bank::retrieve` (top 10, any status) over a fixed set of queries, with BM25 and
//! with MiniLM, beside the references measured in the same run: BM25 ranking of the same texts
//! already in memory (what the database read adds), and MiniLM embedding of the query alone
//! (what the bank adds to the model).

use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use fmimic_cloud::bank::{Bank, SkillFilter, synthetic};
use fmimic_shared::text::{Bm25, TextEmbedder};

const QUERIES: &[&str] = &[
    "pick up the red cup",
    "open the microwave",
    "pour water from the mug into the bowl",
    "insert the star peg into the hole",
    "sweep the table with the brush",
    "press the green button",
];

fn median_ms(mut f: impl FnMut() -> Result<()>, repeats: usize) -> Result<f64> {
    f()?; // warm-up
    let mut times = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let t0 = Instant::now();
        f()?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}

#[cfg(feature = "minilm")]
fn load_model() -> Result<Option<Arc<dyn TextEmbedder>>> {
    Ok(match fmimic_shared::text::minilm_dir_from_env() {
        Some(dir) => Some(Arc::new(fmimic_shared::text::MiniLm::load(&dir)?)),
        None => None,
    })
}

#[cfg(not(feature = "minilm"))]
fn load_model() -> Result<Option<Arc<dyn TextEmbedder>>> {
    Ok(None)
}

fn main() -> Result<()> {
    let n: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(1000);
    let repeats = 20;
    let mut bank = Bank::open_in_memory()?;
    let model = load_model()?;
    if let Some(m) = &model {
        bank = bank.with_embedder(m.clone());
    }
    let t0 = Instant::now();
    for i in 0..n {
        let s = synthetic::generate(0, i);
        bank.insert_skill(&s.skill_id, s.content, &s.meshes, i)?;
    }
    let insert_s = t0.elapsed().as_secs_f64();
    println!(
        "{n} skills inserted in {insert_s:.2} s ({:.2} ms each, with {})",
        insert_s * 1e3 / n as f64,
        bank.retrieval_model()
    );
    let skills = bank.skills(&SkillFilter::default())?;
    let subtasks: Vec<&str> = skills
        .iter()
        .map(|s| s.content.subtask_text.as_str())
        .collect();
    let tasks: Vec<&str> = skills
        .iter()
        .map(|s| s.content.task_text.as_str())
        .collect();

    let per_query = |ms: f64| ms / QUERIES.len() as f64;
    let bm25_memory = median_ms(
        || {
            let a = Bm25::new(&subtasks);
            let b = Bm25::new(&tasks);
            for q in QUERIES {
                std::hint::black_box((a.scores(q), b.scores(q)));
            }
            Ok(())
        },
        repeats,
    )?;
    let bm25_bank = {
        // The same bank without its model ranks by BM25.
        let mut b = Bank::open_in_memory()?;
        for i in 0..n {
            let s = synthetic::generate(0, i);
            b.insert_skill(&s.skill_id, s.content, &s.meshes, i)?;
        }
        b
    };
    let bm25 = median_ms(
        || {
            for q in QUERIES {
                std::hint::black_box(bm25_bank.retrieve(q, 10, None)?);
            }
            Ok(())
        },
        repeats,
    )?;
    println!(
        "bm25:   retrieve {:.2} ms/query; in-memory BM25 of the same texts {:.2} ms/query; ratio {:.1}×",
        per_query(bm25),
        per_query(bm25_memory),
        bm25 / bm25_memory
    );
    if let Some(m) = &model {
        let embed = median_ms(
            || {
                for q in QUERIES {
                    std::hint::black_box(m.embed(&[q])?);
                }
                Ok(())
            },
            repeats,
        )?;
        let minilm = median_ms(
            || {
                for q in QUERIES {
                    std::hint::black_box(bank.retrieve(q, 10, None)?);
                }
                Ok(())
            },
            repeats,
        )?;
        println!(
            "minilm: retrieve {:.2} ms/query; query embedding alone {:.2} ms/query; ratio {:.2}×",
            per_query(minilm),
            per_query(embed),
            minilm / embed
        );
        for q in QUERIES.iter().take(3) {
            let top = bank.retrieve(q, 1, None)?;
            if let Some((s, score)) = top.first() {
                println!("  {q:?} → {:?} ({score:.3})", s.content.subtask_text);
            }
        }
    } else {
        println!("minilm: not measured (no model found or built without --features minilm)");
    }
    Ok(())
}
