//! Parsers and the session never panic on input: arbitrary text and
//! mutations of valid files come back as a value or an error.

mod support;

use lfd_feedback::{AnnotationFile, FeedbackSession, OperatorSet, default_operator_set};
use lfd_task::{Positioning, Task};
use proptest::prelude::*;

const REVIEW: &str = include_str!("data/annotations/positioning-review.toml");
const TABLE_5_3: &str = include_str!("../operators/positioning-table-5-3.toml");

/// `text` with bytes `at..at+len` replaced by `insert` (on char boundaries).
fn mutate(text: &str, at: usize, len: usize, insert: &str) -> String {
    let mut start = at.min(text.len());
    while !text.is_char_boundary(start) {
        start -= 1;
    }
    let mut end = (start + len).min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}{insert}{}", &text[..start], &text[end..])
}

fn fragment() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<String>(),
        Just("[[item]]\n".to_owned()),
        Just("steps = [0, 99999999999]\n".to_owned()),
        Just("time_s = [1e308, 1e309]\n".to_owned()),
        Just("operator = \"turn_tightness\"\n".to_owned()),
        Just("children = [{ operator = \"reset_goal\" }]\n".to_owned()),
        Just("percent = [100, 0]\n".to_owned()),
        Just("\"".to_owned()),
        Just("]".to_owned()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_text_never_panics(text in any::<String>()) {
        let _ = AnnotationFile::parse("a.toml", &text);
        let _ = OperatorSet::parse("o.toml", &text, &Positioning::new().action_spec());
    }

    #[test]
    fn mutated_files_never_panic(at in 0usize..2000, len in 0usize..40, insert in fragment()) {
        let task = Positioning::new();
        let ops_text = mutate(TABLE_5_3, at, len, &insert);
        let _ = OperatorSet::parse("o.toml", &ops_text, &task.action_spec());
        let text = mutate(REVIEW, at % REVIEW.len(), len, &insert);
        if let Ok(file) = AnnotationFile::parse("a.toml", &text) {
            let run = support::trace(&task, 100, support::goal());
            let ops = default_operator_set(&task).expect("shipped");
            let mut session = FeedbackSession::new(Box::new(task), ops).expect("spec");
            let _ = session.apply(&file, &run);
        }
    }
}
