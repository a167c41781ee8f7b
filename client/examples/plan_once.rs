//! Plan one scene through a running `plannerd`, both ways: the convenience
//! call and the zero-copy loan → send → wait path.
//!
//! ```text
//! plannerd serve &                                   # default service rp/plan
//! cargo run -p rp-client --example plan_once -- examples/scenes/lane_merge.json [SERVICE]
//! ```

use rp_client::{PlanError, PlannerClient};
use rp_proto::{monotonic_ns, Scene};
use std::time::Duration;

fn main() {
    rp_client::init_iceoryx2_logging();
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: plan_once SCENE.json [SERVICE]");
        std::process::exit(2);
    };
    let service = args.get(2).map(String::as_str).unwrap_or("rp/plan");
    let scene =
        Scene::from_json(&std::fs::read_to_string(path).expect("read scene")).expect("parse scene");

    let client = match PlannerClient::connect(service) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{service}: {e} (start `plannerd serve --service {service}`)");
            std::process::exit(1);
        }
    };

    // 1. Convenience: owned scene in, owned plan out.
    match client.plan(&scene, Duration::from_millis(100)) {
        Ok(plan) => println!(
            "plan(): status {} stage {} ({} waypoints, {} predictions)",
            plan.status,
            plan.stage,
            plan.waypoints.len(),
            plan.predictions.len()
        ),
        Err(PlanError::Rejected {
            reason,
            field,
            index,
        }) => {
            eprintln!("rejected: reason {reason} field {field} index {index}")
        }
        Err(e) => eprintln!("plan failed: {e}"),
    }

    // 2. Zero copy: write the snapshot straight into shared memory.
    let t0 = monotonic_ns();
    let mut loan = client.loan().expect("loan");
    let now = monotonic_ns();
    scene
        .write_snapshot(now, now + 50_000_000, &mut loan)
        .expect("scene fits the wire capacities");
    let pending = loan.send().expect("send");
    match pending.wait(Duration::from_millis(500)) {
        Ok(reply) => {
            let rt = monotonic_ns() - t0;
            let last = reply.waypoints().last().copied().unwrap_or_default();
            println!(
                "zero-copy: seq {} stage {} end of plan ({:.1}, {:.1}) at {:.1} s, round trip {:.0} us (daemon {:.0} us)",
                reply.seq,
                reply.stage,
                last.x,
                last.y,
                last.t,
                rt as f64 / 1e3,
                reply.daemon_ns() as f64 / 1e3
            );
        }
        Err(e) => eprintln!("wait failed: {e}"),
    }
}
