//! `crowd pose`.

use std::process::ExitCode;

/// Arguments of `crowd pose`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `crowd pose`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("crowd pose is not built yet")
}
