//! Offline semantic filtering: candidates ranked by how many of the subtask's content words
//! their subtask text and semantic constraint share (ties keep the text-retrieval order), the
//! first N_Φ kept; candidates sharing no word are dropped unless nothing shares one.

use std::collections::BTreeSet;

use fmimic_shared::reasoner::{SemanticFilter, SemanticFilterRequest};

const STOP_WORDS: [&str; 12] = [
    "the", "a", "an", "of", "to", "on", "in", "into", "with", "and", "from", "by",
];

fn content_words(text: &str) -> BTreeSet<String> {
    text.to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty() && !STOP_WORDS.contains(w))
        .map(str::to_owned)
        .collect()
}

pub(super) fn filter(request: &SemanticFilterRequest) -> SemanticFilter {
    let query = content_words(&request.subtask_text);
    let mut scored: Vec<(usize, usize)> = request
        .candidates
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let mut text = format!("{} {}", c.subtask_text, c.semantic.text);
            for g in &c.semantic.groups {
                text.push(' ');
                text.push_str(g);
            }
            (i, content_words(&text).intersection(&query).count())
        })
        .collect();
    if scored.iter().any(|(_, s)| *s > 0) {
        scored.retain(|(_, s)| *s > 0);
    }
    scored.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    SemanticFilter {
        keep: scored
            .into_iter()
            .take(request.keep.max(1))
            .map(|(i, _)| i)
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmimic_shared::model::SemanticConstraint;
    use fmimic_shared::reasoner::SkillCandidate;

    fn candidate(text: &str, semantic: &str) -> SkillCandidate {
        SkillCandidate {
            skill_id: text.replace(' ', "-"),
            version: 1,
            subtask_text: text.into(),
            semantic: SemanticConstraint {
                text: semantic.into(),
                groups: vec![],
            },
        }
    }

    #[test]
    fn the_candidates_sharing_the_most_words_are_kept() {
        let request = SemanticFilterRequest {
            subtask_text: "grasp the mug by its handle".into(),
            candidates: vec![
                candidate("open the drawer", "pull along the rail"),
                candidate("grasp the cup", "grasp the wall"),
                candidate("grasp the mug", "grasp the handle"),
            ],
            keep: 2,
        };
        let answer = filter(&request);
        assert_eq!(answer.keep, [2, 1]);
        assert!(answer.check(&request).is_ok());
    }
}
