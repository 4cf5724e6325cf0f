//! `csgn`: the command line of csgn-rs (Convolutional Sequence Generation Network, ICCV 2019).
//!
//! Run `csgn --help` for the commands and `csgn <command> --help` for each one's options and examples.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = csgn_cli::Cli::parse();
    match csgn_cli::run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {}", csgn_cli::error_line(&error));
            ExitCode::FAILURE
        }
    }
}
