//! The C ABI (`rp-client-c`): the header's layout equals the Rust one, and
//! the C and C++ examples, compiled with gcc / g++, plan the bundled merge
//! through a real daemon.

use rp_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn c_dir() -> PathBuf {
    workspace_root().join("client/c")
}

/// The directory holding `librp_client_c.{a,so}` of this test's profile,
/// built here (`cargo test` builds only the rlib of a library crate).
fn c_library_dir() -> PathBuf {
    let dir = target_profile_dir();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "-p", "rp-client-c", "--lib"])
        .current_dir(workspace_root());
    if dir.file_name().is_some_and(|n| n == "release") {
        cmd.arg("--release");
    }
    let out = cmd.output().expect("run cargo build -p rp-client-c");
    assert!(
        out.status.success(),
        "cargo build -p rp-client-c: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    for lib in ["librp_client_c.a", "librp_client_c.so"] {
        assert!(
            dir.join(lib).exists(),
            "{} missing",
            dir.join(lib).display()
        );
    }
    dir
}

fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{cmd:?}: {e} (gcc/g++ installed?)"));
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rp-c-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The Rust field name as the C header spells it.
fn c_field(s: &str, f: &str) -> String {
    match (s, f) {
        ("AgentState", "class") => "class_".into(),
        _ => f.into(),
    }
}

#[test]
fn c_header_layout_matches_the_rust_layout() {
    let layout = rp_tests::layout::layout();
    let mut src = String::from(
        "#include <stdio.h>\n#include <stddef.h>\n#include \"rp_client.h\"\nint main(void) {\n",
    );
    let mut expected = Vec::new();
    for s in layout["structs"].as_array().unwrap() {
        let name = s["name"].as_str().unwrap();
        src += &format!(
            "  printf(\"struct {name} %zu %zu\\n\", sizeof(rp_{name}), _Alignof(rp_{name}));\n"
        );
        expected.push(format!("struct {name} {} {}", s["size"], s["align"]));
        for f in s["fields"].as_array().unwrap() {
            let fname = c_field(name, f["name"].as_str().unwrap());
            src += &format!(
                "  printf(\"field {name}.{fname} %zu %zu\\n\", offsetof(rp_{name}, {fname}), sizeof(((rp_{name} *)0)->{fname}));\n"
            );
            expected.push(format!(
                "field {name}.{fname} {} {}",
                f["offset"], f["size"]
            ));
        }
    }
    let mut consts = Vec::new();
    for (name, v) in layout["constants"].as_object().unwrap() {
        if let Some(x) = v.as_f64() {
            src += &format!("  printf(\"const {name} %.17g\\n\", (double)rp_{name});\n");
            consts.push((name.clone(), x));
        }
    }
    src += "  return 0;\n}\n";
    let dir = scratch("layout");
    std::fs::write(dir.join("layout.c"), &src).unwrap();
    let exe = dir.join("layout");
    run_ok(
        Command::new("gcc")
            .args(["-std=c11", "-Wall", "-Werror", "-I"])
            .arg(c_dir().join("include"))
            .arg(dir.join("layout.c"))
            .arg("-o")
            .arg(&exe),
    );
    let out = run_ok(&mut Command::new(&exe));
    let text = String::from_utf8_lossy(&out.stdout);
    let (got_consts, got_layout): (Vec<&str>, Vec<&str>) =
        text.lines().partition(|l| l.starts_with("const "));
    assert_eq!(got_layout, expected, "C layout differs from Rust");
    assert_eq!(got_consts.len(), consts.len());
    for (line, (name, x)) in got_consts.iter().zip(&consts) {
        let v: f64 = line.rsplit(' ').next().unwrap().parse().unwrap();
        assert_eq!(v as f32, *x as f32, "constant {name}: C {line}");
    }
    assert!(expected.len() > 100, "layout covers every field");
}

