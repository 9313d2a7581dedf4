fn main() -> std::process::ExitCode {
    rendezvous::cli::main()
}
