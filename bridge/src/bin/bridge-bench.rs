//! The relay hop of `elhplan-bridge` against the iceoryx2-only paths, on
//! loopback UDP: prints median and p99 one-way latency (µs) of
//!
//! * `iceoryx2`: publish a `SensorFrame`, a subscriber in another node
//!   busy-polls it (what an agent sees from the simulator);
//! * `iceoryx2+event`: publish a `MotorCommand` and fire the HAL's wake-up
//!   (as an agent does), a thread blocked on that wake-up reads it (what a
//!   HAL provider waiting on its agents sees);
//! * `udp->iceoryx2`: a far-side socket sends the frame as a link message,
//!   the bridge kit (own thread, the relay's loop: one `HalProvider::wait`
//!   on the socket and the wake-up) publishes it and wakes the agent, an
//!   agent thread blocked on its wake-up reads it;
//! * `iceoryx2->udp`: that agent at once publishes a `MotorCommand` and
//!   fires the HAL's wake-up, the bridge forwards it, the far-side socket
//!   (a blocking read) receives it.
//!
//! Every relayed line has one wake-up of a blocked thread more than the
//! `iceoryx2+event` line (the relay's own; the frame side's second is the
//! agent's, the command side's the far side's), so the cost the relay adds
//! per hop is its line minus `iceoryx2+event`; minus `iceoryx2` it is the
//! cost over a busy-polling shared-memory read. `bridge-bench N poll` runs
//! the relay loop of before (a 200 µs wait on the link, then a poll of the
//! motor services) for a comparison at the same time; `bridge-bench N rt`
//! the relay thread at `SCHED_FIFO` 50 (as `elhplan-bridge --rt-priority 50`).

use anyhow::{Context, Result};
use elhplan_bridge::{HalProvider, Link, UdpLink};
use iceoryx2::prelude::ipc;
use iceoryx2_bb_container::vector::Vector;
use shared_types::bus::{Bus, RunId, Topic, WaitPoint, remove_run_files};
use shared_types::link::{self, LINK_MAX_FRAME, LinkMsg};
use shared_types::{
    ClockMode, Header, MotionMode, MotorCommand, RobotId, RoomInfo, SensorFrame, TaskBrief,
};
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

fn brief() -> TaskBrief {
    let mut b = TaskBrief {
        header: Header::new(u32::MAX, 1, 0),
        robots: 1,
        clock: ClockMode::Realtime.tag(),
        objects: 1,
        horizon: 1_000_000,
        ..TaskBrief::default()
    };
    let room = RoomInfo {
        max_x: 5.0,
        max_y: 5.0,
        ..RoomInfo::default()
    };
    let _ = b.rooms.push(room);
    b
}

fn frame(tick: u64) -> SensorFrame {
    SensorFrame {
        header: Header::new(0, tick, tick),
        robot: 0,
        room: 0,
        held: [u16::MAX; 2],
        carried: [u16::MAX; shared_types::MAX_CARRIED],
        ..SensorFrame::default()
    }
}

fn command(tick: u64) -> MotorCommand {
    MotorCommand {
        header: Header::new(0, tick, tick),
        robot: 0,
        mode: MotionMode::Velocity.tag(),
        vx: 0.1,
        ..MotorCommand::default()
    }
}

/// The relay's longest idle wait (as `elhplan-bridge`'s).
const IDLE_WAIT: Duration = Duration::from_millis(1);

