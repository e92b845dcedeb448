//! What the unit tests share (built with them only).

/// Assert that `text` holds every one of `parts`, naming the first it lacks.
#[track_caller]
pub fn assert_holds(text: &str, parts: &[&str]) {
    for part in parts {
        assert!(text.contains(part), "expected {part:?} in:\n{text}");
    }
}
