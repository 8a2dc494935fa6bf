//! Hosts any nodes of a scenario, of any discipline, in one process (co-location):
//! `asesim-node --scenario S --node rigid,aero,fcs --connect tcp/127.0.0.1:7447`.
fn main() -> std::process::ExitCode {
    std::process::ExitCode::from(zbus::cli::node_main(asesim_nodes::DISCIPLINES, None))
}
