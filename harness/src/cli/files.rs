//! The commands that read files and start nothing: `inspect` (a
//! recording) and `site check` (a site).

use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Args)]
pub struct InspectArgs {
    /// The MCAP file.
    file: PathBuf,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
pub enum SiteCommand {
    /// Check a site file and its map against each other and against what
    /// the task brief carries; errors name the field and, for the map, the
    /// cell. Exit 0 when sound, 2 otherwise.
    Check {
        /// The semantic file (JSON), e.g. sites/example/site.json.
        file: PathBuf,
    },
}

/// `elhplan inspect`: 0 for a finished recording, 2 for one cut off (its
/// readable part reported first) or a file that is not one.
pub fn cmd_inspect(a: &InspectArgs) -> i32 {
    match record::inspect(&a.file) {
        Ok(i) => {
            if a.json {
                match serde_json::to_string_pretty(&i) {
                    Ok(j) => println!("{j}"),
                    Err(e) => eprintln!("error: {e}"),
                }
            } else {
                print!("{}", i.render());
            }
            match &i.cut {
                Some(why) => {
                    eprintln!("error: {} is incomplete: {why}", a.file.display());
                    2
                }
                None => 0,
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            2
        }
    }
}

/// `elhplan site check`: 0 for a sound site, 2 with every problem listed.
pub fn cmd_site(c: &SiteCommand) -> i32 {
    let SiteCommand::Check { file } = c;
    match elhplan_site::check(file) {
        Ok(site) => {
            println!("{}", site.describe());
            0
        }
        Err(e) => {
            eprintln!("error: {}:", e.path);
            for line in &e.errors {
                eprintln!("  {line}");
            }
            2
        }
    }
}
