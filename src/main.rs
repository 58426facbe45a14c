//! The `binast` command: glue over the library. Parses arguments, calls, prints; errors are
//! printed with their cause chain and mapped to exit code 1 (usage errors: 2, from clap).

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    match cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("binast: error: {err}");
            for cause in err.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::FAILURE
        }
    }
}
