fn main() -> std::process::ExitCode {
    crossanchor::machine::fix_mmap_threshold();
    crossanchor::body::cache::enable_user_cache(true);
    let run = crossanchor::cli::Cli::parse_args().and_then(crossanchor::commands::dispatch);
    match run {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(e.exit_status())
        }
    }
}
