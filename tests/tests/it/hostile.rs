//! Hostile peers: garbage requests and clients killed mid-request.

use rp_client::{PlanError, PlannerClient};
use rp_proto::{field, monotonic_ns, reason, SceneSnapshot, MAX_ACTORS};
use rp_tests::*;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

/// One corruption of an otherwise valid snapshot.
type Edit = Box<dyn FnOnce(&mut SceneSnapshot)>;

fn send_raw(
    client: &PlannerClient,
    edit: impl FnOnce(&mut SceneSnapshot),
) -> Result<(), PlanError> {
    let mut loan = client.loan()?;
    let now = monotonic_ns();
    merge_scene()
        .write_snapshot(now, now + 10_000_000_000, &mut loan)
        .unwrap();
    edit(&mut loan);
    loan.send()?.wait(Duration::from_secs(10)).map(|_| ())
}

#[test]
fn invalid_requests_are_rejected_and_the_daemon_keeps_serving() {
    init();
    let d = DaemonProc::start(&unique_service("hostile"), &[]);
    let evil = PlannerClient::connect(&d.service).unwrap();
    let good = PlannerClient::connect(&d.service).unwrap();
    let cases: Vec<(&str, Edit, u16)> = vec![
        (
            "nan",
            Box::new(|s| s.ego.history[0].x = f32::NAN),
            reason::NON_FINITE,
        ),
        (
            "inf speed",
            Box::new(|s| s.actors[0].history[0].speed = f32::INFINITY),
            reason::NON_FINITE,
        ),
        (
            "actors",
            Box::new(|s| s.header.num_actors = MAX_ACTORS as u16 + 1),
            reason::OVER_CAPACITY,
        ),
        (
            "history",
            Box::new(|s| s.ego.history_len = 200),
            reason::OVER_CAPACITY,
        ),
        (
            "magic",
            Box::new(|s| s.header.magic = 0xdead_beef),
            reason::BAD_MAGIC,
        ),
        (
            "version",
            Box::new(|s| s.header.version = 99),
            reason::BAD_VERSION,
        ),
        (
            "flags",
            Box::new(|s| s.header.flags = 0x8000_0000),
            reason::UNKNOWN_CODE,
        ),
    ];
    for (what, edit, want) in cases {
        match send_raw(&evil, edit) {
            Err(PlanError::Rejected { reason: r, .. }) => {
                assert_eq!(r, want, "{what}: got {}", reason::name(r))
            }
            other => panic!("{what}: expected rejection, got {other:?}"),
        }
        good.plan(&merge_scene(), Duration::from_secs(10))
            .unwrap_or_else(|e| panic!("after {what}: {e}"));
    }
    // The field is reported too.
    match send_raw(&evil, |s| s.ego.history[0].x = f32::NAN) {
        Err(PlanError::Rejected {
            field: f, index, ..
        }) => {
            assert_eq!(f, field::EGO_POSE_X);
            assert_eq!(index, 0);
        }
        other => panic!("expected rejection, got {other:?}"),
    }
    // Pure garbage bytes.
    for k in 0..20u32 {
        let r = send_raw(&evil, |s| {
            // SAFETY: SceneSnapshot is plain numbers; any bytes are a value.
            let bytes = unsafe {
                std::slice::from_raw_parts_mut(
                    s as *mut SceneSnapshot as *mut u8,
                    std::mem::size_of::<SceneSnapshot>(),
                )
            };
            let mut x = 0x9E37_79B9u32.wrapping_mul(k + 1);
            for b in bytes.iter_mut() {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                *b = x as u8;
            }
        });
        assert!(
            matches!(r, Err(PlanError::Rejected { .. })),
            "garbage {k}: {r:?}"
        );
    }
    good.plan(&merge_scene(), Duration::from_secs(10)).unwrap();
}

#[test]
fn client_killed_with_requests_in_flight_does_not_disturb_others() {
    init();
    let mut d = DaemonProc::start(&unique_service("killclient"), &[]);
    let good = PlannerClient::connect(&d.service).unwrap();
    for round in 0..3 {
        let mut peer = Command::new(env!("CARGO_BIN_EXE_rp-test-peer"))
            .args(["inflight", &d.service])
            .env("IOX2_LOG_LEVEL", "Error")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(peer.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        assert_eq!(line.trim(), "READY", "round {round}");
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(peer.id() as i32, libc::SIGKILL) };
        let _ = peer.wait();
        for _ in 0..20 {
            good.plan(&merge_scene(), Duration::from_secs(10))
                .unwrap_or_else(|e| panic!("round {round}: {e}\n{}", d.log_text()));
        }
        assert!(d.running(), "daemon died; log:\n{}", d.log_text());
    }
    // A new client can still join after the dead ones.
    let late = PlannerClient::connect(&d.service).unwrap();
    late.plan(&merge_scene(), Duration::from_secs(10)).unwrap();
}
