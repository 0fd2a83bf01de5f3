//! The relay hop of `elhplan-bridge` against the iceoryx2-only path, on
//! loopback UDP: prints median and p99 one-way latency (µs) of
//!
//! * `iceoryx2`: publish a `SensorFrame`, a subscriber in another node
//!   busy-polls it (what an agent sees from the simulator);
//! * `udp->iceoryx2`: a far-side socket sends the frame as a link message,
//!   the bridge kit (own thread, the bridge's 200 µs wait) publishes it, the
//!   same subscriber busy-polls it;
//! * `iceoryx2->udp`: an agent publishes a `MotorCommand`, the bridge
//!   forwards it, the far-side socket receives it.
//!
//! The added cost per hop is the relay's line minus the iceoryx2 line.

use anyhow::{Context, Result};
use elhplan_bridge::{HalProvider, Link, UdpLink};
use iceoryx2::prelude::ipc;
use iceoryx2_bb_container::vector::Vector;
use shared_types::bus::{Bus, RunId, Topic, remove_run_files};
use shared_types::link::{self, LINK_MAX_FRAME, LinkMsg};
use shared_types::{
    ClockMode, Header, MotionMode, MotorCommand, RobotId, RoomInfo, SensorFrame, TaskBrief,
};
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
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

fn quantiles(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99))
}

fn main() -> Result<()> {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()
        .context("usage: bridge-bench [SAMPLES]")?
        .unwrap_or(5000);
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
                lat.push(t0.elapsed().as_secs_f64() * 1e6);
            }
        }
        lat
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
            let mut link = UdpLink::listen(listen)?;
            let mut kit = HalProvider::<ipc::Service>::open(&run, brief())?;
            while !stop.load(Ordering::Relaxed) {
                link.recv(Duration::from_micros(200), &mut |m| {
                    if let LinkMsg::Frame(f) = m {
                        let _ = kit.publish_frame(&f);
                    }
                })?;
                kit.poll_commands(|_, c| {
                    let _ = link.send(&LinkMsg::Motor(*c));
                })?;
                kit.maintain()?;
            }
            Ok(())
        })
    };
    std::thread::sleep(Duration::from_millis(300));
    let agent = Bus::<ipc::Service>::join(&run, "agent")?;
    let rx = agent.subscriber::<SensorFrame>(Topic::Sensor(RobotId(0)))?;
    let mut motor = agent.publisher::<MotorCommand>(Topic::Motor(RobotId(0)))?;
    let mut buf = [0u8; LINK_MAX_FRAME];
    let mut inbuf = [0u8; LINK_MAX_FRAME];
    let (mut up, mut down) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 1..=(n as u64 + 100) {
        // far side -> bus
        let bytes = link::encode(&LinkMsg::Frame(frame(i)), &mut buf)?.len();
        let t0 = Instant::now();
        far.send_to(&buf[..bytes], listen)?;
        let deadline = t0 + Duration::from_secs(2);
        while rx.take_one(|g| g.header.tick)? != Some(i) {
            anyhow::ensure!(Instant::now() < deadline, "frame {i} never arrived");
        }
        let t_up = t0.elapsed();
        // bus -> far side
        let cmd = MotorCommand {
            header: Header::new(0, i, i),
            robot: 0,
            mode: MotionMode::Velocity.tag(),
            vx: 0.1,
            ..MotorCommand::default()
        };
        let t1 = Instant::now();
        motor.send(&cmd)?;
        loop {
            let n = far.recv(&mut inbuf)?;
            if let Ok(LinkMsg::Motor(c)) = link::decode(&mut inbuf[..n])
                && c.header.tick == i
            {
                break;
            }
        }
        let t_down = t1.elapsed();
        if i > 100 {
            up.push(t_up.as_secs_f64() * 1e6);
            down.push(t_down.as_secs_f64() * 1e6);
        }
    }
    stop.store(true, Ordering::Relaxed);
    relay
        .join()
        .map_err(|_| anyhow::anyhow!("relay thread panicked"))??;
    remove_run_files(&run);

    println!("one-way latency, µs, {n} samples (SensorFrame 1240 B, MotorCommand 64 B)");
    println!("{:<16} {:>10} {:>10}", "path", "median", "p99");
    let (m0, p0) = quantiles(lat_ipc);
    for (name, v) in [
        ("iceoryx2", None),
        ("udp->iceoryx2", Some(up)),
        ("iceoryx2->udp", Some(down)),
    ] {
        let (m, p) = v.map_or((m0, p0), quantiles);
        println!("{name:<16} {m:>10.1} {p:>10.1}");
    }
    Ok(())
}
