//! Positions in campaign text for diagnostics: the dotted field at a source
//! position (`stages[2].design.levels[1]`), and a short snippet of a line
//! that may be arbitrarily long.
//!
//! The YAML deserializer reports a wrong type with its line and column only;
//! [`field_at`] walks the event stream again (only when there is an error)
//! and names the node there.

use serde_saphyr::granit_parser::{Event, Parser};

/// One step of a dotted path.
#[derive(Clone)]
enum Seg {
    Key(String),
    Index(usize),
}

fn render(path: &[Seg]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            Seg::Key(k) if s.is_empty() => s.push_str(k),
            Seg::Key(k) => {
                s.push('.');
                s.push_str(k);
            }
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// An open collection and where its next child goes.
enum Frame {
    /// A mapping: `Some(key)` while its value is expected.
    Map {
        key: Option<String>,
        /// Depth of a complex (collection) key being skipped.
        in_key: bool,
    },
    Seq(usize),
}

/// The dotted field of the innermost node that contains the character
/// offset `at` (keys count as their field), or `None` when the text does
/// not parse that far or the position is outside every node.
pub fn field_at(text: &str, at: usize) -> Option<String> {
    // (start, end, path) of every node seen, in characters.
    let mut nodes: Vec<(usize, usize, String)> = Vec::new();
    let mut stack: Vec<(Frame, Vec<Seg>, usize)> = Vec::new();
    let root: Vec<Seg> = Vec::new();
    for ev in Parser::new_from_str(text) {
        let Ok((ev, span)) = ev else { break };
        let (start, end) = (span.start.index(), span.end.index());
        // The path of a node starting here, and whether it is a map key.
        let (path, is_key) = match stack.last() {
            None => (root.clone(), false),
            Some((Frame::Map { key: None, .. }, p, _)) => (p.clone(), true),
            Some((Frame::Map { key: Some(k), .. }, p, _)) => {
                let mut p = p.clone();
                p.push(Seg::Key(k.clone()));
                (p, false)
            }
            Some((Frame::Seq(i), p, _)) => {
                let mut p = p.clone();
                p.push(Seg::Index(*i));
                (p, false)
            }
        };
        let finished = match ev {
            Event::Scalar { value, .. } => {
                if is_key {
                    let mut p = path;
                    p.push(Seg::Key(value.to_string()));
                    nodes.push((start, end, render(&p)));
                    if let Some((Frame::Map { key, .. }, _, _)) = stack.last_mut() {
                        *key = Some(value.to_string());
                    }
                    continue;
                }
                nodes.push((start, end, render(&path)));
                true
            }
            Event::Alias { .. } => {
                nodes.push((start, end, render(&path)));
                true
            }
            Event::SequenceStart { .. } => {
                stack.push((Frame::Seq(0), path, start));
                if is_key {
                    mark_complex_key(&mut stack);
                }
                false
            }
            Event::MappingStart { .. } => {
                stack.push((
                    Frame::Map {
                        key: None,
                        in_key: false,
                    },
                    path,
                    start,
                ));
                if is_key {
                    mark_complex_key(&mut stack);
                }
                false
            }
            Event::SequenceEnd { .. } | Event::MappingEnd { .. } => {
                let Some((_, p, s)) = stack.pop() else { break };
                nodes.push((s, end, render(&p)));
                true
            }
            _ => false,
        };
        if finished {
            advance(&mut stack);
        }
    }
    nodes
        .into_iter()
        .filter(|(s, e, _)| *s <= at && at <= *e)
        .max_by_key(|(s, _, p)| (*s, p.len()))
        .map(|(_, _, p)| p)
}

/// A collection used as a mapping key: remember it in the map below it, so
/// that when it ends the map expects the value (keyed `?`).
fn mark_complex_key(stack: &mut [(Frame, Vec<Seg>, usize)]) {
    let n = stack.len();
    if n >= 2
        && let (Frame::Map { in_key, .. }, _, _) = &mut stack[n - 2]
    {
        *in_key = true;
    }
}

/// After a child node completed: a sequence moves to its next index, a map
/// from value back to key (or from a complex key to its value).
fn advance(stack: &mut [(Frame, Vec<Seg>, usize)]) {
    match stack.last_mut() {
        Some((Frame::Seq(i), _, _)) => *i += 1,
        Some((Frame::Map { key, in_key }, _, _)) => {
            if *in_key {
                *in_key = false;
                *key = Some("?".into());
            } else {
                *key = None;
            }
        }
        None => {}
    }
}

/// Longest line a diagnostic shows whole; longer ones are cut around the
/// column (the graphical renderer cannot draw columns past 65 535, and a
/// 70 kB line helps no reader either).
pub const SNIPPET_MAX_CHARS: usize = 200;

/// Whether any line within `context` lines of `line` (1-based) is too long
/// to show whole.
pub fn has_long_line(text: &str, line: u64, context: u64) -> bool {
    let lo = line.saturating_sub(context).max(1);
    text.lines()
        .enumerate()
        .map(|(i, l)| (i as u64 + 1, l))
        .filter(|(n, _)| *n >= lo && *n <= line + context)
        .any(|(_, l)| l.chars().count() > SNIPPET_MAX_CHARS)
}

/// `line | text` with a caret under `column` (1-based), the line cut to a
/// window around the column.
pub fn snippet(text: &str, line: u64, column: u64) -> String {
    let Some(src) = text.lines().nth(line.saturating_sub(1) as usize) else {
        return String::new();
    };
    let chars: Vec<char> = src.chars().collect();
    let col = (column.max(1) - 1) as usize;
    let half = SNIPPET_MAX_CHARS / 2;
    let lo = col.saturating_sub(half).min(chars.len());
    let hi = (col + half).min(chars.len());
    let mut shown: String = chars[lo..hi].iter().collect();
    let mut caret = col - lo;
    if lo > 0 {
        shown.insert(0, '…');
        caret += 1;
    }
    if hi < chars.len() {
        shown.push('…');
    }
    let number = line.to_string();
    format!(
        " {number} | {shown}\n {} | {}^ (line {line}, column {column}; the line is cut)",
        " ".repeat(number.len()),
        " ".repeat(caret)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(text: &str, needle: &str) -> usize {
        text[..text.find(needle).unwrap()].chars().count()
    }

    #[test]
    fn names_keys_indices_and_nested_values() {
        let t = "a: 1\nstages:\n  - name: x\n  - name: y\n    design: {levels: [1, abc, 3]}\n";
        assert_eq!(
            field_at(t, at(t, "abc")).as_deref(),
            Some("stages[1].design.levels[1]")
        );
        assert_eq!(
            field_at(t, at(t, "name: y")).as_deref(),
            Some("stages[1].name")
        );
        assert_eq!(field_at(t, at(t, "1\n")).as_deref(), Some("a"));
        let j = r#"{"p": {"e": {"note": "n", "lit": "high"}}}"#;
        assert_eq!(field_at(j, at(j, "high")).as_deref(), Some("p.e.lit"));
    }

    #[test]
    fn survives_bad_yaml_and_complex_keys() {
        // The scanner may stop before the last scalar of unclosed input.
        assert!(field_at("a: [1, 2", 7).is_none_or(|f| f.starts_with('a')));
        let t = "? [a, b]\n: v\nc: d\n";
        assert_eq!(field_at(t, at(t, "d")).as_deref(), Some("c"));
        assert_eq!(field_at("", 0), None);
    }

    #[test]
    fn a_long_line_is_cut_around_the_column() {
        let line = format!("{}X{}", "a".repeat(70_000), "b".repeat(500));
        let s = snippet(&line, 1, 70_001);
        assert!(s.len() < 2 * SNIPPET_MAX_CHARS + 200, "{}", s.len());
        let (l1, l2) = s.split_once('\n').unwrap();
        // The caret sits under the X.
        let x = l1.chars().position(|c| c == 'X').unwrap();
        assert_eq!(l2.chars().position(|c| c == '^'), Some(x));
        assert!(has_long_line(&line, 1, 2));
        assert!(!has_long_line("a\nb\n", 1, 2));
    }
}
