//! `asesim router`: a zenoh router for runs whose processes are zenoh clients (one
//! machine reachable by all, the others behind NAT or firewalls that allow only
//! outgoing connections). It carries no asesim logic: it only routes.
//!
//! ```text
//! asesim router --listen tcp/0.0.0.0:7447
//! asesim-clock --scenario S --mode client --connect tcp/ROUTER_HOST:7447
//! ```

use anyhow::{Context, Result};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct RouterArgs {
    /// zenoh options; the mode is always `router`, whatever --mode says.
    #[command(flatten)]
    zenoh: zbus::ZenohArgs,
    /// Exit (status 0) after this many seconds; default: until SIGINT or SIGTERM.
    #[arg(long, value_name = "S")]
    max_s: Option<f64>,
}

pub fn run(a: &RouterArgs) -> Result<()> {
    let mut z = a.zenoh.clone();
    z.mode = "router".to_owned();
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .with_context(|| format!("cannot install the handler of signal {sig}"))?;
    }
    let session = z.open()?;
    let limit = match a.max_s {
        Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
        Some(s) => anyhow::bail!("--max-s must be a positive number of seconds, got {s}"),
        None => None,
    };
    eprintln!("asesim router: routing (listen {:?})", z.listen);
    let t0 = Instant::now();
    while !stop.load(Ordering::Relaxed) && limit.is_none_or(|l| t0.elapsed() < l) {
        std::thread::sleep(Duration::from_millis(50));
    }
    drop(session);
    Ok(())
}
