//! The raw iceoryx2 floor server (no daemon logic):
//! `raw_iox_server --service NAME [--spin]`. Runs until SIGTERM/SIGINT.

use std::process::ExitCode;

fn main() -> ExitCode {
    iceoryx2_log::set_log_level_from_env_or(iceoryx2_log::LogLevel::Error);
    let mut service = None;
    let mut spin = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--service" => service = args.next(),
            "--spin" => spin = true,
            other => {
                eprintln!("raw_iox_server: unknown argument {other:?}; usage: raw_iox_server --service NAME [--spin]");
                return ExitCode::from(2);
            }
        }
    }
    let Some(service) = service else {
        eprintln!("raw_iox_server: --service NAME is required");
        return ExitCode::from(2);
    };
    match rp_bench::raw::serve(&service, spin) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("raw_iox_server: {e}");
            ExitCode::from(1)
        }
    }
}
