//! `fbs`: render function-based surfaces from the command line.
//!
//! See `fbs --help` and docs/CLI.md for the commands.

mod animate;
mod camera;
mod choose;
mod render;
mod stats;
mod textfile;
mod view;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// An error with the exit code it maps to (docs/CLI.md, "Exit codes and errors").
#[derive(Debug)]
pub enum CliError {
    /// Bad usage or bad input: exit 2.
    Input(anyhow::Error),
    /// Anything else (a backend that cannot run, I/O): exit 1.
    Failure(anyhow::Error),
}

impl CliError {
    /// Bad input with a message.
    pub fn input(msg: impl std::fmt::Display) -> Self {
        CliError::Input(anyhow::anyhow!("{msg}"))
    }
    /// A failure with a message.
    pub fn failure(msg: impl std::fmt::Display) -> Self {
        CliError::Failure(anyhow::anyhow!("{msg}"))
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "fbs",
    version,
    about = "Fast ray casting of function-based surfaces (quadrics with perturbation functions)",
    long_about = "Fast ray casting of function-based surfaces: free forms F' = F + sum f_i R_i built from \
quadrics and perturbation functions, combined by set operations, rendered by recursive subdivision of \
the view volume with a Taylor-expansion bound.\n\nSCENE is a path to a .toml scene file (docs/scene-format.md) \
or a built-in scene name (see `fbs scenes`)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a scene to a PNG, with optional depth, normals and stats files.
    Render(render::RenderArgs),
    /// Render an animated scene at a sequence of times to a GIF, a PNG sequence or an MP4.
    Animate(animate::AnimateArgs),
    /// Open an interactive window on a scene: orbit, pan, zoom, play; reloads on every save.
    View(view::ViewArgs),
    /// Validate and summarise a scene (objects, perturbations, its size in bytes).
    Check {
        /// Scene file (.toml) or built-in scene name.
        scene: String,
    },
    /// List the built-in scenes.
    Scenes,
    /// List the backends, whether each can run here, and on which device.
    Backends,
}

fn main() -> ExitCode {
    // Never show a panic or a backtrace to users: report it as an internal error (exit 1).
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        eprintln!("error: internal error: {msg} (please report this)");
    }));
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            let code = match e.kind() {
                ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => 0,
                _ => 2,
            };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = std::panic::catch_unwind(|| run(cli));
    match result {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(CliError::Input(e))) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
        Ok(Err(CliError::Failure(e))) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
        Err(_) => ExitCode::from(1),
    }
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Render(args) => render::render(args),
        Command::Animate(args) => animate::animate(args),
        Command::View(args) => view::view(args),
        Command::Check { scene } => render::check(&scene),
        Command::Scenes => {
            for (name, what) in fbs_core::builtin::LIST {
                println!("{name:<10} {what}");
            }
            Ok(())
        }
        Command::Backends => choose::list(),
    }
}
