fn main() -> std::process::ExitCode {
    std::process::ExitCode::from(zbus::cli::clock_main(asesim_nodes::DISCIPLINES))
}
