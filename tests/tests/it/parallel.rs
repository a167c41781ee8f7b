//! Many clients at once: nothing lost, duplicated or mismatched.

use rp_client::PlannerClient;
use rp_proto::{monotonic_ns, status};
use rp_tests::*;
use std::collections::HashSet;
use std::time::Duration;

const CLIENTS: usize = 8;
const REQUESTS: usize = 200;

#[test]
fn eight_clients_two_hundred_requests_each() {
    init();
    let d = DaemonProc::start(&unique_service("parallel"), &[]);
    let service = d.service.clone();
    let threads: Vec<_> = (0..CLIENTS)
        .map(|c| {
            let service = service.clone();
            std::thread::spawn(move || {
                let client = PlannerClient::connect(&service).unwrap();
                let mut scene = merge_scene();
                let mut got = Vec::with_capacity(REQUESTS);
                for i in 0..REQUESTS {
                    // Give every request its own ego position, so a response
                    // carries evidence of the request it answers.
                    let x0 = (c * REQUESTS + i) as f32;
                    for (k, p) in scene.ego.history.iter_mut().enumerate() {
                        p.x = x0 - 1.2 * (scene_len() - 1 - k) as f32;
                    }
                    let mut loan = client.loan().unwrap();
                    let now = monotonic_ns();
                    scene
                        .write_snapshot(now, now + 10_000_000_000, &mut loan)
                        .unwrap();
                    let pending = loan.send().unwrap();
                    let seq = pending.seq();
                    let r = pending.wait(Duration::from_secs(30)).unwrap();
                    assert_eq!(r.status, status::OK);
                    assert_eq!(r.seq, seq);
                    let first = r.waypoints()[0];
                    // Planned from this request's ego pose: within one step.
                    assert!(
                        (first.x - x0).abs() < 3.0,
                        "client {c} request {i}: plan starts at {} not near {x0}",
                        first.x
                    );
                    got.push((r.client_id, r.seq));
                }
                got
            })
        })
        .collect();
    let mut all = HashSet::new();
    let mut ids = HashSet::new();
    for t in threads {
        let got = t.join().expect("client thread");
        assert_eq!(got.len(), REQUESTS);
        let seqs: Vec<u64> = got.iter().map(|g| g.1).collect();
        assert_eq!(seqs, (1..=REQUESTS as u64).collect::<Vec<_>>());
        ids.insert(got[0].0);
        for g in got {
            assert!(all.insert(g), "duplicate response {g:?}");
        }
    }
    assert_eq!(ids.len(), CLIENTS, "client ids are distinct");
    assert_eq!(all.len(), CLIENTS * REQUESTS);
}

fn scene_len() -> usize {
    merge_scene().ego.history.len()
}
