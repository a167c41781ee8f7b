//! The Unix-domain-socket + bincode baseline server:
//! `uds_server --path SOCKET [--spin]`. Runs until killed.

use std::process::ExitCode;

fn main() -> ExitCode {
    let mut path = None;
    let mut spin = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--path" => path = args.next(),
            "--spin" => spin = true,
            other => {
                eprintln!("uds_server: unknown argument {other:?}; usage: uds_server --path SOCKET [--spin]");
                return ExitCode::from(2);
            }
        }
    }
    let Some(path) = path else {
        eprintln!("uds_server: --path SOCKET is required");
        return ExitCode::from(2);
    };
    match rp_bench::uds::serve(std::path::Path::new(&path), spin) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("uds_server: {e}");
            ExitCode::from(1)
        }
    }
}
