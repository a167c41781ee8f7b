//! Criterion: IPC round trip with a full SceneSnapshot request and the
//! PlanResponse type — plannerd echo through a real daemon process started
//! here, and the raw iceoryx2 floor (`raw_iox_server`) — each in event and
//! spin mode. `cargo bench -p rp-bench --bench ipc`

// criterion_group! generates undocumented items.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use rp_bench::harness_scene;
use rp_bench::procs::{locate_bin, pinned_command, start_plannerd, ChildGuard};
use rp_bench::raw::RawClient;
use rp_client::ClientOptions;
use rp_load::Template;
use rp_proto::monotonic_ns;
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_secs(5);

fn template() -> Template {
    Template::new(&harness_scene(32, 100), true).expect("scene")
}

fn bench_echo(c: &mut Criterion) {
    let plannerd = locate_bin("plannerd", "rp-server").expect("plannerd");
    let t = template();
    // Daemon on core 0 (taskset), this process on core 1, as in the harness.
    if rp_bench::procs::available_cpus() >= 2 {
        rp_bench::procs::pin_self(&[1]);
    }
    let mut g = c.benchmark_group("ipc_echo");
    g.sample_size(50)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    for spin in [false, true] {
        let service = format!("rp-bench/{}/crit-echo-{spin}", std::process::id());
        let options = ClientOptions {
            spin,
            ..Default::default()
        };
        let args: &[&str] = if spin { &["--spin"] } else { &[] };
        let (mut server, client) =
            start_plannerd(&plannerd, "0", false, &service, args, options).expect("plannerd");
        let name = if spin {
            "plannerd_spin"
        } else {
            "plannerd_event"
        };
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut loan = client.loan().expect("loan");
                let now = monotonic_ns();
                t.fill(&mut loan, now, now + 1_000_000_000);
                let reply = loan.send().expect("send").wait(TIMEOUT).expect("echo");
                assert_eq!(reply.status, rp_proto::status::ECHO);
            })
        });
        drop(client);
        server.stop();
    }
    let raw = std::path::PathBuf::from(env!("CARGO_BIN_EXE_raw_iox_server"));
    for spin in [false, true] {
        let service = format!("rp-bench/{}/crit-raw-{spin}", std::process::id());
        let mut cmd = pinned_command("0", &raw, false);
        cmd.arg("--service").arg(&service);
        if spin {
            cmd.arg("--spin");
        }
        let mut server = ChildGuard::new(cmd.spawn().expect("spawn raw_iox_server"));
        let mut client = RawClient::connect(&service, spin, Duration::from_secs(30)).expect("raw");
        let name = if spin {
            "raw_iox_spin"
        } else {
            "raw_iox_event"
        };
        g.bench_function(name, |b| {
            b.iter(|| client.round_trip(&t, TIMEOUT).expect("raw round trip"))
        });
        drop(client);
        server.stop();
    }
    g.finish();
}

criterion_group!(benches, bench_echo);
criterion_main!(benches);
