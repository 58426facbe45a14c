//! The `binast` command: glue over the library. Parses arguments, calls, prints; errors are
//! printed with their cause chain and mapped to exit code 1 (usage errors: 2, from clap).

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    match cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            let mut said = err.to_string();
            eprintln!("binast: error: {said}");
            for cause in err.chain().skip(1) {
                // Library errors often repeat their source in their own message; print a
                // cause only when it adds something.
                let text = cause.to_string();
                if !said.contains(&text) {
                    eprintln!("  caused by: {text}");
                    said = text;
                }
            }
            ExitCode::FAILURE
        }
    }
}
