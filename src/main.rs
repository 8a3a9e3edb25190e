use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = foam::app::cli::Cli::parse();
    match foam::app::cli::main_with(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if e.is::<foam::app::interrupt::Interrupted>() => {
            eprintln!("{e:#}");
            std::process::ExitCode::from(foam::app::interrupt::EXIT_CODE)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
