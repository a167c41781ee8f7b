//! A client process for the hostile-peer tests: `rp-test-peer inflight
//! SERVICE` keeps requests in flight (and a loan and a response held) until
//! it is killed; it prints `READY` once the first requests are out.
//! `rp-test-peer hog SERVICE N` does the same over N client ports at once
//! (one process trying to hold the whole queue).

use rp_client::{PlanError, PlannerClient};
use rp_proto::monotonic_ns;
use std::io::Write;
use std::time::Duration;

fn main() {
    rp_tests::init();
    let args: Vec<String> = std::env::args().collect();
    if args.len() == 4 && args[1] == "hog" {
        hog(&args[2], args[3].parse().expect("N"));
    }
    if args.len() != 3 || args[1] != "inflight" {
        eprintln!("usage: rp-test-peer inflight SERVICE | hog SERVICE N");
        std::process::exit(2);
    }
    let scene = rp_tests::busy_scene(24);
    let client = PlannerClient::connect(&args[2]).expect("connect");
    let mut ready = false;
    loop {
        let mut pendings = Vec::new();
        loop {
            let mut loan = match client.loan() {
                Ok(l) => l,
                Err(PlanError::Busy) => break,
                Err(e) => panic!("loan: {e}"),
            };
            let now = monotonic_ns();
            scene
                .write_snapshot(now, now + 10_000_000_000, &mut loan)
                .unwrap();
            match loan.send() {
                Ok(p) => pendings.push(p),
                Err(PlanError::Busy) => break,
                Err(e) => panic!("send: {e}"),
            }
        }
        // Hold one more loan while the requests are in flight.
        let _held = client.loan();
        if !ready {
            println!("READY");
            std::io::stdout().flush().unwrap();
            ready = true;
        }
        // Keep the first response loaned (not released) while waiting on the rest.
        let mut replies = Vec::new();
        for p in pendings {
            if let Ok(r) = p.wait(Duration::from_secs(10)) {
                replies.push(r);
            }
        }
    }
}

/// N client ports in one process, each keeping every request slot in
/// flight with long deadlines, forever.
fn hog(service: &str, n: usize) -> ! {
    let scene = rp_tests::busy_scene(24);
    let clients: Vec<PlannerClient> = (0..n)
        .map(|_| PlannerClient::connect(service).expect("connect"))
        .collect();
    let mut ready = false;
    loop {
        let mut pendings = Vec::new();
        for client in &clients {
            loop {
                let Ok(mut loan) = client.loan() else { break };
                let now = monotonic_ns();
                scene
                    .write_snapshot(now, now + 10_000_000_000, &mut loan)
                    .unwrap();
                match loan.send() {
                    Ok(p) => pendings.push(p),
                    Err(_) => break,
                }
            }
        }
        if !ready {
            println!("READY");
            std::io::stdout().flush().unwrap();
            ready = true;
        }
        for p in pendings {
            let _ = p.wait_raw(Duration::from_secs(10));
        }
    }
}
