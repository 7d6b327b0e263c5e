//! `fbs-bench`: regenerate the paper's FPS, frame-time and speedup charts on this machine.
//!
//! `fbs-bench paper [--counts 0,4,16] [--size WxH] [--frames K] [--warmup K]
//! [--backends cpu1,cpu,wgpu,vulkan] [--out DIR]`, `fbs-bench plot DIR`, `fbs-bench backends`,
//! `fbs-bench scaling [--paper 0,16,64] [--bumps 0,16] [--check] ...`,
//! `fbs-bench plot-scaling DIR`.
//! See the crate docs and docs/bench/README.md.

use std::process::ExitCode;

use clap::Parser;
use fbs_bench::args::{Cli, Command};
use fbs_bench::{backends, BenchError};

fn run(cli: Cli, argv: &[String]) -> Result<(), BenchError> {
    match cli.command {
        Command::Paper(args) => {
            let (run, plotted) = fbs_bench::paper::run(&args, fbs_bench::meta::command_line(argv))?;
            let summaries = fbs_bench::stats::summarise(&run.rows);
            println!("{}", fbs_bench::report::summary_tables(&summaries));
            println!("wrote {}", run.dir.join("raw.csv").display());
            println!("wrote {}", run.dir.join("README.md").display());
            if let Some(p) = plotted {
                for f in p.files {
                    println!("wrote {}", f.display());
                }
            }
        }
        Command::Plot(args) => {
            let p = fbs_bench::plot::plot(&args.dir)?;
            for f in p.files {
                println!("wrote {}", f.display());
            }
        }
        Command::Accuracy(a) => fbs_bench::accuracy::cli(&a, fbs_bench::meta::command_line(argv))?,
        Command::Stability(a) => {
            fbs_bench::stability::cli(&a, fbs_bench::meta::command_line(argv))?
        }
        Command::PlotAccuracy(a) => {
            for f in fbs_bench::accplot::plot_dir(&a.dir)? {
                println!("wrote {}", f.display());
            }
        }
        Command::Scaling(a) => fbs_bench::scaling::cli(&a, fbs_bench::meta::command_line(argv))?,
        Command::PlotScaling(a) => {
            for f in fbs_bench::scaleplot::plot_dir(&a.dir)? {
                println!("wrote {}", f.display());
            }
        }
        Command::Backends => {
            for b in backends::ALL {
                let (running, skipped) = backends::start(&[b.name.to_string()]);
                match (running.first(), skipped.first()) {
                    (Some(r), _) => println!("{:<7} available    {}", b.name, r.device),
                    (_, Some(s)) => println!("{:<7} unavailable  {}", b.name, s.reason),
                    _ => {}
                }
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    // Panics are caught and reported as errors, never printed with a backtrace.
    std::panic::set_hook(Box::new(|_| {}));
    let argv: Vec<String> = std::env::args().collect();
    let cli = match Cli::try_parse_from(&argv) {
        Ok(c) => c,
        Err(e) => {
            // --help and --version print to stdout and exit 0; usage errors exit 2
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    match std::panic::catch_unwind(|| run(cli, &argv)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            let code = e.exit_code();
            eprintln!("error: {:#}", anyhow::Error::new(e));
            ExitCode::from(code)
        }
        Err(p) => {
            eprintln!("error: internal error: {}", backends::panic_message(&p));
            ExitCode::from(1)
        }
    }
}
