//! Two-core latency harness: the raw iceoryx2 floor, plannerd echo,
//! UDS + bincode and plannerd planning end to end against the in-process
//! engine, for the same scenes, in event and spin mode, with the server and
//! the client on separate cores (`taskset -c 0` / `-c 1`) and sharing both
//! (`-c 0,1`); then 1 × 20 Hz and 4 × 20 Hz rate runs. Writes
//! `target/bench/latency.md` and `target/bench/latency.svg`.
//!
//! `cargo run --release -p rp-bench --bin latency [-- --quick] [--out DIR]`

use rp_bench::procs::{
    available_cpus, locate_bin, pin_self, pinned_command, start_plannerd, ChildGuard,
};
use rp_bench::raw::RawClient;
use rp_bench::report::{Measurements, PathKind, RateRow, Row};
use rp_bench::uds::UdsClient;
use rp_bench::{harness_scene, HARNESS_SCENES};
use rp_client::ClientOptions;
use rp_load::{self as load, LatencyHist, Limits, RunConfig, Template};
use rp_planner::{Engine, EngineConfig};
use rp_proto::{monotonic_ns, PlanResponse, Scene, SceneSnapshot};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Sample counts: IPC rows stop at `ipc_max` samples or `ipc_time`,
/// planning rows at `plan_max` (daemon, in-process) pairs or `plan_time`
/// (at least one).
#[derive(Clone, Copy)]
struct Budget {
    ipc_warmup: u64,
    ipc_max: u64,
    ipc_time: Duration,
    plan_warmup: u64,
    plan_max: u64,
    plan_time: Duration,
    rate_time: Duration,
}

const FULL: Budget = Budget {
    ipc_warmup: 500,
    ipc_max: 20_000,
    ipc_time: Duration::from_millis(1500),
    plan_warmup: 1,
    plan_max: 2_000,
    plan_time: Duration::from_secs(6),
    rate_time: Duration::from_secs(5),
};

const QUICK: Budget = Budget {
    ipc_warmup: 20,
    ipc_max: 300,
    ipc_time: Duration::from_millis(150),
    plan_warmup: 0,
    plan_max: 3,
    plan_time: Duration::from_millis(2),
    rate_time: Duration::from_millis(600),
};

/// Plans get a deadline far beyond their run time, so the daemon and the
/// engine do the same, complete work (the daemon's budget cap is raised).
const PLAN_DEADLINE: Duration = Duration::from_secs(30);
const IO_TIMEOUT: Duration = Duration::from_secs(5);
const START_WAIT: Duration = Duration::from_secs(30);

struct SceneCase {
    label: &'static str,
    scene: Scene,
    plain: Template,
    echo: Template,
}

struct Pinning {
    name: &'static str,
    server: &'static str,
    client: &'static [usize],
}

struct Bins {
    plannerd: PathBuf,
    raw: PathBuf,
    uds: PathBuf,
}

struct Ctx {
    budget: Budget,
    rt: bool,
    bins: Bins,
    pid: u32,
    seq: u32,
    m: Measurements,
}

impl Ctx {
    fn service(&mut self, what: &str) -> String {
        self.seq += 1;
        format!("rp-bench/{}/{what}-{}", self.pid, self.seq)
    }
}

/// The load loop's configuration for the echo rows.
fn echo_cfg(b: &Budget) -> RunConfig {
    RunConfig {
        budget: Duration::from_secs(1),
        timeout: IO_TIMEOUT,
        limits: Limits::new(Some(b.ipc_max), Some(b.ipc_time), 0),
        warmup: b.ipc_warmup,
        daemon_pid: None,
        progress: false,
    }
}

/// Samples `f` per the limits: each call returns `N` latencies in ns (one
/// per path measured together), each recorded in its own histogram with
/// its error count; the first error of each path is printed.
fn sample<const N: usize>(
    warmup: u64,
    max: u64,
    time: Duration,
    mut f: impl FnMut() -> [Result<u64, String>; N],
) -> [(LatencyHist, u64); N] {
    let mut out = std::array::from_fn(|_| (LatencyHist::new(), 0));
    for _ in 0..warmup {
        let _ = f();
    }
    let start = Instant::now();
    let mut n = 0;
    while n < max && (n == 0 || start.elapsed() < time) {
        n += 1;
        for ((h, errors), r) in out.iter_mut().zip(f()) {
            match r {
                Ok(ns) => h.record(ns),
                Err(e) => {
                    if *errors == 0 {
                        eprintln!("  first error: {e}");
                    }
                    *errors += 1;
                }
            }
        }
    }
    out
}

