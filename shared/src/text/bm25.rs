//! Okapi BM25 over a small corpus: the fallback text similarity when no embedding model is
//! available. score(D, Q) = Σ_q idf(q) · f(q,D)(k1+1) / (f(q,D) + k1(1 − b + b|D|/avgdl)),
//! idf(q) = ln(1 + (N − n(q) + 0.5) / (n(q) + 0.5)) (always positive).

use std::collections::HashMap;

/// A BM25 index of documents, built once and queried many times.
#[derive(Debug, Clone)]
pub struct Bm25 {
    k1: f64,
    b: f64,
    /// Term frequencies of each document.
    docs: Vec<HashMap<String, u32>>,
    doc_len: Vec<usize>,
    avg_len: f64,
    /// Number of documents holding each term.
    doc_freq: HashMap<String, u32>,
}

impl Bm25 {
    /// The usual parameters: k1 = 1.2, b = 0.75.
    pub fn new<S: AsRef<str>>(docs: &[S]) -> Self {
        Self::with_params(docs, 1.2, 0.75)
    }

    pub fn with_params<S: AsRef<str>>(docs: &[S], k1: f64, b: f64) -> Self {
        let mut doc_freq: HashMap<String, u32> = HashMap::new();
        let mut tf = Vec::with_capacity(docs.len());
        let mut doc_len = Vec::with_capacity(docs.len());
        for d in docs {
            let words = terms(d.as_ref());
            doc_len.push(words.len());
            let mut counts: HashMap<String, u32> = HashMap::new();
            for w in words {
                *counts.entry(w).or_default() += 1;
            }
            for w in counts.keys() {
                *doc_freq.entry(w.clone()).or_default() += 1;
            }
            tf.push(counts);
        }
        let total: usize = doc_len.iter().sum();
        let avg_len = if docs.is_empty() {
            0.0
        } else {
            total as f64 / docs.len() as f64
        };
        Self {
            k1,
            b,
            docs: tf,
            doc_len,
            avg_len,
            doc_freq,
        }
    }

    pub fn len(&self) -> usize {
        self.docs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.docs.is_empty()
    }

    /// The BM25 score of every document for `query`, in document order.
    pub fn scores(&self, query: &str) -> Vec<f64> {
        let n = self.docs.len() as f64;
        let mut query_terms = terms(query);
        query_terms.sort();
        query_terms.dedup();
        let idf: Vec<(String, f64)> = query_terms
            .into_iter()
            .filter_map(|q| {
                let df = f64::from(*self.doc_freq.get(&q)?);
                Some((q, (1.0 + (n - df + 0.5) / (df + 0.5)).ln()))
            })
            .collect();
        self.docs
            .iter()
            .zip(&self.doc_len)
            .map(|(tf, &len)| {
                let norm = if self.avg_len > 0.0 {
                    self.k1 * (1.0 - self.b + self.b * len as f64 / self.avg_len)
                } else {
                    self.k1
                };
                idf.iter()
                    .filter_map(|(q, w)| {
                        let f = f64::from(*tf.get(q)?);
                        Some(w * f * (self.k1 + 1.0) / (f + norm))
                    })
                    .sum()
            })
            .collect()
    }
}

/// Lower-case alphanumeric words with English plurals folded (Porter step 1a: "cups" → "cup",
/// "berries" → "berry", "glasses" → "glass").
pub fn terms(text: &str) -> Vec<String> {
    text.split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(|w| stem_plural(&w.to_lowercase()))
        .collect()
}

fn stem_plural(w: &str) -> String {
    if let Some(s) = w.strip_suffix("sses") {
        format!("{s}ss")
    } else if let Some(s) = w.strip_suffix("ies").filter(|s| s.len() >= 2) {
        format!("{s}y")
    } else if w.len() > 3 && w.ends_with('s') && !w.ends_with("ss") && !w.ends_with("us") {
        w[..w.len() - 1].to_owned()
    } else {
        w.to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terms_fold_case_punctuation_and_plurals() {
        assert_eq!(
            terms("Pick up the Cups, then the glasses & berries!"),
            ["pick", "up", "the", "cup", "then", "the", "glass", "berry"]
        );
    }

    #[test]
    fn hand_computed_scores() {
        // N = 2, "cup" in one document: idf = ln(1 + 1.5/1.5) = ln 2. Both documents have
        // length 3 = avgdl, so the norm is k1 and the cup document scores
        // ln2 · 1 · (k1+1) / (1 + k1) = ln 2.
        let bm = Bm25::new(&["pick up cup", "open the drawer"]);
        let s = bm.scores("cup");
        assert!((s[0] - 2f64.ln()).abs() < 1e-12, "{s:?}");
        assert_eq!(s[1], 0.0);
        assert_eq!(bm.scores("unknown words"), [0.0, 0.0]);
    }

    #[test]
    fn ranks_the_matching_document_first() {
        let docs = [
            "pick up the cup",
            "open the drawer",
            "press the button",
            "put the banana on the plate",
            "insert the star peg into the hole",
        ];
        let bm = Bm25::new(&docs);
        for (query, want) in [
            ("pick the cup up", 0),
            ("pull the drawer open", 1),
            ("push button", 2),
            ("place banana onto plate", 3),
            ("peg insertion: star shaped peg", 4),
        ] {
            let s = bm.scores(query);
            let best = (0..s.len()).max_by(|&a, &b| s[a].total_cmp(&s[b])).unwrap();
            assert_eq!(best, want, "{query:?}: {s:?}");
        }
    }

    #[test]
    fn empty_corpus_scores_nothing() {
        let bm = Bm25::new::<&str>(&[]);
        assert!(bm.is_empty());
        assert!(bm.scores("cup").is_empty());
    }
}
