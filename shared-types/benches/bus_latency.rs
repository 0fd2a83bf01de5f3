//! One-way latency of SensorFrame and MotorCommand between two processes:
//! (a) iceoryx2 busy-poll, (b) iceoryx2 event wake-up, (c) Unix-domain
//! socket + postcard, all in one run, so the ratios compare like with like.
//!
//! `cargo bench -p shared-types --bench bus_latency [-- --samples N]`
//!
//! The bench re-executes itself as the sending peer. Latency is receive time
//! minus the sender's CLOCK_MONOTONIC stamp in the header.

use iceoryx2::prelude::{ZeroCopySend, ipc};
use serde::{Serialize, de::DeserializeOwned};
use shared_types::bus::{self, Bus, Qos, RunId, Topic};
use shared_types::{Header, MotorCommand, RobotId, SeenObject, SensorFrame, codec, monotonic_ns};
use std::fmt::Debug;
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Child, Command};
use std::time::Duration;

const QOS: Qos = Qos {
    buffer: 1024,
    history: 0,
    safe_overflow: false,
};
/// Gap between sends: keeps queues empty so we measure delivery, not queueing.
const PACE_NS: u64 = 20_000;

trait Msg: Debug + ZeroCopySend + Default + Clone + Serialize + DeserializeOwned + 'static {
    const NAME: &'static str;
    fn stamp(&mut self, seq: u64);
    fn header(&self) -> &Header;
}

impl Msg for SensorFrame {
    const NAME: &'static str = "SensorFrame";
    fn stamp(&mut self, seq: u64) {
        if self.visible.is_empty() {
            for i in 0..24 {
                let _ = iceoryx2_bb_container::vector::Vector::push(
                    &mut self.visible,
                    SeenObject {
                        id: i,
                        ..SeenObject::default()
                    },
                );
            }
        }
        self.header = Header::new(0, seq, seq);
    }
    fn header(&self) -> &Header {
        &self.header
    }
}

impl Msg for MotorCommand {
    const NAME: &'static str = "MotorCommand";
    fn stamp(&mut self, seq: u64) {
        self.header = Header::new(0, seq, seq);
    }
    fn header(&self) -> &Header {
        &self.header
    }
}

fn spin_until(t: u64) {
    while monotonic_ns() < t {
        std::hint::spin_loop();
    }
}

fn sender_iox<T: Msg>(run: &RunId, n: u64, topic: Topic, wake: bool) -> anyhow::Result<()> {
    let bus = Bus::<ipc::Service>::join(run, "sender")?;
    let mut tx = bus.publisher_with::<T>(topic, QOS)?;
    let waker = bus.waker(Topic::WakeRobot(RobotId(0)))?;
    // Give the receiver's subscriber time to connect.
    std::thread::sleep(Duration::from_millis(300));
    let mut next = monotonic_ns();
    let mut template = T::default();
    for seq in 1..=n {
        next += PACE_NS;
        spin_until(next);
        template.stamp(seq);
        tx.publish(|slot, _| {
            *slot = template.clone();
            slot.stamp(seq);
        })?;
        if wake {
            waker.wake()?;
        }
    }
    Ok(())
}

fn sender_uds<T: Msg>(path: &str, n: u64) -> anyhow::Result<()> {
    let mut stream = UnixStream::connect(path)?;
    let mut next = monotonic_ns();
    let mut msg = T::default();
    let mut buf = vec![0u8; 4096];
    for seq in 1..=n {
        next += PACE_NS;
        spin_until(next);
        msg.stamp(seq);
        let len = codec::encode_into(&msg, &mut buf[4..])?.len();
        buf[..4].copy_from_slice(&(len as u32).to_le_bytes());
        stream.write_all(&buf[..4 + len])?;
    }
    Ok(())
}

fn spawn_peer(args: &[&str]) -> anyhow::Result<Child> {
    Ok(Command::new(std::env::current_exe()?)
        .arg("--peer")
        .args(args)
        .spawn()?)
}