fn row(
    pin: &Pinning,
    wait: &'static str,
    sc: &SceneCase,
    path: PathKind,
    (hist, errors): (LatencyHist, u64),
    bytes: (usize, usize),
) -> Row {
    eprintln!(
        "  {:<7} {:<6} {:<9} {:<22} n={:<6} p50 {:>9.1} µs  p99 {:>9.1} µs",
        pin.name,
        wait,
        sc.label,
        path.label(),
        hist.len(),
        hist.quantile_ns(0.5) as f64 / 1e3,
        hist.quantile_ns(0.99) as f64 / 1e3
    );
    Row {
        pinning: pin.name,
        wait,
        scene: sc.label.to_string(),
        path,
        hist,
        errors,
        req_bytes: bytes.0,
        resp_bytes: bytes.1,
    }
}

const SHM: (usize, usize) = (
    std::mem::size_of::<SceneSnapshot>(),
    std::mem::size_of::<PlanResponse>(),
);

fn raw_rows(ctx: &mut Ctx, pin: &Pinning, spin: bool, scenes: &[SceneCase]) -> Result<(), String> {
    let wait = if spin { "spin" } else { "event" };
    let service = ctx.service("raw");
    let mut cmd = pinned_command(pin.server, &ctx.bins.raw, ctx.rt);
    cmd.arg("--service").arg(&service);
    if spin {
        cmd.arg("--spin");
    }
    let mut server = ChildGuard::new(cmd.spawn().map_err(|e| format!("raw_iox_server: {e}"))?);
    let mut c = RawClient::connect(&service, spin, START_WAIT)?;
    let b = ctx.budget;
    for sc in scenes {
        let [r] = sample(b.ipc_warmup, b.ipc_max, b.ipc_time, || {
            [c.round_trip(&sc.echo, IO_TIMEOUT)]
        });
        ctx.m
            .rows
            .push(row(pin, wait, sc, PathKind::RawIox, r, SHM));
    }
    drop(c);
    server.stop();
    Ok(())
}

fn daemon_rows(
    ctx: &mut Ctx,
    pin: &Pinning,
    spin: bool,
    scenes: &[SceneCase],
) -> Result<(), String> {
    let wait = if spin { "spin" } else { "event" };
    let service = ctx.service("plannerd");
    let options = ClientOptions {
        spin,
        ..Default::default()
    };
    let args: &[&str] = if spin {
        &["--budget-ms", "60000", "--spin"]
    } else {
        &["--budget-ms", "60000"]
    };
    let (mut server, client) = start_plannerd(
        &ctx.bins.plannerd,
        pin.server,
        ctx.rt,
        &service,
        args,
        options,
    )?;
    // Echo rows for every scene first, then the planning rows.
    for sc in scenes {
        let st = load::ping_pong(&client, &sc.echo, &echo_cfg(&ctx.budget));
        report_failures(&st, sc.label);
        let errors = st.sent - st.echoed + st.errors;
        ctx.m.rows.push(row(
            pin,
            wait,
            sc,
            PathKind::DaemonEcho,
            (st.rtt, errors),
            SHM,
        ));
    }
    let mut engine = Engine::new(EngineConfig::default()).map_err(|e| format!("engine: {e:?}"))?;
    for sc in scenes {
        let [daemon, in_process] = interleaved_plans(&ctx.budget, &client, &mut engine, sc);
        ctx.m
            .rows
            .push(row(pin, wait, sc, PathKind::DaemonPlan, daemon, SHM));
        ctx.m
            .rows
            .push(row(pin, wait, sc, PathKind::Engine, in_process, (0, 0)));
    }
    drop(client);
    server.stop();
    Ok(())
}

/// End to end through the daemon and the engine in process, alternating
/// one plan of each, so both see the same machine (on a shared VM the
/// speed drifts by tens of percent within minutes, and measuring them one
/// after the other made the end-to-end verdict flip). Returns the daemon's
/// round trips and the in-process plan times.
fn interleaved_plans(
    b: &Budget,
    client: &rp_client::PlannerClient,
    engine: &mut Engine,
    sc: &SceneCase,
) -> [(LatencyHist, u64); 2] {
    let mut snap = SceneSnapshot::new_boxed();
    let mut out = PlanResponse::new_boxed();
    let deadline = PLAN_DEADLINE.as_nanos() as u64;
    let daemon_plan = || -> Result<u64, String> {
        let mut loan = client.loan().map_err(|e| e.to_string())?;
        let now = monotonic_ns();
        sc.plain.fill(&mut loan, now, now + deadline);
        let t0 = monotonic_ns();
        let reply = loan
            .send()
            .and_then(|p| p.wait_raw(PLAN_DEADLINE))
            .map_err(|e| e.to_string())?;
        let t = monotonic_ns() - t0;
        (reply.status == rp_proto::status::OK)
            .then_some(t)
            .ok_or_else(|| format!("status {}", rp_proto::status::name(reply.status)))
    };
    let mut engine_plan = || -> Result<u64, String> {
        let now = monotonic_ns();
        sc.plain.fill(&mut snap, now, now + deadline);
        let t0 = monotonic_ns();
        engine.plan(&snap, &mut out);
        let t = monotonic_ns() - t0;
        (out.status == rp_proto::status::OK)
            .then_some(t)
            .ok_or_else(|| format!("status {}", rp_proto::status::name(out.status)))
    };
    sample(b.plan_warmup, b.plan_max, b.plan_time, || {
        [daemon_plan(), engine_plan()]
    })
}

