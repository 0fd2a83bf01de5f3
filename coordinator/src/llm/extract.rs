//! Finding the JSON object in what a model wrote: the whole text, a fenced
//! code block, or the first balanced `{...}` inside prose. Trailing commas
//! (Template 4 of the paper itself has one) are tolerated.

use serde_json::Value;
use thiserror::Error;

/// Why no JSON object could be taken from an answer.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum ExtractError {
    /// The answer is empty.
    #[error("the answer is empty")]
    Empty,
    /// No `{` in the answer at all.
    #[error("the answer contains no JSON object")]
    NoObject,
    /// Something object-like was found but does not parse.
    #[error("the JSON object does not parse: {0}")]
    Invalid(String),
}

/// The first JSON object in `text`.
pub fn extract_json(text: &str) -> Result<Value, ExtractError> {
    let t = text.trim();
    if t.is_empty() {
        return Err(ExtractError::Empty);
    }
    if let Some(v) = parse_object(t) {
        return Ok(v);
    }
    for block in fenced_blocks(t) {
        if let Some(v) = parse_object(block.trim()) {
            return Ok(v);
        }
    }
    let mut first_err = None;
    let mut from = 0;
    while let Some(off) = t[from..].find('{') {
        let start = from + off;
        match balanced_end(&t[start..]) {
            Some(len) => {
                let cand = &t[start..start + len];
                if let Some(v) = parse_object(cand) {
                    return Ok(v);
                }
                if first_err.is_none() {
                    first_err = Some(parse_error(cand));
                }
            }
            None => {
                if first_err.is_none() {
                    first_err = Some(parse_error(&t[start..]));
                }
            }
        }
        from = start + 1;
    }
    Err(first_err.map_or(ExtractError::NoObject, ExtractError::Invalid))
}

/// Parses `s` as an object, retrying once without trailing commas.
fn parse_object(s: &str) -> Option<Value> {
    if !s.starts_with('{') {
        return None;
    }
    match serde_json::from_str::<Value>(s) {
        Ok(v) if v.is_object() => Some(v),
        Ok(_) => None,
        Err(_) => {
            let fixed = strip_trailing_commas(s);
            match serde_json::from_str::<Value>(&fixed) {
                Ok(v) if v.is_object() => Some(v),
                _ => None,
            }
        }
    }
}

fn parse_error(s: &str) -> String {
    match serde_json::from_str::<Value>(&strip_trailing_commas(s)) {
        Ok(_) => "not an object".into(),
        Err(e) => e.to_string(),
    }
}

/// Contents of ```` ``` ```` fenced blocks, language tag removed.
fn fenced_blocks(t: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = t;
    while let Some(open) = rest.find("```") {
        let after = &rest[open + 3..];
        // Skip the info string (`json`, `JSON`...) up to the end of its line.
        let body_start = after.find('\n').map_or(0, |i| i + 1);
        let info = &after[..body_start];
        let body_start = if info.trim().chars().all(|c| c.is_ascii_alphanumeric()) {
            body_start
        } else {
            0
        };
        let body = &after[body_start..];
        match body.find("```") {
            Some(close) => {
                out.push(&body[..close]);
                rest = &body[close + 3..];
            }
            None => {
                out.push(body);
                break;
            }
        }
    }
    out
}

/// Length of the balanced `{...}` at the start of `s`, string-aware.
fn balanced_end(s: &str) -> Option<usize> {
    let mut depth = 0usize;
    let mut in_str = false;
    let mut escaped = false;
    for (i, c) in s.char_indices() {
        if in_str {
            match c {
                _ if escaped => escaped = false,
                '\\' => escaped = true,
                '"' => in_str = false,
                _ => {}
            }
            continue;
        }
        match c {
            '"' => in_str = true,
            '{' | '[' => depth += 1,
            '}' | ']' => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(i + c.len_utf8());
                }
            }
            _ => {}
        }
    }
    None
}

/// Removes commas directly before `}` or `]` outside strings.
fn strip_trailing_commas(s: &str) -> String {
    let chars: Vec<char> = s.chars().collect();
    let mut out = String::with_capacity(s.len());
    let mut in_str = false;
    let mut escaped = false;
    for (i, &c) in chars.iter().enumerate() {
        if in_str {
            match c {
                _ if escaped => escaped = false,
                '\\' => escaped = true,
                '"' => in_str = false,
                _ => {}
            }
            out.push(c);
            continue;
        }
        if c == '"' {
            in_str = true;
        }
        if c == ',' {
            let next = chars[i + 1..].iter().find(|c| !c.is_whitespace());
            if matches!(next, Some('}') | Some(']')) {
                continue;
            }
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_fenced_prose_and_trailing_commas() {
        assert_eq!(extract_json(r#"{"a":1}"#), Ok(serde_json::json!({"a":1})));
        let fenced = "Here you go:\n```json\n{\"a\": [1, 2,],}\n```\nDone.";
        assert_eq!(extract_json(fenced), Ok(serde_json::json!({"a":[1,2]})));
        let prose = "I think {not json} but then {\"b\": \"x}{\"} ok";
        assert_eq!(extract_json(prose), Ok(serde_json::json!({"b":"x}{"})));
        assert_eq!(extract_json("  "), Err(ExtractError::Empty));
        assert_eq!(extract_json("no braces"), Err(ExtractError::NoObject));
        assert!(matches!(
            extract_json("{\"a\": [1, 2"),
            Err(ExtractError::Invalid(_))
        ));
    }
}
