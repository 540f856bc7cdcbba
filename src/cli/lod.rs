//! `crowd lod`.

use std::process::ExitCode;

/// Arguments of `crowd lod`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `crowd lod`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("crowd lod is not built yet")
}
