//! The example firmware as a host process: the `fake_firmware` world ticking
//! on the wall clock behind one link to `elhplan-bridge` (UDP, or a serial
//! line on a pseudo-terminal it creates and names on stdout as
//! `SERIAL <path>`). It speaks only frames, status and heartbeats out,
//! commands, the operator stop and heartbeats in; a silent bridge is logged
//! and its robots stop by the world's own deadman.

use anyhow::{Context, Result, bail};
use fake_firmware::World;
use shared_types::MAX_ROBOTS;
use shared_types::link::{
    self, FrameReader, LINK_HEARTBEAT_MS, LINK_MAX_FRAME, LINK_TIMEOUT_MS, LinkMsg, Pushed,
};
use shared_types::physical::FRAME_DT_S;
use std::fs::File;
use std::io::{Read, Write};
use std::net::UdpSocket;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::mpsc;
use std::time::{Duration, Instant};

struct Args {
    udp: Option<String>,
    serial_pty: bool,
    robots: usize,
    speedup: f32,
    brief_out: Option<String>,
    grace: Duration,
}

fn args() -> Result<Args> {
    let mut a = Args {
        udp: None,
        serial_pty: false,
        robots: 1,
        speedup: 1.0,
        brief_out: None,
        grace: Duration::from_secs(1),
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().with_context(|| format!("{k} needs a value"));
        match k.as_str() {
            "--udp" => a.udp = Some(v()?),
            "--serial-pty" => a.serial_pty = true,
            "--robots" => a.robots = v()?.parse()?,
            "--speedup" => a.speedup = v()?.parse()?,
            "--brief-out" => a.brief_out = Some(v()?),
            "--grace-ms" => a.grace = Duration::from_millis(v()?.parse()?),
            _ => bail!(
                "unknown argument {k}; usage: elhplan-fake-firmware (--udp HOST:PORT | --serial-pty) \
                 [--robots N] [--speedup F] [--brief-out PATH] [--grace-ms MS]"
            ),
        }
    }
    if a.udp.is_some() == a.serial_pty {
        bail!("give exactly one of --udp HOST:PORT and --serial-pty");
    }
    if !(a.speedup > 0.0 && a.speedup <= 50.0) {
        bail!("--speedup must be in (0, 50]");
    }
    Ok(a)
}

/// The firmware's end of the link.
enum Port {
    Udp(UdpSocket, String),
    Serial(File),
}

impl Port {
    /// Sends one frame; a full or absent peer loses it (the link is lossy).
    fn send(&mut self, msg: &LinkMsg, buf: &mut [u8]) -> bool {
        let Ok(frame) = link::encode(msg, buf) else {
            return false;
        };
        match self {
            Port::Udp(s, peer) => s.send_to(frame, peer.as_str()).is_ok(),
            Port::Serial(f) => f.write_all(frame).is_ok(),
        }
    }
}

/// Waits up to `ms` for `fd` to be readable.
#[allow(unsafe_code)]
fn readable(fd: i32, ms: i32) -> bool {
    let mut p = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd, count 1.
    unsafe { libc::poll(&mut p, 1, ms) > 0 }
}

/// A pseudo-terminal in raw mode: (master, slave, slave path).
#[allow(unsafe_code)]
fn open_pty() -> Result<(File, OwnedFd, String)> {
    let (mut master, mut slave) = (-1, -1);
    // SAFETY: openpty writes two fds; name, termios and winsize may be null.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    if rc != 0 {
        bail!("openpty: {}", std::io::Error::last_os_error());
    }
    // SAFETY: both fds were just returned by openpty and are owned here only.
    let (master, slave) = unsafe { (File::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) };
    // SAFETY: termios is plain data; the fd is valid.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(slave.as_raw_fd(), &mut t) == 0 {
            libc::cfmakeraw(&mut t);
            libc::tcsetattr(slave.as_raw_fd(), libc::TCSANOW, &t);
        }
        let flags = libc::fcntl(master.as_raw_fd(), libc::F_GETFL);
        libc::fcntl(master.as_raw_fd(), libc::F_SETFL, flags | libc::O_NONBLOCK);
    }
    let path = std::fs::read_link(format!("/proc/self/fd/{}", slave.as_raw_fd()))
        .context("name of the pty")?
        .display()
        .to_string();
    Ok((master, slave, path))
}

