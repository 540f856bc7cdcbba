//! `crowd`: inspect characters, build and chart their LOD, pose them, render crowds on the CPU or the
//! GPU, time the CPU frame, and check that the two backends agree.

mod cli;

use clap::{Parser, Subcommand};

/// Crowd renderer after Dong and Peng (2019).
#[derive(Parser)]
#[command(name = "crowd", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Time a scene's frames on the CPU backend, stage by stage, frame after frame.
    Bench(cli::bench::Args),
    /// Say what a character file (or a procedural character) holds.
    Inspect(cli::inspect::Args),
    /// Build a character's progressive mesh and print its LOD curve.
    Lod(cli::lod::Args),
    /// Write the skinned mesh of a clip at a moment, sampled exactly.
    Pose(cli::pose::Args),
    /// Render a scene (the built-in default without --scene).
    Render(cli::render::Args),
    /// Run both backends on a scene and compare them.
    Validate(cli::validate::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bench(a) => cli::bench::run(a),
        Command::Inspect(a) => cli::inspect::run(a),
        Command::Lod(a) => cli::lod::run(a),
        Command::Pose(a) => cli::pose::run(a),
        Command::Render(a) => cli::render::run(a),
        Command::Validate(a) => cli::validate::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
