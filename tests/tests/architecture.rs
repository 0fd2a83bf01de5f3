//! The Architecture Invariants of ARCHITECTURE.md that a machine can check:
//! the dependency rule between crates (from `cargo metadata`), what the
//! deployable crates may not link, and the size of source files.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn metadata() -> serde_json::Value {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Normal (non-dev) dependencies of every workspace package, by name.
fn dependencies() -> BTreeMap<String, BTreeSet<String>> {
    let meta = metadata();
    let mut map = BTreeMap::new();
    for p in meta["packages"].as_array().unwrap() {
        let deps = p["dependencies"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| d["kind"].is_null())
            .map(|d| d["name"].as_str().unwrap().to_string())
            .collect();
        map.insert(p["name"].as_str().unwrap().to_string(), deps);
    }
    map
}

/// The README's first command, `cargo run --release -- run` from the root,
/// must start `elhplan`: cargo refuses to guess when the default members
/// hold several binaries and no single package's `default-run` decides
/// (it once did, while every test passed).
#[test]
fn cargo_run_from_the_root_starts_elhplan() {
    let meta = metadata();
    let defaults: BTreeSet<&str> = meta["workspace_default_members"]
        .as_array()
        .expect("cargo metadata lists the default members")
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    let selected: Vec<&serde_json::Value> = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["id"].as_str().is_some_and(|id| defaults.contains(id)))
        .collect();
    let bins: Vec<&str> = selected
        .iter()
        .flat_map(|p| p["targets"].as_array().unwrap().iter())
        .filter(|t| t["kind"].as_array().unwrap().iter().any(|k| k == "bin"))
        .filter_map(|t| t["name"].as_str())
        .collect();
    let picked = match selected.as_slice() {
        [one] if one["default_run"].is_string() => one["default_run"].as_str(),
        _ if bins.len() == 1 => Some(bins[0]),
        _ => None,
    };
    assert_eq!(
        picked,
        Some("elhplan"),
        "`cargo run` from the root would not start elhplan: default members {defaults:?}, binaries {bins:?}"
    );
}

const WORKSPACE: &[&str] = &[
    "shared-types",
    "floorplan",
    "sim",
    "agent-runtime",
    "coordinator",
    "harness",
    "elhplan-tests",
    "elhplan-bridge",
    "elhplan-fake-firmware",
    "elhplan-zenoh",
    "elhplan-site",
    "elhplan-ros2",
];

#[test]
fn the_dependency_rule_holds() {
    let deps = dependencies();
    let local = |name: &str| -> BTreeSet<String> {
        deps.get(name)
            .map(|d| {
                d.iter()
                    .filter(|x| WORKSPACE.contains(&x.as_str()))
                    .cloned()
                    .collect()
            })
            .unwrap_or_default()
    };
    assert!(
        local("shared-types").is_empty(),
        "shared-types depends on no workspace crate: {:?}",
        local("shared-types")
    );
    for name in ["coordinator", "agent-runtime"] {
        let d = local(name);
        assert!(
            !d.contains("sim") && !d.contains("harness"),
            "{name} must not depend on sim or harness (the HAL swap): {d:?}"
        );
    }
    for name in ["floorplan", "sim"] {
        let d = local(name);
        assert!(
            d.iter()
                .all(|x| x == "shared-types" || x == "floorplan" || x == "elhplan-site"),
            "{name} builds only on shared-types (and floorplan, and elhplan-site for sites): {d:?}"
        );
    }
    // A bridge replaces the simulator, a relay joins two hosts' buses: each
    // may know the wire, nothing else.
    for name in ["elhplan-bridge", "elhplan-fake-firmware", "elhplan-zenoh"] {
        let d = local(name);
        assert!(
            d.iter().all(|x| x == "shared-types"),
            "{name} builds only on shared-types: {d:?}"
        );
    }
    // A site is read without DDS or a simulator; the ROS 2 provider is a
    // HAL provider like the bridge, plus the site it serves.
    let d = local("elhplan-site");
    assert!(d.iter().all(|x| x == "shared-types"), "elhplan-site: {d:?}");
    let d = local("elhplan-ros2");
    assert!(
        d.iter().all(|x| x == "shared-types" || x == "elhplan-site"),
        "elhplan-ros2 builds only on shared-types and elhplan-site: {d:?}"
    );
}

/// `elhplan site check` and every other harness command run with no DDS
/// linked: ROS 2 lives in elhplan-ros2 alone.
#[test]
fn the_harness_links_no_dds() {
    let deps = dependencies();
    let mut todo = vec!["harness".to_string()];
    let mut seen = BTreeSet::new();
    while let Some(name) = todo.pop() {
        if !seen.insert(name.clone()) {
            continue;
        }
        for d in deps.get(&name).into_iter().flatten() {
            assert!(
                !["ros2-client", "rustdds", "elhplan-ros2"].contains(&d.as_str()),
                "{name} (under the harness) links {d}"
            );
            if WORKSPACE.contains(&d.as_str()) || d.starts_with("elhplan") {
                todo.push(d.clone());
            }
        }
    }
}

#[test]
fn the_deployable_crates_link_no_harness_code() {
    let deps = dependencies();
    for name in ["coordinator", "agent-runtime", "shared-types"] {
        let d = &deps[name];
        for banned in ["plotters", "indicatif"] {
            assert!(!d.contains(banned), "{name} links {banned}");
        }
    }
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// A source file whose code (its unit tests aside) is over this many lines
/// mixes jobs, unless its header says why it is one (a line starting
/// `//! One job:`).
const MAX_LINES: usize = 600;

#[test]
fn no_source_file_outgrows_one_job() {
    let mut files = Vec::new();
    for krate in WORKSPACE {
        let dir = if *krate == "elhplan-tests" {
            root().join("tests/src")
        } else {
            root().join(krate).join("src")
        };
        rust_files(&dir, &mut files);
    }
    let mut too_long = Vec::new();
    for f in files {
        let name = f.file_name().unwrap().to_string_lossy().to_string();
        if name == "tests.rs" || name.ends_with("_tests.rs") {
            continue;
        }
        let text = std::fs::read_to_string(&f).unwrap();
        // unit tests beside the code do not count: the rule is about code
        let lines = text
            .lines()
            .position(|l| l.trim() == "#[cfg(test)]")
            .unwrap_or_else(|| text.lines().count());
        let justified = text.lines().take(20).any(|l| l.starts_with("//! One job:"));
        if lines > MAX_LINES && !justified {
            too_long.push(format!("{} ({lines} lines)", f.display()));
        }
    }
    assert!(too_long.is_empty(), "split these: {too_long:#?}");
}
