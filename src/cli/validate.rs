//! `crowd validate`.

use std::process::ExitCode;

/// Arguments of `crowd validate`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `crowd validate`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("crowd validate is not built yet")
}
