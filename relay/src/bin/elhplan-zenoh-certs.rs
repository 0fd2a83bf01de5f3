//! `elhplan-zenoh-certs DIR NAME...`: a run authority and one certificate
//! per host name, for a lab or the two-host demo (see `certs`).

use anyhow::Result;
use clap::Parser;
use std::path::PathBuf;

/// Make a certificate authority and a certificate per host for the relays.
#[derive(Parser, Debug)]
#[command(name = "elhplan-zenoh-certs")]
struct Args {
    /// Folder for ca.pem, NAME.pem and NAME.key.
    dir: PathBuf,
    /// Host names (each certificate's common name), e.g. `robots planner`.
    #[arg(required = true)]
    names: Vec<String>,
    /// Further DNS names or IP addresses the far relay dials (localhost
    /// and 127.0.0.1 are always in).
    #[arg(long)]
    host: Vec<String>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let names: Vec<&str> = args.names.iter().map(String::as_str).collect();
    let hosts: Vec<&str> = args.host.iter().map(String::as_str).collect();
    for f in elhplan_zenoh::certs::make(&args.dir, &names, &hosts)? {
        println!(
            "{} {} {}",
            f.ca.display(),
            f.cert.display(),
            f.key.display()
        );
    }
    Ok(())
}
