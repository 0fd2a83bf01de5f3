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

#[cfg(test)]
mod tests {
    #[test]
    fn counts_are_plausible() {
        assert_eq!(super::count(""), 0);
        let n = super::count("[gograb] <apple> (23)");
        assert!((3..=20).contains(&n), "{n}");
        assert!(super::count(&"hello world ".repeat(100)) >= 150);
    }
}
