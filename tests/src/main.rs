//! The `csgn` program under test: the same entry point as the `csgn` binary of csgn-cli, built in
//! this package so that its integration tests can run it as a process.

fn main() -> std::process::ExitCode {
    csgn_cli::main()
}