/// Prints what went wrong in a daemon row (the table only counts it).
fn report_failures(st: &load::RunStats, scene: &str) {
    let bad = st.lost + st.errors + st.mismatched + st.rejected + st.expired + st.unavailable;
    if bad > 0 {
        eprintln!(
            "  {scene}: lost {} errors {} mismatched {} rejected {} expired {} unavailable {}",
            st.lost, st.errors, st.mismatched, st.rejected, st.expired, st.unavailable
        );
    }
}

fn uds_rows(ctx: &mut Ctx, pin: &Pinning, spin: bool, scenes: &[SceneCase]) -> Result<(), String> {
    let wait = if spin { "spin" } else { "event" };
    let name = ctx.service("uds").replace('/', "_");
    let path = std::env::temp_dir().join(format!("{name}.sock"));
    let mut cmd = pinned_command(pin.server, &ctx.bins.uds, ctx.rt);
    cmd.arg("--path").arg(&path);
    if spin {
        cmd.arg("--spin");
    }
    let mut server = ChildGuard::new(cmd.spawn().map_err(|e| format!("uds_server: {e}"))?);
    let b = ctx.budget;
    for sc in scenes {
        let mut c = UdsClient::connect(&path, spin, &sc.scene, START_WAIT)?;
        let [r] = sample(b.ipc_warmup, b.ipc_max, b.ipc_time, || [c.round_trip()]);
        let bytes = (c.req_bytes, c.resp_bytes);
        ctx.m.rows.push(row(pin, wait, sc, PathKind::Uds, r, bytes));
    }
    server.stop();
    let _ = std::fs::remove_file(&path);
    Ok(())
}

fn rate_rows(ctx: &mut Ctx, pin: &Pinning) -> Result<(), String> {
    let service = ctx.service("rate");
    let (mut server, probe) = start_plannerd(
        &ctx.bins.plannerd,
        pin.server,
        ctx.rt,
        &service,
        &["--budget-ms", "20"],
        ClientOptions::default(),
    )?;
    drop(probe);
    let scene = harness_scene(8, 50);
    let t = Template::new(&scene, false).map_err(|e| e.to_string())?;
    ctx.m.rate_scene = "N8 K50, 20 ms budget".into();
    for clients in [1usize, 4] {
        let cfg = RunConfig {
            budget: Duration::from_millis(20),
            timeout: Duration::from_secs(2),
            limits: Limits::new(None, Some(ctx.budget.rate_time), 0),
            warmup: 2,
            daemon_pid: Some(server.pid()),
            progress: false,
        };
        let r = load::rate(&service, ClientOptions::default(), &t, clients, 20.0, &cfg)
            .map_err(|e| format!("rate: {e}"))?;
        eprintln!(
            "  rate {clients} × 20 Hz: sent {} answered {} lost {} p99 {:.1} µs",
            r.stats.sent,
            r.stats.answered,
            r.stats.lost,
            r.stats.rtt.quantile_ns(0.99) as f64 / 1e3
        );
        ctx.m.rate.push(RateRow {
            label: format!(
                "{clients} client{} × 20 Hz",
                if clients > 1 { "s" } else { "" }
            ),
            clients,
            stats: r.stats,
        });
    }
    server.stop();
    Ok(())
}

fn load_avg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