/// Reads the link on a thread of its own and hands whole messages over.
fn spawn_reader(port: &Port, tx: mpsc::SyncSender<LinkMsg>) -> Result<()> {
    match port {
        Port::Udp(s, _) => {
            let s = s.try_clone()?;
            std::thread::spawn(move || {
                let mut buf = [0u8; LINK_MAX_FRAME];
                while let Ok(n) = s.recv(&mut buf) {
                    if let Ok(m) = link::decode(&mut buf[..n]) {
                        let _ = tx.try_send(m);
                    }
                }
            });
        }
        Port::Serial(f) => {
            let mut f = f.try_clone()?;
            std::thread::spawn(move || {
                let (mut reader, mut buf) = (FrameReader::default(), [0u8; 1024]);
                loop {
                    if !readable(f.as_raw_fd(), 100) {
                        continue;
                    }
                    match f.read(&mut buf) {
                        Ok(0) => std::thread::sleep(Duration::from_millis(5)),
                        Ok(n) => {
                            for &b in &buf[..n] {
                                if let Pushed::Msg(m) = reader.push(b) {
                                    let _ = tx.try_send(m);
                                }
                            }
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                        // EIO while no one holds the other end open yet
                        Err(_) => std::thread::sleep(Duration::from_millis(20)),
                    }
                }
            });
        }
    }
    Ok(())
}

fn main() -> Result<()> {
    let a = args()?;
    let mut world = World::demo(a.robots);
    if let Some(p) = &a.brief_out {
        std::fs::write(p, serde_json::to_string_pretty(&world.brief())?)
            .with_context(|| format!("writing the brief to {p}"))?;
    }
    let _keep_slave_open;
    let mut port = if let Some(peer) = &a.udp {
        Port::Udp(UdpSocket::bind("127.0.0.1:0")?, peer.clone())
    } else {
        let (master, slave, path) = open_pty()?;
        _keep_slave_open = slave;
        println!("SERIAL {path}");
        std::io::stdout().flush()?;
        Port::Serial(master)
    };
    let (tx, rx) = mpsc::sync_channel(256);
    spawn_reader(&port, tx)?;

    let period = Duration::from_secs_f32(FRAME_DT_S / a.speedup);
    let heartbeat = Duration::from_millis(LINK_HEARTBEAT_MS);
    let timeout = Duration::from_millis(LINK_TIMEOUT_MS);
    let mut buf = [0u8; LINK_MAX_FRAME];
    let (mut next, mut beat_at) = (Instant::now(), Instant::now());
    let (mut heard, mut up, mut beats, mut losses) = (None::<Instant>, false, 0u32, 0u32);
    let mut done_at = None::<Instant>;
    // Per robot: distance driven when the bridge was last heard, and the
    // most any robot drove from then until the link came back (a blackout:
    // the deadman must hold it within `DEADMAN_STOP_BOUND_M`).
    let mut at_heard = [0f32; MAX_ROBOTS];
    let (mut silent_move, mut down_ticks) = (0f32, 0u64);
    loop {
        while let Ok(m) = rx.try_recv() {
            heard = Some(Instant::now());
            if !up {
                if losses > 0 {
                    for (r, d) in at_heard.iter().enumerate().take(world.team()) {
                        silent_move = silent_move.max(world.distance_m(r) - d);
                    }
                }
                eprintln!(
                    "firmware: link up at tick {} (largest move while silent {silent_move:.3} m)",
                    world.tick()
                );
                up = true;
            }
            for (r, d) in at_heard.iter_mut().enumerate().take(world.team()) {
                *d = world.distance_m(r);
            }
            match m {
                LinkMsg::Motor(c) => {
                    if let Err(e) = world.command(&c) {
                        eprintln!("firmware: motor command refused: {e}");
                    }
                }
                LinkMsg::Estop { engaged } => world.set_estop(engaged == 1),
                _ => {}
            }
        }
        if up && heard.is_some_and(|t| t.elapsed() > timeout) {
            losses += 1;
            up = false;
            eprintln!(
                "firmware: link lost at tick {} (nothing for {LINK_TIMEOUT_MS} ms): robots stop by the deadman",
                world.tick()
            );
        }
        if losses > 0 && !up {
            down_ticks += 1;
        }
        let expired = world.step();
        for r in 0..world.team() {
            if expired & (1 << r) != 0 {
                eprintln!(
                    "firmware: robot {r}: motor command expired at tick {}: ramping down",
                    world.tick()
                );
            }
            let f = world.frame(r);
            port.send(&LinkMsg::Frame(f), &mut buf);
        }
        let status = world.status();
        port.send(&LinkMsg::Status(status), &mut buf);
        if beat_at.elapsed() >= heartbeat {
            beats += 1;
            port.send(&LinkMsg::Heartbeat { seq: beats }, &mut buf);
            beat_at = Instant::now();
        }
        if status.done == 1 && done_at.is_none() {
            done_at = Some(Instant::now());
        }
        if done_at.is_some_and(|t| t.elapsed() >= a.grace) {
            let m = serde_json::json!({
                "goal_met": status.satisfied == status.total && status.total > 0,
                "satisfied": status.satisfied, "total": status.total,
                "finished_tick": status.finished_tick, "ticks": world.tick(),
                "distance_m": &status.distance_m[..world.team()],
                "deadman_expiries": world.deadman_expiries(),
                "rejected_commands": world.rejected, "link_losses": losses,
                "link_down_ticks": down_ticks, "max_move_while_silent_m": silent_move,
            });
            println!("METRICS {m}");
            return Ok(());
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
}
