//! `crowd render`.

use std::process::ExitCode;

/// Arguments of `crowd render`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `crowd render`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("crowd render is not built yet")
}
