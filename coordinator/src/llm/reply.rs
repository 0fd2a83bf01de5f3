//! Reading a server's failed reply: how long it asks us to wait, whether it
//! refuses the token-cap field or the schema we sent, and a bounded, one-line
//! account of the error for the log and the caller.

use super::config::MaxTokensField;
use std::time::Duration;

/// A `Retry-After` value: delay seconds, or an HTTP date (RFC 9110; a
/// date in the past means at once). `None` for anything else.
pub(super) fn retry_after(v: &str, now: std::time::SystemTime) -> Option<Duration> {
    let v = v.trim();
    if let Ok(s) = v.parse::<f64>() {
        return (s.is_finite() && s >= 0.0).then(|| Duration::from_secs_f64(s.min(86_400.0)));
    }
    let at = httpdate::parse_http_date(v).ok()?;
    Some(at.duration_since(now).unwrap_or(Duration::ZERO))
}

/// A 400 that asks for the token-cap field we did not send (OpenAI:
/// "Unsupported parameter: 'max_tokens' ... Use 'max_completion_tokens'
/// instead"), or refuses the one we sent.
pub(super) fn names_the_other_token_field(body: &str, sent: MaxTokensField) -> bool {
    let b = body.to_ascii_lowercase();
    let refused = [
        "unsupported",
        "not supported",
        "unknown",
        "unrecognized",
        "extra",
    ]
    .iter()
    .any(|w| b.contains(w));
    match sent {
        MaxTokensField::MaxTokens => b.contains("max_completion_tokens"),
        MaxTokensField::MaxCompletionTokens => b.contains("max_completion_tokens") && refused,
    }
}

/// How much of an error response is read: enough for any server's
/// explanation (and the schema / token-field checks that read it), never a
/// whole error page.
pub(super) const ERROR_BODY_BYTES: usize = 16 * 1024;

/// The first `limit` bytes of the body (the rest is dropped unread).
pub(super) async fn read_prefix(
    mut resp: reqwest::Response,
    limit: usize,
) -> Result<String, reqwest::Error> {
    let mut body = Vec::new();
    while body.len() < limit {
        let Some(chunk) = resp.chunk().await? else {
            break;
        };
        let take = chunk.len().min(limit - body.len());
        body.extend_from_slice(&chunk[..take]);
    }
    Ok(String::from_utf8_lossy(&body).into_owned())
}

/// A refusal that may be about the schema sent (too large, a keyword the
/// server's grammar compiler lacks: `prefixItems`, `$ref`, long enums).
pub(super) fn refuses_schema(status: u16, body: &str) -> bool {
    let b = body.to_ascii_lowercase();
    status == 413 || mentions_response_format(body) || b.contains("schema") || b.contains("grammar")
}

/// Whether an error names the structured-output request itself.
pub(super) fn mentions_response_format(body: &str) -> bool {
    let b = body.to_ascii_lowercase();
    b.contains("response_format") || b.contains("json_schema") || b.contains("response format")
}

/// The first 300 characters, for an error message.
pub(super) fn snippet(s: &str) -> String {
    let mut out: String = s.chars().take(300).collect();
    if out.len() < s.len() {
        out.push('…');
    }
    out
}

/// An error and its sources, one line.
pub(super) fn error_chain(e: &dyn std::error::Error) -> String {
    let mut msg = e.to_string();
    let mut src = e.source();
    while let Some(s) = src {
        msg.push_str(": ");
        msg.push_str(&s.to_string());
        src = s.source();
    }
    msg
}

#[cfg(test)]
mod retry_after_tests {
    use super::*;

    #[test]
    fn retry_after_takes_seconds_or_an_http_date() {
        let now = httpdate::parse_http_date("Sun, 06 Nov 1994 08:49:37 GMT").unwrap();
        assert_eq!(retry_after("2", now), Some(Duration::from_secs(2)));
        assert_eq!(retry_after(" 0.5 ", now), Some(Duration::from_millis(500)));
        assert_eq!(
            retry_after("Sun, 06 Nov 1994 08:49:40 GMT", now),
            Some(Duration::from_secs(3))
        );
        // obsolete formats RFC 9110 still asks recipients to accept
        assert_eq!(
            retry_after("Sunday, 06-Nov-94 08:49:47 GMT", now),
            Some(Duration::from_secs(10))
        );
        assert_eq!(
            retry_after("Sun, 06 Nov 1994 08:49:00 GMT", now),
            Some(Duration::ZERO),
            "a date in the past: at once"
        );
        for bad in ["soon", "-1", "NaN", "", "Sun, 99 Nov 1994 08:49:40 GMT"] {
            assert_eq!(retry_after(bad, now), None, "{bad}");
        }
    }

    #[test]
    fn a_400_naming_the_other_token_field_is_recognised() {
        let openai = "Unsupported parameter: 'max_tokens' is not supported with this model. Use 'max_completion_tokens' instead.";
        assert!(names_the_other_token_field(
            openai,
            MaxTokensField::MaxTokens
        ));
        let old = "Unrecognized request argument supplied: max_completion_tokens";
        assert!(names_the_other_token_field(
            old,
            MaxTokensField::MaxCompletionTokens
        ));
        assert!(!names_the_other_token_field(
            "model not found",
            MaxTokensField::MaxTokens
        ));
    }
}
