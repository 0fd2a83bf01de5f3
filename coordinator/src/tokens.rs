//! Token counting for the heuristic's estimated usage and for prompt-size
//! checks: tiktoken's `o200k_base`, loaded once per process.

use std::sync::OnceLock;
use tiktoken_rs::CoreBPE;

static BPE: OnceLock<Option<CoreBPE>> = OnceLock::new();

fn bpe() -> Option<&'static CoreBPE> {
    BPE.get_or_init(|| tiktoken_rs::o200k_base().ok()).as_ref()
}

/// Tokens of `text` under `o200k_base` (falls back to ~4 bytes per token if
/// the BPE tables cannot be loaded, so accounting never fails).
pub fn count(text: &str) -> u64 {
    match bpe() {
        Some(b) => b.encode_ordinary(text).len() as u64,
        None => (text.len() as u64).div_ceil(4),
    }
}

/// Like [`count`], memoised: for the static part of prompts, which is
/// byte-identical across calls of a stage and would otherwise be re-encoded
/// on every call.
pub fn count_static(text: &str) -> u64 {
    use std::collections::HashMap;
    use std::hash::{Hash, Hasher};
    static CACHE: OnceLock<std::sync::Mutex<HashMap<(u64, usize), u64>>> = OnceLock::new();
    let mut h = std::collections::hash_map::DefaultHasher::new();
    text.hash(&mut h);
    let key = (h.finish(), text.len());
    let cache = CACHE.get_or_init(Default::default);
    if let Some(n) = cache.lock().ok().and_then(|c| c.get(&key).copied()) {
        return n;
    }
    let n = count(text);
    if let Ok(mut c) = cache.lock()
        && c.len() < 64
    {
        c.insert(key, n);
    }
    n
}

#[cfg(test)]
mod tests {
    #[test]
    fn static_counts_match_plain_counts() {
        let t = "You are the planner of a robot team. ".repeat(20);
        assert_eq!(super::count_static(&t), super::count(&t));
        assert_eq!(super::count_static(&t), super::count(&t));
    }

    #[test]
    fn counts_are_plausible() {
        assert_eq!(super::count(""), 0);
        let n = super::count("[gograb] <apple> (23)");
        assert!((3..=20).contains(&n), "{n}");
        assert!(super::count(&"hello world ".repeat(100)) >= 150);
    }
}