/// Builds the examples exactly as `client/c/Makefile` does (the C one
/// against the static library, the C++ one against the shared one).
fn build_examples(lib: &Path, out: &Path) -> (PathBuf, PathBuf) {
    let inc = c_dir().join("include");
    let (c_exe, cpp_exe) = (out.join("plan_c"), out.join("plan_cpp"));
    run_ok(
        Command::new("gcc")
            .args(["-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", "-I"])
            .arg(&inc)
            .arg(c_dir().join("examples/plan.c"))
            .arg(lib.join("librp_client_c.a"))
            .args([
                "-lgcc_s",
                "-lutil",
                "-lrt",
                "-lpthread",
                "-lm",
                "-ldl",
                "-lc",
                "-o",
            ])
            .arg(&c_exe),
    );
    run_ok(
        Command::new("g++")
            .args(["-O2", "-std=c++17", "-Wall", "-Wextra", "-Werror", "-I"])
            .arg(&inc)
            .arg(c_dir().join("examples/plan.cpp"))
            .arg(format!("-L{}", lib.display()))
            .arg("-lrp_client_c")
            .arg(format!("-Wl,-rpath,{}", lib.display()))
            .arg("-o")
            .arg(&cpp_exe),
    );
    (c_exe, cpp_exe)
}

fn run_example(exe: &Path, scene: &Path, service: &str) -> Output {
    Command::new(exe)
        .arg(scene)
        .arg(service)
        .env("IOX2_LOG_LEVEL", "Error")
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", exe.display()))
}

#[test]
fn c_and_cpp_examples_plan_lane_merge_through_a_real_daemon() {
    init();
    let lib = c_library_dir();
    let out = scratch("examples");
    let (c_exe, cpp_exe) = build_examples(&lib, &out);
    // The Makefile builds the same programs (where make is installed).
    if Command::new("make").arg("--version").output().is_ok() {
        run_ok(
            Command::new("make")
                .arg("-C")
                .arg(c_dir())
                .arg(format!("LIBDIR={}", lib.display()))
                .arg(format!("OUT={}", out.join("make").display())),
        );
    }

    let d = DaemonProc::start(&unique_service("c-abi"), &[]);
    let scene = workspace_root().join("examples/scenes/lane_merge.json");
    let n_actors = rp_proto::Scene::from_json(&std::fs::read_to_string(&scene).unwrap())
        .unwrap()
        .actors
        .len();
    for exe in [&c_exe, &cpp_exe] {
        let o = run_example(exe, &scene, &d.service);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{}: {}\n{stdout}",
            exe.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        let line = stdout
            .lines()
            .find(|l| l.starts_with("plan: "))
            .unwrap_or_else(|| panic!("no plan line: {stdout}"));
        assert!(line.contains("status=ok"), "{line}");
        assert!(line.contains(&format!("predictions={n_actors}")), "{line}");
        assert!(!line.contains("waypoints=0 "), "{line}");
    }

    // A scene the wire format refuses: the error names reason and field.
    let bad = out.join("bad_width.json");
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    v["lanes"][1]["width"] = serde_json::json!(0.0);
    std::fs::write(&bad, v.to_string()).unwrap();
    let o = run_example(&c_exe, &bad, &d.service);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("invalid_scene") && stderr.contains("lanes.width[1]: out_of_range"),
        "{stderr}"
    );

    // No daemon on that name: a typed error, exit 1, no crash.
    let o = run_example(&cpp_exe, &scene, &format!("{}/nobody", d.service));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("daemon_absent"), "{stderr}");
}