fn main() -> Result<()> {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()
        .context("usage: bridge-bench [SAMPLES] [poll|rt]")?
        .unwrap_or(5000);
    let mode = std::env::args().nth(2).unwrap_or_default();
    let old_loop = mode == "poll";
    let fifo = mode == "rt";
    // 1. iceoryx2 only
    let run = RunId::fresh("bench-ipc");
    let lat_ipc = {
        let a = Bus::<ipc::Service>::join(&run, "pub")?;
        let b = Bus::<ipc::Service>::join(&run, "sub")?;
        let mut tx = a.publisher::<SensorFrame>(Topic::Sensor(RobotId(0)))?;
        let rx = b.subscriber::<SensorFrame>(Topic::Sensor(RobotId(0)))?;
        let mut lat = Vec::with_capacity(n);
        for i in 1..=(n as u64 + 100) {
            let f = frame(i);
            let t0 = Instant::now();
            tx.send(&f)?;
            while rx.take_one(|g| g.header.tick)?.is_none() {}
            if i > 100 {
                lat.push(t0.elapsed().as_nanos() as u64);
            }
        }
        lat
    };
    remove_run_files(&run);

    // 1b. iceoryx2 with the wake-up: command and event, a blocked reader
    let run = RunId::fresh("bench-event");
    let lat_event = {
        let a = Bus::<ipc::Service>::join(&run, "agent")?;
        let mut tx = a.publisher::<MotorCommand>(Topic::Motor(RobotId(0)))?;
        let wake = a.waker(Topic::WakeSim)?;
        let stop = Arc::new(AtomicBool::new(false));
        let (seen_tx, seen) = mpsc::channel::<(u64, Instant)>();
        std::thread::scope(|sc| -> Result<Vec<u64>> {
            let (stop2, run2) = (stop.clone(), &run);
            let reader = sc.spawn(move || -> Result<()> {
                // iceoryx2's ipc ports stay on the thread that opened them
                let b = Bus::<ipc::Service>::join(run2, "hal")?;
                let rx = b.subscriber::<MotorCommand>(Topic::Motor(RobotId(0)))?;
                let wp: WaitPoint<ipc::Service> = b.wait_point(Topic::WakeSim)?;
                let _ = seen_tx.send((0, Instant::now()));
                while !stop2.load(Ordering::Relaxed) {
                    wp.wait(Duration::from_millis(20))?;
                    while let Some(t) = rx.take_one(|c| c.header.tick)? {
                        let _ = seen_tx.send((t, Instant::now()));
                    }
                }
                Ok(())
            });
            seen.recv_timeout(Duration::from_secs(10))?; // the reader is up
            let mut lat = Vec::with_capacity(n);
            for i in 1..=(n as u64 + 100) {
                let c = command(i);
                let t0 = Instant::now();
                tx.send(&c)?;
                wake.wake()?;
                let at = loop {
                    let (t, at) = seen.recv_timeout(Duration::from_secs(2))?;
                    if t == i {
                        break at;
                    }
                };
                if i > 100 {
                    lat.push(at.duration_since(t0).as_nanos() as u64);
                }
            }
            stop.store(true, Ordering::Relaxed);
            reader
                .join()
                .map_err(|_| anyhow::anyhow!("reader thread panicked"))??;
            Ok(lat)
        })?
    };
    remove_run_files(&run);

    // 2. and 3. through the bridge kit on loopback UDP
    let run = RunId::fresh("bench-relay");
    let stop = Arc::new(AtomicBool::new(false));
    let far = UdpSocket::bind("127.0.0.1:0")?;
    far.set_read_timeout(Some(Duration::from_secs(2)))?;
    let listen = UdpSocket::bind("127.0.0.1:0")?.local_addr()?;
    let relay = {
        let (run, stop) = (run.clone(), stop.clone());
        std::thread::spawn(move || -> Result<()> {
            if fifo {
                elhplan_bridge::rt::enter_realtime(50).context("SCHED_FIFO for the relay")?;
            }
            let mut link = UdpLink::listen(listen)?;
            let mut kit = HalProvider::<ipc::Service>::open(&run, brief())?;
            while !stop.load(Ordering::Relaxed) {
                let ready = if old_loop {
                    None
                } else {
                    Some(kit.wait(link.raw_fd(), IDLE_WAIT)?)
                };
                let mut on_msg = |m: LinkMsg| {
                    if let LinkMsg::Frame(f) = m {
                        let _ = kit.publish_frame(&f);
                    }
                };
                match ready {
                    None => link.recv(Duration::from_micros(200), &mut on_msg)?,
                    Some(r) if r.link => link.read_ready(&mut on_msg)?,
                    Some(_) => Default::default(),
                };
                kit.poll_commands(|_, c| {
                    let _ = link.send(&LinkMsg::Motor(*c));
                })?;
                kit.maintain()?;
            }
            Ok(())
        })
    };
    std::thread::sleep(Duration::from_millis(300));
    // The agent, as a real one: blocked on its wake-up until a frame is
    // out, then a command and the HAL's wake-up at once.
    let (seen_tx, seen) = mpsc::channel::<(u64, Instant, Instant)>();
    let agent = {
        let (run, stop) = (run.clone(), stop.clone());
        std::thread::spawn(move || -> Result<()> {
            let bus = Bus::<ipc::Service>::join(&run, "agent")?;
            let rx = bus.subscriber::<SensorFrame>(Topic::Sensor(RobotId(0)))?;
            let wake_me = bus.wait_point(Topic::WakeRobot(RobotId(0)))?;
            let mut motor = bus.publisher::<MotorCommand>(Topic::Motor(RobotId(0)))?;
            let wake_hal = bus.waker(Topic::WakeSim)?;
            let now = Instant::now();
            let _ = seen_tx.send((0, now, now));
            while !stop.load(Ordering::Relaxed) {
                wake_me.wait(Duration::from_millis(20))?;
                while let Some(t) = rx.take_one(|g| g.header.tick)? {
                    let frame_at = Instant::now();
                    let cmd_at = Instant::now();
                    motor.send(&command(t))?;
                    wake_hal.wake()?;
                    let _ = seen_tx.send((t, frame_at, cmd_at));
                }
            }
            Ok(())
        })
    };
    seen.recv_timeout(Duration::from_secs(10))?; // the agent is up
    let mut buf = [0u8; LINK_MAX_FRAME];
    let mut inbuf = [0u8; LINK_MAX_FRAME];
    let (mut up, mut down) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 1..=(n as u64 + 100) {
        // far side -> bus -> agent -> bus -> far side
        let bytes = link::encode(&LinkMsg::Frame(frame(i)), &mut buf)?.len();
        let t0 = Instant::now();
        far.send_to(&buf[..bytes], listen)?;
        let back_at = loop {
            let n = far
                .recv(&mut inbuf)
                .with_context(|| format!("command {i} never came back"))?;
            if let Ok(LinkMsg::Motor(c)) = link::decode(&mut inbuf[..n])
                && c.header.tick == i
            {
                break Instant::now();
            }
        };
        let (frame_at, cmd_at) = loop {
            let (t, f, c) = seen.recv_timeout(Duration::from_secs(2))?;
            if t == i {
                break (f, c);
            }
        };
        if i > 100 {
            up.push(frame_at.duration_since(t0).as_nanos() as u64);
            down.push(back_at.duration_since(cmd_at).as_nanos() as u64);
        }
    }
    stop.store(true, Ordering::Relaxed);
    relay
        .join()
        .map_err(|_| anyhow::anyhow!("relay thread panicked"))??;
    agent
        .join()
        .map_err(|_| anyhow::anyhow!("agent thread panicked"))??;
    remove_run_files(&run);

    let relay_kind = match (old_loop, fifo) {
        (true, _) => "200 µs link wait, then poll (old loop)",
        (false, true) => "joint wait on link and wake-up, SCHED_FIFO 50",
        (false, false) => "joint wait on link and wake-up",
    };
    println!(
        "one-way latency, µs, {n} samples (SensorFrame 1240 B, MotorCommand 64 B); relay: {relay_kind}"
    );
    println!("{:<16} {:>10} {:>10}", "path", "median", "p99");
    for (name, v) in [
        ("iceoryx2", lat_ipc),
        ("iceoryx2+event", lat_event),
        ("udp->iceoryx2", up),
        ("iceoryx2->udp", down),
    ] {
        // the one definition of p50/p99 every figure of the project uses
        let mut v = v;
        let p = shared_types::percentiles::Percentiles::of(&mut v);
        println!("{name:<16} {:>10.1} {:>10.1}", p.p50_us, p.p99_us);
    }
    Ok(())
}
