//! `csgn`: the command line of csgn-rs (Convolutional Sequence Generation Network, ICCV 2019).
//!
//! Run `csgn --help` for the commands and `csgn <command> --help` for each one's options and examples.

fn main() -> std::process::ExitCode {
    csgn_cli::main()
}
