//! Output files that are never half-written: results, metrics and summaries
//! go to a temporary file beside the target, are flushed to disk, and only
//! then renamed over it, so a full disk or a crash leaves the old file (or
//! none), never a 0-byte or truncated one. Every error names the path.
//! Results are the operator's alone: every file made here is 0600 (a
//! result can quote prompts, reasons and paths), whatever the umask.

use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;

/// Creates (truncates, or with `append` appends to) `path` for writing,
/// owner-only (0600), for the files that grow as a run goes (logs,
/// results.jsonl, exchanges.jsonl).
pub fn create_private(path: &Path, append: bool) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::PermissionsExt;
    let f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(!append)
        .append(append)
        .mode(0o600)
        .open(path)?;
    // An existing file keeps its old mode under `mode()`; tighten it.
    f.set_permissions(std::fs::Permissions::from_mode(0o600))?;
    Ok(f)
}

/// Writes `bytes` to `path` atomically (temp file in the same folder, fsync,
/// rename). The error says which path failed and why.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let named = |what: &str, p: &Path, e: std::io::Error| {
        std::io::Error::new(e.kind(), format!("{what} {}: {e}", p.display()))
    };
    let written = (|| {
        let mut f = create_private(&tmp, false)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(named("writing", &tmp, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        named("renaming into", path, e)
    })
}

/// Removes ANSI escape sequences (colours, cursor moves) from `text`, so
/// log excerpts and error messages written into files are plain text.
pub fn strip_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        if c != '\u{1b}' {
            out.push(c);
            continue;
        }
        match chars.peek() {
            // CSI: ESC [ parameters... final byte in @..~
            Some('[') => {
                chars.next();
                for c in chars.by_ref() {
                    if ('@'..='~').contains(&c) {
                        break;
                    }
                }
            }
            // any other two-character escape
            Some(_) => {
                chars.next();
            }
            None => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = std::env::temp_dir().join(format!("elh-outfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "results are the owner's alone");
        }
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1, "{left:?}");
        let e = write_atomic(&dir.join("no/such/m.json"), b"x").unwrap_err();
        assert!(e.to_string().contains("no/such"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn ansi_is_stripped() {
        let s = "\u{1b}[2m2026\u{1b}[0m \u{1b}[31mERROR\u{1b}[0m sim: bad";
        assert_eq!(strip_ansi(s), "2026 ERROR sim: bad");
        assert_eq!(strip_ansi("plain"), "plain");
    }
}