/// The ABI's contract called from Rust, as C would: NULL arguments, an
/// absent daemon, a rejection with its codes, the raw wait, and a client
/// that refuses to be freed while a handle is alive.
#[test]
fn c_abi_reports_misuse_and_rejections_by_code() {
    use rp_client_c::*;
    use std::ffi::{CStr, CString};
    use std::ptr::null_mut;
    init();
    let msg = || {
        // SAFETY: the library returns a NUL-terminated thread-local string.
        unsafe { CStr::from_ptr(rp_last_error_message()) }
            .to_string_lossy()
            .into_owned()
    };
    // SAFETY (whole test): every pointer passed is NULL where the contract
    // allows it, or a live handle from the library, or a local.
    unsafe {
        let mut client: *mut Client = null_mut();
        assert_eq!(
            rp_client_connect(std::ptr::null(), std::ptr::null(), &mut client),
            Error::InvalidArgument
        );
        assert!(msg().contains("service is NULL"), "{}", msg());
        let absent = CString::new(unique_service("c-abi-absent")).unwrap();
        assert_eq!(
            rp_client_connect(absent.as_ptr(), std::ptr::null(), &mut client),
            Error::DaemonAbsent
        );
        assert!(client.is_null());

        let d = DaemonProc::start(&unique_service("c-abi"), &[]);
        let service = CString::new(d.service.clone()).unwrap();
        let mut opts = std::mem::zeroed::<ClientOptions>();
        rp_client_options_default(&mut opts);
        assert_eq!(opts.liveness_interval_ns, 50_000_000);
        assert_eq!(
            rp_client_connect(service.as_ptr(), &opts, &mut client),
            Error::Ok
        );
        assert_eq!(rp_client_daemon_pid(client), d.pid() as u32);

        // A NaN position: rejected with reason non_finite in ego.history.x[0].
        let scene = CString::new(
            workspace_root()
                .join("examples/scenes/lane_merge.json")
                .to_str()
                .unwrap(),
        )
        .unwrap();
        let send = |client: *mut Client, poison: bool| {
            let mut loan: *mut Loan = null_mut();
            assert_eq!(rp_client_loan(client, &mut loan), Error::Ok);
            let now = rp_monotonic_ns();
            let snap = rp_loan_snapshot(loan);
            assert_eq!(
                rp_scene_from_json_file(scene.as_ptr(), now, now + 5_000_000_000, snap),
                Error::Ok
            );
            if poison {
                (*snap).ego.history[0].x = f32::NAN;
            }
            let mut pending: *mut Pending = null_mut();
            assert_eq!(rp_loan_send(loan, &mut pending), Error::Ok);
            assert!(rp_pending_seq(pending) > 0);
            pending
        };
        let mut reply: *mut Reply = null_mut();
        assert_eq!(
            rp_pending_wait(send(client, true), 5_000_000_000, &mut reply),
            Error::Rejected
        );
        assert!(reply.is_null());
        let (mut r, mut f, mut i) = (0u16, 0u16, 0u16);
        assert!(rp_last_rejection(&mut r, &mut f, &mut i));
        let name = |p: *const std::ffi::c_char| CStr::from_ptr(p).to_str().unwrap().to_string();
        assert_eq!(
            (name(rp_reason_name(r)), name(rp_field_name(f)), i),
            ("non_finite".into(), "ego.history.x".into(), 0)
        );
        assert!(msg().contains("non_finite in ego.history.x"), "{}", msg());
        // The raw wait hands the rejected response over instead.
        assert_eq!(
            rp_pending_wait_raw(send(client, true), 5_000_000_000, &mut reply),
            Error::Ok
        );
        let resp = &*rp_reply_response(reply);
        assert_eq!(resp.status, rp_proto::status::REJECTED);
        assert_eq!(resp.reject_field, rp_proto::field::EGO_POSE_X);

        // A live reply keeps the client: disconnect refuses, frees nothing.
        assert_eq!(rp_client_disconnect(client), Error::Outstanding);
        rp_reply_release(reply);
        // A good request plans; its reply is read, then released.
        assert_eq!(
            rp_pending_wait(send(client, false), 5_000_000_000, &mut reply),
            Error::Ok
        );
        let resp = &*rp_reply_response(reply);
        assert_eq!(resp.status, rp_proto::status::OK);
        assert!(resp.num_waypoints > 0);
        rp_reply_release(reply);
        // A discarded loan and an abandoned request are released too.
        let mut loan: *mut Loan = null_mut();
        assert_eq!(rp_client_loan(client, &mut loan), Error::Ok);
        rp_loan_discard(loan);
        rp_pending_discard(send(client, false));
        // NULL handles are refused by name, not dereferenced.
        assert_eq!(
            rp_loan_send(null_mut(), &mut null_mut()),
            Error::InvalidArgument
        );
        assert!(rp_loan_snapshot(null_mut()).is_null());
        assert_eq!(rp_client_disconnect(client), Error::Ok);
        assert_eq!(rp_client_disconnect(null_mut()), Error::Ok);
        assert_eq!(name(rp_error_name(Error::Timeout)), "timeout");
    }
}
