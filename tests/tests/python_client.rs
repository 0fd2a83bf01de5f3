//! The Python client (`clients/python/`), generated from `wire.json` alone,
//! against the code: its ctypes mirrors must match the wire description, and
//! `examples/watch.py` must follow a live episode (sim, coordinator and two
//! agents as processes) to its end over the iceoryx2 0.10 Python binding.
//!
//! The live test needs a Python with `iceoryx2==0.10.0`; `.ci/run` makes a
//! throwaway venv and points `ELHPLAN_PYTHON` at it. Without that variable
//! the live test says so and returns (a developer machine without the
//! binding); with it, any failure fails.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use elhplan_tests::{Proc, TestRun, bin_path, elhplan_command};
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

fn client_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../clients/python")
}

#[test]
fn generated_mirrors_match_wire_json() {
    let out = match Command::new("python3")
        .arg(client_dir().join("gen_mirrors.py"))
        .arg("--check")
        .output()
    {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            eprintln!("python3 not found: the mirror check needs it (skipped)");
            return;
        }
        Err(e) => panic!("python3: {e}"),
    };
    assert!(
        out.status.success(),
        "clients/python/elhplan_wire.py does not match wire.json:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn watch_py_follows_a_live_episode() {
    let Some(python) = std::env::var_os("ELHPLAN_PYTHON") else {
        eprintln!(
            "ELHPLAN_PYTHON is not set (a python with iceoryx2==0.10.0): live client test not run"
        );
        return;
    };
    let run = TestRun::new("pywatch");
    let id = run.id.as_str().to_string();
    let mut sim = Command::new(bin_path("elhplan-sim"));
    sim.args(["--run-id", &id, "--suite", "household", "--index", "0"]);
    sim.args(["--robots", "2", "--clock", "realtime", "--speedup", "8"]);
    sim.args(["--grace-ms", "1000"]);
    let _sim = Proc::spawn("sim", sim).unwrap();
    let mut coord = elhplan_command();
    coord.args(["coordinate", "--run-id", &id, "--clock", "realtime"]);
    let _coord = Proc::spawn("coordinator", coord).unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let _agents: Vec<Proc> = (0..2)
        .map(|r| {
            let mut a = Command::new(bin_path("elhplan-agent"));
            a.args(["--run-id", &id, "--robot", &r.to_string()]);
            a.args(["--clock", "realtime", "--rt-priority", "0"]);
            Proc::spawn(&format!("agent{r}"), a).unwrap()
        })
        .collect();
    let t0 = Instant::now();
    let out = Command::new(python)
        .arg(client_dir().join("examples/watch.py"))
        .args(["--run-id", &id, "--seconds", "240", "--every", "2"])
        .output()
        .expect("start the Python client");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "watch.py failed after {:?}:\n{stdout}\n{stderr}",
        t0.elapsed()
    );
    assert!(stdout.contains("2 robots"), "{stdout}");
    assert!(stdout.contains("robot0 ("), "no pose printed:\n{stdout}");
    assert!(stdout.contains("episode over:"), "{stdout}");
}

/// A Python process that is the first node of a run leaves the run's
/// shared files (the node counter among them) owner-only, whatever the
/// umask it was started with: the wheel sets the node counter to 0666
/// itself, and the client tightens what it owns right after its node is
/// made (WIRE.md, "Files and permissions"). Started here with umask 000.
/// Without the client's `restrict_run_files` this fails naming
/// `*.global_mgmt 666`.
#[test]
fn a_python_node_leaves_no_file_other_users_can_read() {
    use std::os::unix::fs::PermissionsExt;
    let Some(python) = std::env::var_os("ELHPLAN_PYTHON") else {
        eprintln!(
            "ELHPLAN_PYTHON is not set (a python with iceoryx2==0.10.0): permission test not run"
        );
        return;
    };
    let run = TestRun::new("pyperm");
    let script = format!(
        "import sys, time\nsys.path.insert(0, {dir:?})\nimport elhplan_client\n\
         r = elhplan_client.Run({id:?}, node_name='python-first')\nprint('up', flush=True)\ntime.sleep(3)\n",
        dir = client_dir().display().to_string(),
        id = run.id.as_str(),
    );
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg("umask 000; exec \"$0\" -c \"$1\"")
        .arg(&python)
        .arg(&script);
    let mut p = Proc::spawn("python node", cmd).unwrap();
    elhplan_tests::wait_for_line(&mut p.child, "up", Duration::from_secs(30)).unwrap();
    let files = shared_types::bus::run_files(&run.id);
    assert!(
        !files.is_empty(),
        "the Python node created no file of the run"
    );
    let open: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let mode = std::fs::symlink_metadata(f).ok()?.permissions().mode() & 0o777;
            (mode & 0o077 != 0).then(|| format!("{} {mode:o}", f.display()))
        })
        .collect();
    assert!(open.is_empty(), "files other users can reach: {open:#?}");
}