struct Stats {
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

fn stats(mut v: Vec<u64>) -> Stats {
    v.sort_unstable();
    let q = |p: f64| v[((v.len() as f64 - 1.0) * p) as usize] as f64 / 1000.0;
    Stats {
        p50: q(0.5),
        p99: q(0.99),
        p999: q(0.999),
        max: *v.last().unwrap_or(&0) as f64 / 1000.0,
    }
}

fn measure_iox<T: Msg>(n: u64, event: bool) -> anyhow::Result<Stats> {
    let run = RunId::fresh("lat");
    let topic = Topic::Sensor(RobotId(0));
    let mut samples = Vec::with_capacity(n as usize);
    {
        let bus = Bus::<ipc::Service>::join(&run, "receiver")?;
        let rx = bus.subscriber_with::<T>(topic, QOS)?;
        let wait = bus.wait_point(Topic::WakeRobot(RobotId(0)))?;
        let mode = if event { "event" } else { "poll" };
        let mut peer = spawn_peer(&["iox", T::NAME, mode, run.as_str(), &n.to_string()])?;
        while (samples.len() as u64) < n {
            if event {
                wait.wait(Duration::from_millis(100))?;
            }
            rx.drain(|m| samples.push(monotonic_ns().saturating_sub(m.header().stamp_ns)))?;
            if let Some(status) = peer.try_wait()?
                && !status.success()
            {
                anyhow::bail!("peer failed: {status}");
            }
        }
        peer.wait()?;
    }
    bus::remove_run_files(&run);
    Ok(stats(samples))
}

fn measure_uds<T: Msg>(n: u64) -> anyhow::Result<Stats> {
    let path = format!("/tmp/elhplan-lat-{}.sock", std::process::id());
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path)?;
    let mut peer = spawn_peer(&["uds", T::NAME, &path, &n.to_string()])?;
    let (mut stream, _) = listener.accept()?;
    let mut samples = Vec::with_capacity(n as usize);
    let mut len = [0u8; 4];
    let mut buf = vec![0u8; 4096];
    while (samples.len() as u64) < n {
        stream.read_exact(&mut len)?;
        let l = u32::from_le_bytes(len) as usize;
        stream.read_exact(&mut buf[..l])?;
        let msg: T = codec::decode(&buf[..l])?;
        samples.push(monotonic_ns().saturating_sub(msg.header().stamp_ns));
    }
    peer.wait()?;
    let _ = std::fs::remove_file(&path);
    Ok(stats(samples))
}

fn peer(args: &[String]) -> anyhow::Result<()> {
    let get = |i: usize| args.get(i).map(String::as_str).unwrap_or_default();
    let n: u64 = get(args.len() - 1).parse()?;
    match (get(0), get(1)) {
        ("iox", "SensorFrame") => sender_iox::<SensorFrame>(
            &RunId::new(get(3))?,
            n,
            Topic::Sensor(RobotId(0)),
            get(2) == "event",
        ),
        ("iox", _) => sender_iox::<MotorCommand>(
            &RunId::new(get(3))?,
            n,
            Topic::Sensor(RobotId(0)),
            get(2) == "event",
        ),
        ("uds", "SensorFrame") => sender_uds::<SensorFrame>(get(2), n),
        ("uds", _) => sender_uds::<MotorCommand>(get(2), n),
        _ => anyhow::bail!("bad peer args {args:?}"),
    }
}

fn row(name: &str, transport: &str, s: &Stats) {
    println!(
        "| {name:<13} | {transport:<22} | {:>8.2} | {:>8.2} | {:>8.2} | {:>9.2} |",
        s.p50, s.p99, s.p999, s.max
    );
}

fn run_for<T: Msg>(n: u64) -> anyhow::Result<()> {
    let poll = measure_iox::<T>(n, false)?;
    let event = measure_iox::<T>(n, true)?;
    let uds = measure_uds::<T>(n)?;
    row(T::NAME, "iceoryx2 busy-poll", &poll);
    row(T::NAME, "iceoryx2 event wake-up", &event);
    row(T::NAME, "UDS + postcard", &uds);
    println!(
        "| {:<13} | {:<22} | {:>7.1}x | {:>7.1}x | {:>7.1}x | {:>8.1}x |",
        T::NAME,
        "UDS / poll (ratio)",
        uds.p50 / poll.p50,
        uds.p99 / poll.p99,
        uds.p999 / poll.p999,
        uds.max / poll.max
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(pos) = args.iter().position(|a| a == "--peer") {
        return peer(&args[pos + 1..]);
    }
    let n = args
        .iter()
        .position(|a| a == "--samples")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000u64);
    println!(
        "one-way latency, {n} samples each, µs (sender paced every {} µs)",
        PACE_NS / 1000
    );
    println!(
        "| message       | transport              |      p50 |      p99 |    p99.9 |       max |"
    );
    println!(
        "|---------------|------------------------|----------|----------|----------|-----------|"
    );
    run_for::<SensorFrame>(n)?;
    run_for::<MotorCommand>(n)?;
    Ok(())
}
