//! The `quaygrasp` command line (CONTRACT.md fixes the subcommand names and flags).

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod depth;
mod eval;
mod plan;
mod prior;
pub mod serve;
mod sim;

#[derive(Parser, Debug)]
#[command(
    name = "quaygrasp",
    version,
    about = "Grasp planning for ship unloaders and quayside cranes"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render simulated scenes with exact ground truth.
    Sim(sim::SimArgs),
    /// Serve grasp plans over HTTP and gRPC.
    Serve(crate::config::ServeArgs),
    /// Plan one frame from files and print the plan JSON.
    Plan(plan::PlanArgs),
    /// Predict metric depth for one frame and write it as png16_mm.
    Depth(depth::DepthArgs),
    /// Judge grasps on fresh simulated scenes and write results.json.
    Eval(eval::EvalArgs),
    /// Write the depth model's prior input for simulated frames (used by training).
    Prior(prior::PriorArgs),
}

/// Parses the arguments, runs the subcommand and turns any error into a one-line message.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => sim::run(args),
        Command::Serve(args) => serve::run(args),
        Command::Plan(args) => plan::run(args),
        Command::Depth(args) => depth::run(args),
        Command::Prior(args) => prior::run(args),
        Command::Eval(args) => eval::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, as CONTRACT.md asks of every subcommand.
fn one_line(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ")
        .replace('\n', " ")
}
