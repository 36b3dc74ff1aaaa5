//! Class names: from the model's metadata (ultralytics writes `names` as a Python dict repr,
//! `{0: 'person', 1: 'bicycle'}`) or from a labels file (a JSON list, a JSON object of index to
//! name, or one name per line).

use crate::error::{PerceptionError, Result};
use std::path::Path;

/// Parses ultralytics' `names` metadata: a Python dict of int to quoted string (either quote,
/// backslash escapes). Returns names in index order; `None` when it is not such a dict or the
/// indices are not exactly `0..n`.
pub fn parse_names_metadata(text: &str) -> Option<Vec<String>> {
    let body = text.trim().strip_prefix('{')?.strip_suffix('}')?;
    let mut chars = body.chars().peekable();
    let mut pairs: Vec<(usize, String)> = Vec::new();
    loop {
        while chars.peek().is_some_and(|c| c.is_whitespace() || *c == ',') {
            chars.next();
        }
        if chars.peek().is_none() {
            break;
        }
        let mut index = String::new();
        while let Some(c) = chars.peek().copied().filter(char::is_ascii_digit) {
            index.push(c);
            chars.next();
        }
        let index: usize = index.parse().ok()?;
        while chars.peek().is_some_and(|c| c.is_whitespace()) {
            chars.next();
        }
        if chars.next()? != ':' {
            return None;
        }
        while chars.peek().is_some_and(|c| c.is_whitespace()) {
            chars.next();
        }
        let quote = chars.next().filter(|q| *q == '\'' || *q == '"')?;
        let mut name = String::new();
        loop {
            match chars.next()? {
                '\\' => name.push(chars.next()?),
                c if c == quote => break,
                c => name.push(c),
            }
        }
        pairs.push((index, name));
    }
    pairs.sort_by_key(|p| p.0);
    pairs
        .iter()
        .enumerate()
        .all(|(i, p)| p.0 == i)
        .then(|| pairs.into_iter().map(|p| p.1).collect())
        .filter(|names: &Vec<String>| !names.is_empty())
}

/// Reads a labels file: a JSON list of names, a JSON object `{"0": "person", ...}`, a Python
/// dict as ultralytics writes it, or one name per line.
pub fn read_labels_file(path: &Path) -> Result<Vec<String>> {
    let bad = |reason: String| PerceptionError::Labels {
        path: path.to_owned(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let trimmed = text.trim();
    let names: Vec<String> = if trimmed.starts_with('[') {
        serde_json::from_str(trimmed).map_err(|e| bad(format!("not a JSON list of names: {e}")))?
    } else if trimmed.starts_with('{') {
        match serde_json::from_str::<std::collections::BTreeMap<String, String>>(trimmed) {
            Ok(map) => {
                let mut pairs: Vec<(usize, String)> = map
                    .into_iter()
                    .map(|(k, v)| k.parse().map(|k| (k, v)))
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| bad("object keys must be class indices".into()))?;
                pairs.sort_by_key(|p| p.0);
                if pairs.iter().enumerate().any(|(i, p)| p.0 != i) {
                    return Err(bad("class indices must be 0..n without gaps".into()));
                }
                pairs.into_iter().map(|p| p.1).collect()
            }
            Err(_) => parse_names_metadata(trimmed)
                .ok_or_else(|| bad("neither a JSON object nor a Python dict of names".into()))?,
        }
    } else {
        trimmed.lines().map(|l| l.trim().to_owned()).collect()
    };
    if names.is_empty() || names.iter().any(String::is_empty) {
        return Err(bad("empty class name or no classes".into()));
    }
    Ok(names)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ultralytics_names_metadata_parses() {
        let names = parse_names_metadata("{0: 'person', 1: \"children's toy\", 2: 'a\\'b'}");
        assert_eq!(
            names,
            Some(vec!["person".into(), "children's toy".into(), "a'b".into()])
        );
        assert_eq!(
            parse_names_metadata("{1: 'x'}"),
            None,
            "indices must start at 0"
        );
        assert_eq!(parse_names_metadata("['x']"), None);
        assert_eq!(parse_names_metadata("{0: 'x"), None);
    }

    proptest::proptest! {
        #[test]
        fn names_metadata_never_panics(text in ".{0,64}") {
            let _ = parse_names_metadata(&text);
        }

        #[test]
        fn names_round_trip(names in proptest::collection::vec("[a-z '\"]{1,12}", 1..6)) {
            let body: Vec<String> = names
                .iter()
                .enumerate()
                .map(|(i, n)| format!("{i}: '{}'", n.replace('\\', "\\\\").replace('\'', "\\'")))
                .collect();
            let text = format!("{{{}}}", body.join(", "));
            proptest::prop_assert_eq!(parse_names_metadata(&text), Some(names));
        }
    }
}
