//! `crowd inspect`.

use std::process::ExitCode;

/// Arguments of `crowd inspect`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `crowd inspect`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("crowd inspect is not built yet")
}
