//! Grounding speed and accuracy of one demo.
fn main() {}
