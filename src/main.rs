use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = foam::cli::Cli::parse();
    match foam::cli::main_with(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
