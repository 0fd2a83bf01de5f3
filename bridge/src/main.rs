//! `elhplan-bridge`: stands in for the simulator on a run's bus and relays
//! each robot's HAL services to a remote controller (robot firmware) over
//! UDP or a serial line: frames and status from the far side are published
//! on iceoryx2, motor commands from the agents go out to it, heartbeats
//! both ways. The brief comes from a file (the far side's map and goal),
//! so the firmware only speaks frames, commands, status and heartbeats.

use anyhow::{Context, Result, bail};
use clap::Parser;
use elhplan_bridge::{Dropped, HalProvider, Link, LinkError, Ready, SerialLink, UdpLink};
use iceoryx2::prelude::ipc;
use shared_types::bus::{RunId, shutdown_flag};
use shared_types::link::{LINK_HEARTBEAT_MS, LINK_TIMEOUT_MS, LinkMsg};
use shared_types::{ClockMode, MAX_ROBOTS, MotorCommand, TaskBrief};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// The longest the relay sleeps while neither side says anything: input on
/// the link and the agents' wake-ups end the wait at once, so this only
/// bounds how late the periodic duties run (heartbeats, link-loss check,
/// brief re-send) and how late an operator stop (which has no wake-up
/// event) is latched and sent.
const IDLE_WAIT: Duration = Duration::from_millis(1);

/// Relay a run's HAL to a remote robot controller.
#[derive(Parser, Debug)]
#[command(name = "elhplan-bridge")]
struct Args {
    /// Run id to serve (as the simulator would).
    #[arg(long)]
    run_id: String,
    /// The task brief as JSON (a `TaskBrief`); its `clock` must be realtime.
    #[arg(long)]
    brief: PathBuf,
    /// UDP: listen here; the peer is whoever sends valid frames.
    #[arg(long, conflicts_with_all = ["udp_peer", "serial"])]
    udp_listen: Option<SocketAddr>,
    /// UDP: talk to this peer only (bind `--udp-local`).
    #[arg(long, conflicts_with = "serial")]
    udp_peer: Option<SocketAddr>,
    /// Local address for `--udp-peer`.
    #[arg(long, default_value = "0.0.0.0:0")]
    udp_local: SocketAddr,
    /// Serial device (or pty) to the far side.
    #[arg(long)]
    serial: Option<PathBuf>,
    /// Stay up this long after the final status so subscribers read it.
    #[arg(long, default_value_t = 1200)]
    grace_ms: u64,
    /// SCHED_FIFO priority of the relay loop (1-99; 0 keeps the default
    /// scheduler). Refusal (no privilege) is logged, not fatal.
    #[arg(long, default_value_t = 0)]
    rt_priority: i32,
    /// Record every sample of the run into this MCAP file (`elhplan
    /// inspect` reads it).
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
}

/// Link health, as logged.
#[derive(Debug, Default)]
struct Health {
    heard: Option<Instant>,
    up: bool,
    losses: u32,
    bad: u64,
    send_errors: u64,
    publish_errors: u64,
    wait_errors: u64,
}

