//! `elhplan estop`: engage or release the operator stop of a run, by the
//! HAL provider's own socket and the latched `estop` service, and say what
//! the robots' frames showed.

use clap::Args;
use harness::prepare::BadInput;
use shared_types::bus::RunId;
use std::time::Duration;

// the flags of `elhplan estop` (its help text is the subcommand's, in main.rs)
#[derive(Args)]
pub(crate) struct EstopArgs {
    /// Run id of the run to stop.
    #[arg(long)]
    pub(crate) run_id: String,
    /// Release this operator's stop instead of engaging it (the stop lifts
    /// once no other operator holds it).
    #[arg(long)]
    pub(crate) resume: bool,
    /// With `--resume`: release every operator's stop (logged).
    #[arg(long, requires = "resume")]
    pub(crate) all: bool,
    /// Who engages or releases (default: $USER): a resume releases only
    /// the engagement of the same operator.
    #[arg(long)]
    pub(crate) operator: Option<String>,
    /// Why, for the logs (at most 32 bytes are sent).
    #[arg(long, default_value = "operator")]
    pub(crate) reason: String,
    /// Seconds to keep re-publishing before exiting (0-3600).
    #[arg(long, default_value_t = 2.0, value_parser = parse_hold_s)]
    pub(crate) hold_s: f64,
}

/// `--hold-s`: a finite number of seconds, 0-3600.
fn parse_hold_s(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=3600.0).contains(&v) => Ok(v),
        _ => Err(format!("hold-s `{s}`: seconds from 0 to 3600")),
    }
}

/// Who an operator is when `--operator` is not given.
fn default_operator() -> String {
    std::env::var("USER")
        .or_else(|_| std::env::var("LOGNAME"))
        .unwrap_or_else(|_| "operator".into())
}

/// Engages the operator stop (or releases this operator's own, or with
/// `--all` every operator's) by two paths: the socket of the run's HAL
/// provider, which no writer limit can refuse, and the latched `estop`
/// service (the coordinator and relays read it), re-published every 50 ms
/// for `hold_s` so a late joiner reads it too. A run id with no live node is
/// refused before anything is created; the report says what the robots'
/// frames showed.
pub(crate) fn cmd_estop(args: EstopArgs) -> anyhow::Result<()> {
    use anyhow::Context;
    use shared_types::bus::{Bus, Topic};
    use shared_types::estop::operator_id;
    use shared_types::{Header, OperatorStop, StopAction};
    let run = RunId::new(&args.run_id).map_err(|e| BadInput(e.to_string()))?;
    if !shared_types::bus::run_is_live(&run) {
        let live = shared_types::bus::live_runs();
        return Err(BadInput(format!(
            "no live run `{run}` on this host: nothing was stopped. Live runs: {}",
            if live.is_empty() {
                "none".to_string()
            } else {
                live.join(", ")
            }
        ))
        .into());
    }
    let operator = args.operator.clone().unwrap_or_else(default_operator);
    let action = match (args.resume, args.all) {
        (false, _) => StopAction::Engage,
        (true, false) => StopAction::Release,
        (true, true) => StopAction::ReleaseAll,
    };
    if action == StopAction::ReleaseAll {
        tracing::warn!(%operator, run = %run, "releasing every operator's stop (--resume --all)");
    }
    let header = Header::new(operator_id(&operator), 0, 0);
    let stop = OperatorStop::with_action(header, action, &args.reason);
    let start = std::time::Instant::now();
    let publish = harness::estop_watch::publish_stop;
    // Path 1: the latched service, for the coordinator, relays, late
    // joiners; published at once, before anything that may wait.
    let node = format!("operator{}", std::process::id());
    let opened = Bus::<iceoryx2::prelude::ipc::Service>::join(&run, &node).and_then(|bus| {
        let mut tx = bus.publisher::<OperatorStop>(Topic::Estop)?;
        publish(&mut tx, &stop)?;
        Ok((bus, tx))
    });
    // Path 2: each local provider's own socket (this user only; never
    // blocks, never refused for lack of a slot).
    let direct = match shared_types::hal::inbox::send_stop(&run, &stop) {
        Ok(n) => n,
        Err(e) => {
            eprintln!("warning: {e}");
            0
        }
    };
    let mut service = match opened {
        Ok(p) => Some(p),
        Err(e) if direct > 0 => {
            eprintln!(
                "warning: the operator-stop service refused this operator ({e}); the HAL \
                 provider got the stop on its socket, the coordinator and relays did not"
            );
            None
        }
        Err(e) => anyhow::bail!(
            "the stop reached nobody: no HAL provider socket of run {run} on this host, and \
             the operator-stop service refused: {e}"
        ),
    };
    let what = match action {
        StopAction::Engage => "engaged",
        StopAction::Release => "released (this operator's)",
        StopAction::ReleaseAll => "released (every operator's)",
    };
    println!(
        "estop {what} on run {run} by operator `{operator}`: {} ({} provider socket{}{})",
        stop.reason(),
        direct,
        if direct == 1 { "" } else { "s" },
        if service.is_some() {
            " and the estop service"
        } else {
            ""
        }
    );
    // The robots' frames, read as an observer until they tell (then the
    // observer slots are given back).
    let mut watch = match service
        .as_ref()
        .map(|(bus, _)| harness::estop_watch::Watch::open(bus))
    {
        Some(Ok(w)) => Some(w),
        Some(Err(e)) => {
            println!("robots not observed: {e}");
            None
        }
        None => {
            println!("robots not observed (not on the bus)");
            None
        }
    };
    let end = start + Duration::from_secs_f64(args.hold_s);
    loop {
        if let Some(w) = &mut watch {
            let seen = w.look();
            if seen.settled(action == StopAction::Engage) {
                println!("{}", seen.describe(start.elapsed()));
                watch = None;
            }
        }
        if std::time::Instant::now() >= end || shared_types::bus::shutdown_requested() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
        if let Some((_, tx)) = &mut service {
            publish(tx, &stop).context("publishing the operator stop")?;
        }
    }
    if let Some(w) = &mut watch {
        println!("{}", w.look().describe(start.elapsed()));
    }
    Ok(())
}
