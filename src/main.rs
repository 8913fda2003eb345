use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = crossanchor::cli::Cli::parse();
    match crossanchor::commands::dispatch(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
