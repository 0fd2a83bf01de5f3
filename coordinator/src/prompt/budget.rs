//! Fitting a constrained schema to the completion-token cap: the largest
//! answer the schema allows must fit in `max_tokens`, or a model that
//! repeats itself (small local ones do: "goal 1, goal 2, ...", the same
//! grab ten times) is cut off mid-JSON and the answer is lost. Chains are
//! shortened first to at most half the budget, then the free-text fields
//! share what is left. The estimates are deliberately pessimistic: an
//! action text with its quotes, comma and the line break and indent a
//! schema grammar lets a model put before it costs at most
//! [`ACTION_TOKENS`], free text at least [`CHARS_PER_TOKEN`] characters a
//! token (repetitive text tokenizes worse than prose), and every property
//! [`FIELD_TOKENS`] of syntax.
//!
//! Checked with SmolLM2-135M's tokenizer (llama.cpp `/tokenize`): an
//! action line costs 14-16 tokens, 18 with 20 tabs before it; the goal
//! list small models repeat ("goal 1: 3 x bread on bed, goal 2: ...")
//! 2.5 characters a token, prose 4.9; a key with its indent 6-8. Its
//! answers under the round-10 estimates (14 an action, 3 characters a
//! token) ran to 330-374 tokens against a 326-token fill of a 384 cap,
//! and one was cut off twice.

use serde_json::Value;

/// Tokens one action text costs in the answer, worst case.
pub const ACTION_TOKENS: u64 = 18;
/// Characters per token in free text, worst case.
pub const CHARS_PER_TOKEN: u64 = 2;
/// Tokens of keys, quotes and braces per property.
pub const FIELD_TOKENS: u64 = 10;
/// Share of the cap the schema may fill (the rest is margin).
const FILL: f64 = 0.85;
/// A text field is never capped below this many characters.
const MIN_TEXT_CHARS: u64 = 24;

/// What a schema holds that costs tokens: its free-text fields and its
/// chains (each an `anyOf` of fixed-length tuples, longest first known).
#[derive(Debug, Default, PartialEq)]
struct Parts {
    texts: u64,
    chains: u64,
    longest: u64,
    /// The longest text cap.
    text_chars: u64,
}

impl Parts {
    fn of(schema: &Value) -> Parts {
        let mut p = Parts::default();
        count(schema, &mut p);
        p
    }

    /// The largest answer's tokens, by the estimates above.
    fn worst_case(&self) -> u64 {
        FIELD_TOKENS * (self.texts + self.chains + 2)
            + self.chains * self.longest * ACTION_TOKENS
            + self.texts * self.text_chars.div_ceil(CHARS_PER_TOKEN)
    }
}

fn tuple_len(t: &Value) -> Option<u64> {
    t.get("prefixItems")?.as_array().map(|a| a.len() as u64)
}

/// A capped free-text field (what `constrain` bounded).
fn is_text(o: &serde_json::Map<String, Value>) -> bool {
    o.get("type").and_then(Value::as_str) == Some("string") && o.contains_key("maxLength")
}

/// A chain: alternatives that are all fixed-length tuples.
fn is_chain(alts: &[Value]) -> bool {
    !alts.is_empty() && alts.iter().all(|t| tuple_len(t).is_some())
}

fn count(v: &Value, p: &mut Parts) {
    match v {
        Value::Object(o) => {
            if is_text(o) {
                p.texts += 1;
                p.text_chars = p.text_chars.max(o["maxLength"].as_u64().unwrap_or(0));
            }
            if let Some(alts) = o.get("anyOf").and_then(Value::as_array)
                && is_chain(alts)
            {
                p.chains += 1;
                p.longest = p
                    .longest
                    .max(alts.iter().filter_map(tuple_len).max().unwrap_or(0));
                return;
            }
            o.values().for_each(|x| count(x, p));
        }
        Value::Array(a) => a.iter().for_each(|x| count(x, p)),
        _ => {}
    }
}

fn apply(v: &mut Value, chain_len: u64, text_chars: u64) {
    match v {
        Value::Object(o) => {
            if is_text(o)
                && let Some(m) = o.get_mut("maxLength")
            {
                let now = m.as_u64().unwrap_or(text_chars);
                *m = Value::from(now.min(text_chars));
            }
            if let Some(Value::Array(alts)) = o.get_mut("anyOf")
                && is_chain(alts)
            {
                alts.retain(|t| tuple_len(t).is_some_and(|n| n <= chain_len));
                return;
            }
            o.values_mut().for_each(|x| apply(x, chain_len, text_chars));
        }
        Value::Array(a) => a.iter_mut().for_each(|x| apply(x, chain_len, text_chars)),
        _ => {}
    }
}

/// The tokens the largest answer `schema` allows may cost, by the
/// estimates above.
pub fn worst_case_tokens(schema: &Value) -> u64 {
    Parts::of(schema).worst_case()
}

/// Shortens `schema`'s chains and free text so its largest answer fits in
/// `max_tokens` (chains keep at least one action, texts
/// [`MIN_TEXT_CHARS`]; a budget too small for even that is left to the
/// server's cap). A schema that already fits is returned unchanged.
pub fn fit_to_budget(mut schema: Value, max_tokens: u32) -> Value {
    let p = Parts::of(&schema);
    let budget = (f64::from(max_tokens) * FILL) as u64;
    if (p.chains == 0 && p.texts == 0) || p.worst_case() <= budget {
        return schema;
    }
    let free = budget.saturating_sub(FIELD_TOKENS * (p.texts + p.chains + 2));
    let chain_len = if p.chains == 0 {
        0
    } else {
        (free / 2 / (p.chains * ACTION_TOKENS)).clamp(1, p.longest.max(1))
    };
    let left = free.saturating_sub(p.chains * chain_len * ACTION_TOKENS);
    let text_chars = left.checked_div(p.texts).map_or(MIN_TEXT_CHARS, |t| {
        (t * CHARS_PER_TOKEN).max(MIN_TEXT_CHARS)
    });
    apply(&mut schema, chain_len, text_chars);
    schema
}
