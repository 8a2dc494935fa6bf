fn main() -> std::process::ExitCode {
    std::process::ExitCode::from(zbus::cli::recorder_main(asesim_nodes::DISCIPLINES))
}
