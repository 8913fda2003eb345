//! The subcommands: each turns validated arguments into work and output.

pub mod bench;
pub(crate) mod body;
pub(crate) mod compare;
pub mod learn;
pub(crate) mod map;
pub(crate) mod output;
pub mod reproduce;
pub(crate) mod resources;
pub(crate) mod run;
pub(crate) mod schema;
pub(crate) mod slurm;
pub(crate) mod sweep;

use crate::cli::{BodyCommand, Cli, Command};
use crate::error::Result;
use output::emit;

/// Runs a parsed command line.
pub fn dispatch(cli: Cli) -> Result<()> {
    // One handler for every command: SIGINT, SIGTERM, SIGHUP and SIGQUIT end it with 128 + n
    // and a message, after its temporaries (or, in a sweep, its chunks in flight) are settled.
    crate::sweep::stop::StopFlag::on_signals()?;
    let done = command(cli);
    // A signal that ends the process at once removes the temporaries in flight: the work that
    // finds them gone must not end the process first, with its own error. (A command that
    // finished ends as it would have: its output is out, and it has no temporaries left.)
    if done.is_err() {
        crate::sweep::stop::settle();
    }
    done
}

/// Runs the command `cli` names.
fn command(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Body(BodyCommand::Show(a)) => body::show(&a),
        Command::Body(BodyCommand::Table { body: b, out, truth, folder, force }) => match (folder, out) {
            (Some(dir), _) => body::folder(&b, &dir, force),
            (None, Some(out)) => body::table(&b, &out, truth.as_deref(), force),
            (None, None) => Err(crate::Error::config("--out", "missing: give --out FILE or --folder DIR")),
        },
        Command::Body(BodyCommand::Import(a)) => body::import(&a),
        Command::Learn(a) => learn::learn(&a),
        Command::Run(a) => run::run(&a),
        Command::Sweep(a) => sweep::sweep(&a),
        Command::Slurm(a) => slurm::slurm(&a),
        Command::Merge { dir } => sweep::merge(&dir),
        Command::Compare { a, b, select_a, select_b, out } => {
            compare::run(&a, &b, &select_a, &select_b, out.as_deref())
        }
        Command::Bench { quick, out, compare, peers } => {
            bench::command(quick, out.as_deref(), compare.as_deref(), peers)
        }
        Command::Reproduce { out, quiet, all } => reproduce::reproduce(&out, !quiet, all).and_then(|s| emit(&s)),
        Command::Map(c) => map::command(c),
        Command::Report { dir, point, replicate } => {
            emit(&crate::report::document::report(&dir, crate::report::Pick { point, replicate })?)
        }
        Command::Schema => emit(&schema::text()),
        Command::Completions { shell } => {
            use clap::CommandFactory;
            // Into memory first: clap_complete panics on a failed write (a closed pipe).
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "crossanchor", &mut script);
            output::emit_with(|w| w.write_all(&script))
        }
    }
}