fn run(quick: bool, rt: bool, out_dir: &Path) -> Result<(), String> {
    let bins = Bins {
        plannerd: locate_bin("plannerd", "rp-server")?,
        raw: locate_bin("raw_iox_server", "rp-bench")?,
        uds: locate_bin("uds_server", "rp-bench")?,
    };
    let cpus = available_cpus();
    let pinnings: Vec<Pinning> = if cpus >= 2 {
        vec![
            Pinning {
                name: "split",
                server: "0",
                client: &[1],
            },
            Pinning {
                name: "shared",
                server: "0,1",
                client: &[0, 1],
            },
        ]
    } else {
        vec![Pinning {
            name: "shared",
            server: "0",
            client: &[0],
        }]
    };
    let mut scenes = Vec::new();
    for (label, n, k) in HARNESS_SCENES {
        let scene = harness_scene(n, k);
        scenes.push(SceneCase {
            label,
            plain: Template::new(&scene, false).map_err(|e| e.to_string())?,
            echo: Template::new(&scene, true).map_err(|e| e.to_string())?,
            scene,
        });
    }
    let mut ctx = Ctx {
        budget: if quick { QUICK } else { FULL },
        rt,
        bins,
        pid: std::process::id(),
        seq: 0,
        m: Measurements::default(),
    };
    if rt && !rp_bench::procs::set_fifo(10) {
        return Err("--rt: cannot set SCHED_FIFO (needs root or CAP_SYS_NICE)".into());
    }
    let load_before = load_avg();
    let t0 = Instant::now();
    for pin in &pinnings {
        if !pin_self(pin.client) {
            eprintln!("warning: could not pin the client to {:?}", pin.client);
        }
        for spin in [false, true] {
            raw_rows(&mut ctx, pin, spin, &scenes)?;
            daemon_rows(&mut ctx, pin, spin, &scenes)?;
            uds_rows(&mut ctx, pin, spin, &scenes)?;
        }
    }
    let split = &pinnings[0];
    pin_self(split.client);
    rate_rows(&mut ctx, split)?;
    pin_self(&(0..cpus).collect::<Vec<_>>());
    let took = t0.elapsed();
    ctx.m.preamble = vec![
        format!(
            "Generated by `cargo run --release -p rp-bench --bin latency{}` in {:.0} s on {} CPUs; load average before {}, after {}.",
            match (quick, rt) {
                (false, false) => "",
                (true, false) => " -- --quick",
                (false, true) => " -- --rt",
                (true, true) => " -- --quick --rt",
            },
            took.as_secs_f64(),
            cpus,
            load_before,
            load_avg()
        ),
        "Round trip = client just before send → response in hand (UDS: before encoding → answer decoded). \
         `split`: server `taskset -c 0`, client on core 1; `shared`: both on cores 0,1. \
         Echo and raw rows send the full scene (20 824 B snapshot) and get the 80 208 B response type; \
         plan rows plan the scene (reactive, 1 engine thread, deadline 30 s so nothing degrades); \
         the engine rows time `Engine::plan` in process on the client's cores, one plan alternating with each daemon plan of the row above (same time, same machine state)."
            .to_string(),
        format!(
            "Samples per row: IPC ≤ {} or {:.1} s after {} warm-up; planning ≤ {} (daemon, in-process) pairs or {:.1} s (≥ 1) after {} warm-up pairs.{}",
            ctx.budget.ipc_max,
            ctx.budget.ipc_time.as_secs_f64(),
            ctx.budget.ipc_warmup,
            ctx.budget.plan_max,
            ctx.budget.plan_time.as_secs_f64(),
            ctx.budget.plan_warmup,
            if quick { " **Quick run: too few samples for tails.**" } else { "" }
        ),
    ];
    std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let md = ctx.m.markdown();
    let md_path = out_dir.join("latency.md");
    std::fs::write(&md_path, &md).map_err(|e| format!("{}: {e}", md_path.display()))?;
    let svg_path = out_dir.join("latency.svg");
    ctx.m
        .write_svg(&svg_path, "N32 K100", &["N8 K50", "N32 K100"])?;
    print!("{md}");
    eprintln!("wrote {} and {}", md_path.display(), svg_path.display());
    Ok(())
}

fn main() -> ExitCode {
    iceoryx2_log::set_log_level_from_env_or(iceoryx2_log::LogLevel::Error);
    let mut quick = false;
    let mut rt = false;
    let mut out = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bench");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--quick" => quick = true,
            "--rt" => rt = true,
            "--out" => match args.next() {
                Some(d) => out = PathBuf::from(d),
                None => {
                    eprintln!("latency: --out needs a directory");
                    return ExitCode::from(2);
                }
            },
            "--help" | "-h" => {
                println!("latency [--quick] [--rt] [--out DIR]   (writes DIR/latency.md and DIR/latency.svg; default DIR target/bench; --rt: SCHED_FIFO priority 10 for servers and client, needs root, starves other work on a shared machine)");
                return ExitCode::SUCCESS;
            }
            other => {
                eprintln!("latency: unknown argument {other:?} (try --help)");
                return ExitCode::from(2);
            }
        }
    }
    match run(quick, rt, &out) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("latency: {e}");
            ExitCode::from(1)
        }
    }
}
