//! Stamps the build with its git commit (`ELHPLAN_GIT_COMMIT`), so every
//! result names the code that produced it. Works in a clean clone, a
//! worktree and CI; outside git (a source tarball) it is `unknown`, or
//! whatever `ELHPLAN_GIT_COMMIT` says at build time.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (!s.is_empty()).then_some(s)
}

fn main() {
    println!("cargo:rerun-if-env-changed=ELHPLAN_GIT_COMMIT");
    let commit = std::env::var("ELHPLAN_GIT_COMMIT")
        .ok()
        .filter(|s| !s.trim().is_empty())
        .or_else(|| {
            let head = git(&["rev-parse", "HEAD"])?;
            // Uncommitted changes to tracked files make it `<commit>-dirty`.
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some();
            Some(if dirty { format!("{head}-dirty") } else { head })
        })
        .unwrap_or_else(|| "unknown".into());
    // A new commit or checkout moves HEAD (and its log); rebuild then.
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        for f in ["HEAD", "logs/HEAD", "index"] {
            println!("cargo:rerun-if-changed={dir}/{f}");
        }
    }
    println!("cargo:rustc-env=ELHPLAN_GIT_COMMIT={commit}");
}