fn main() -> Result<()> {
    shared_types::logging::init_logging("info");
    let args = Args::parse();
    let text = std::fs::read_to_string(&args.brief)
        .with_context(|| format!("reading the brief {}", args.brief.display()))?;
    let brief: TaskBrief = serde_json::from_str(&text).context("parsing the brief")?;
    let mut link: Box<dyn Link> = match (&args.udp_listen, &args.udp_peer, &args.serial) {
        (Some(l), None, None) => Box::new(UdpLink::listen(*l)?),
        (None, Some(p), None) => Box::new(UdpLink::connect(args.udp_local, *p)?),
        (None, None, Some(s)) => {
            Box::new(SerialLink::open(s).with_context(|| format!("opening {}", s.display()))?)
        }
        _ => bail!("give exactly one of --udp-listen, --udp-peer, --serial"),
    };
    let run = RunId::new(&args.run_id)?;
    let mut kit = HalProvider::<ipc::Service>::open(&run, brief)?;
    if kit.clock() != ClockMode::Realtime {
        bail!(
            "the brief's clock is {}: a bridge to a real (or remote) robot serves realtime only",
            kit.clock()
        );
    }
    if args.rt_priority > 0
        && let Err(e) = elhplan_bridge::rt::enter_realtime(args.rt_priority)
    {
        tracing::warn!("SCHED_FIFO {} refused: {e}", args.rt_priority);
    }
    let recording = args.record.as_ref().and_then(|path| {
        let opts = record::RecordOptions::new(
            path.clone(),
            usize::from(kit.brief().robots),
            std::collections::BTreeMap::from([
                ("provider".to_string(), "elhplan-bridge".to_string()),
                ("seed".to_string(), kit.brief().seed.to_string()),
                ("clock".to_string(), "realtime".to_string()),
            ]),
        )
        .in_background(true);
        record::Recording::start_or_log::<ipc::Service>(&run, &opts)
    });
    tracing::info!(run = %run, robots = kit.brief().robots, "bridge up: waiting for the far side");
    let shutdown = shutdown_flag();
    let (mut h, mut beats, mut beat_at) = (Health::default(), 0u32, Instant::now());
    let mut far_status = false;
    let mut synth_tick = None::<u64>;
    let mut done_at = None::<Instant>;
    let heartbeat = Duration::from_millis(LINK_HEARTBEAT_MS);
    let timeout = Duration::from_millis(LINK_TIMEOUT_MS);
    let mut overrides: [Option<MotorCommand>; MAX_ROBOTS] = [None; MAX_ROBOTS];
    while !shutdown.load(Ordering::Relaxed) {
        // far side -> bus
        let mut heard = false;
        let mut status_done = false;
        let mut last_frame0 = None;
        // One wait on both sides: the far side's input and the agents'
        // wake-up (fired after each motor command) end it.
        let ready = match kit.wait(link.raw_fd(), IDLE_WAIT) {
            Ok(r) => r,
            Err(e) => {
                // never fatal: read both sides without waiting, a bit later
                h.wait_errors += 1;
                tracing::debug!("wait: {e}");
                std::thread::sleep(Duration::from_millis(1));
                Ready {
                    link: true,
                    commands: true,
                }
            }
        };
        let mut on_msg = |m: LinkMsg| {
            heard = true;
            match m {
                LinkMsg::Frame(f) => match kit.publish_frame(&f) {
                    Ok(o) => {
                        if f.robot == 0 {
                            last_frame0 = Some(f.header.tick);
                        }
                        if let Some(c) = o {
                            overrides[f.robot as usize] = Some(c);
                        }
                    }
                    Err(e) => {
                        h.publish_errors += 1;
                        tracing::debug!("frame dropped: {e}");
                    }
                },
                LinkMsg::Status(s) => {
                    far_status = true;
                    match kit.publish_status(&s) {
                        Ok(()) => status_done |= s.done == 1,
                        Err(e) => {
                            h.publish_errors += 1;
                            tracing::debug!("status dropped: {e}");
                        }
                    }
                }
                _ => {}
            }
        };
        let got = if ready.link {
            link.read_ready(&mut on_msg)
        } else {
            Ok(Dropped::default())
        };
        match got {
            Ok(d) => h.bad += u64::from(d.bad + d.overflow),
            Err(e) => {
                h.send_errors += 1;
                tracing::debug!("link read: {e}");
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        // A far side without ground truth: the protocol's status per tick.
        if !far_status
            && let Some(t) = last_frame0
            && synth_tick.is_none_or(|s| t > s)
        {
            synth_tick = Some(t);
            let s = kit.status_without_ground_truth(t);
            status_done |= s.done == 1;
            if kit.publish_status(&s).is_err() {
                h.publish_errors += 1;
            }
        }
        if status_done && done_at.is_none() {
            tracing::info!(
                "episode done (status from the far side): staying up {} ms",
                args.grace_ms
            );
            done_at = Some(Instant::now());
        }
        if heard {
            h.heard = Some(Instant::now());
            if !h.up {
                tracing::info!("link up");
                h.up = true;
            }
        } else if h.up && h.heard.is_some_and(|t| t.elapsed() > timeout) {
            h.up = false;
            h.losses += 1;
            tracing::warn!(
                "link lost: nothing from the far side for {LINK_TIMEOUT_MS} ms; \
                 frames stop (agents hold still), the far side stops its robots by its deadman"
            );
        }
        // bus -> far side
        let send = |link: &mut Box<dyn Link>, m: &LinkMsg, h: &mut Health| {
            if let Err(e) = link.send(m) {
                h.send_errors += 1;
                if !matches!(e, LinkError::Full) {
                    tracing::debug!("link send: {e}");
                }
            }
        };
        for o in overrides.iter_mut() {
            if let Some(c) = o.take() {
                send(&mut link, &LinkMsg::Motor(c), &mut h);
            }
        }
        kit.poll_commands(|_, c| send(&mut link, &LinkMsg::Motor(*c), &mut h))?;
        let estop = kit.maintain()?;
        if estop.is_some() || beat_at.elapsed() >= heartbeat {
            beats += 1;
            send(&mut link, &LinkMsg::Heartbeat { seq: beats }, &mut h);
            let engaged = u8::from(kit.estop());
            send(&mut link, &LinkMsg::Estop { engaged }, &mut h);
            beat_at = Instant::now();
        }
        if done_at.is_some_and(|t| t.elapsed() >= Duration::from_millis(args.grace_ms)) {
            break;
        }
    }
    if let Some(r) = recording {
        r.finish_logged();
    }
    let s = kit.stats();
    println!(
        "BRIDGE {}",
        serde_json::json!({
            "frames": s.frames, "rejected_frames": s.rejected_frames,
            "commands": s.commands, "rejected_commands": s.rejected_commands,
            "statuses": s.statuses, "ramp_downs": s.ramp_downs, "expiries": s.expiries,
            "briefs": s.briefs, "link_losses": h.losses, "bad_frames": h.bad,
            "send_errors": h.send_errors, "dropped_publishes": h.publish_errors,
            "wait_errors": h.wait_errors,
        })
    );
    Ok(())
}
