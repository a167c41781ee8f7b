//! `planner-load`: load generator and latency benchmark client for
//! `plannerd`. The logic lives in [`rp_load`]; this is the CLI.
//!
//! ```text
//! planner-load ping-pong --service rp/plan --echo --count 10000 --json
//! planner-load rate --clients 4 --hz 20 --duration 10 --budget-ms 20
//! ```

use clap::{Args, Parser, Subcommand};
use rp_client::{ClientOptions, ConnectError, PlannerClient};
use rp_load::{self as load, Limits, Report, RunConfig, Template};
use rp_proto::{Scene, MAX_ACTORS, MAX_SAMPLES};
use rp_testkit::scene::{highway_scene, with_mode};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Load generator and latency benchmark for plannerd (local daemon only).
#[derive(Parser, Debug)]
#[command(name = "planner-load", version, about)]
struct Cli {
    #[command(subcommand)]
    mode: Mode,
}

#[derive(Subcommand, Debug)]
enum Mode {
    /// One outstanding request, back to back (the latency benchmark).
    PingPong {
        #[command(flatten)]
        common: Common,
    },
    /// C clients (threads), each sending at R Hz open loop.
    Rate {
        #[command(flatten)]
        common: Common,
        /// Client threads, each with its own connection.
        #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u16).range(1..=64))]
        clients: u16,
        /// Requests per second per client.
        #[arg(long, default_value_t = 20.0, value_parser = parse_hz, allow_negative_numbers = true)]
        hz: f64,
    },
}

#[derive(Args, Debug)]
struct Common {
    /// Base service name of the daemon.
    #[arg(long, default_value = rp_client::names::DEFAULT_SERVICE)]
    service: String,
    /// Scene file (rp_proto::Scene JSON, see examples/scenes/).
    #[arg(long, conflicts_with_all = ["actors", "samples", "seed", "mode"])]
    scene: Option<PathBuf>,
    /// Generated highway scene: number of actors.
    #[arg(long, value_parser = clap::value_parser!(u16).range(0..=MAX_ACTORS as i64))]
    actors: Option<u16>,
    /// Generated scene: samples per agent (K).
    #[arg(long, value_parser = clap::value_parser!(u16).range(2..=MAX_SAMPLES as i64))]
    samples: Option<u16>,
    /// Generated scene: generator seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Generated scene: objective mode (reactive, nonreactive, interpolated).
    #[arg(long, value_parser = ["reactive", "nonreactive", "interpolated"])]
    mode: Option<String>,
    /// Set flags::ECHO: the daemon copies and validates, answers without planning.
    #[arg(long)]
    echo: bool,
    /// Busy-poll for responses instead of sleeping on the event listener.
    #[arg(long)]
    spin: bool,
    /// Deadline of each request after its stamp, ms.
    #[arg(long, default_value_t = 100.0, value_parser = parse_budget, allow_negative_numbers = true)]
    budget_ms: f64,
    /// Wait per response before counting it lost, ms [default: budget + 1000].
    #[arg(long, value_parser = parse_budget, allow_negative_numbers = true)]
    timeout_ms: Option<f64>,
    /// Requests to send (per client in rate mode) [default: 1000 for
    /// ping-pong without --duration].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=load::HARD_MAX_COUNT))]
    count: Option<u64>,
    /// Stop after this many seconds [rate default: 10].
    #[arg(long, value_parser = parse_duration, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Requests per client before measuring (not counted).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(0..=100_000u64))]
    warmup: u64,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// The daemon's pid for its CPU time [default: from the service's server port].
    #[arg(long)]
    daemon_pid: Option<u32>,
    /// Never draw the progress line.
    #[arg(long)]
    no_progress: bool,
}

fn parse_pos(s: &str, max: f64, unit: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if !(v.is_finite() && v > 0.0 && v <= max) {
        return Err(format!("must be > 0 and ≤ {max} {unit}"));
    }
    Ok(v)
}

fn parse_hz(s: &str) -> Result<f64, String> {
    parse_pos(s, 10_000.0, "Hz")
}

fn parse_budget(s: &str) -> Result<f64, String> {
    parse_pos(s, 60_000.0, "ms")
}

fn parse_duration(s: &str) -> Result<f64, String> {
    parse_pos(s, load::HARD_MAX_DURATION.as_secs_f64(), "s")
}

/// The scene to send and a description of where it came from.
fn load_scene(c: &Common) -> Result<(Scene, String), String> {
    if let Some(path) = &c.scene {
        let scene =
            Scene::read_json_file(path).map_err(|e| format!("--scene {}: {e}", path.display()))?;
        return Ok((scene, path.display().to_string()));
    }
    let n = c.actors.unwrap_or(8) as usize;
    let k = c.samples.unwrap_or(50);
    let seed = c.seed.unwrap_or(1);
    let mode = c.mode.as_deref().unwrap_or("reactive");
    let scene = with_mode(highway_scene(n, seed), mode, k);
    Ok((scene, format!("highway N={n} K={k} seed={seed} {mode}")))
}

fn connect_error(service: &str, e: ConnectError) -> String {
    match e {
        ConnectError::DaemonAbsent => format!(
            "no plannerd serves --service {service:?} (start `plannerd serve --service {service}`)"
        ),
        ConnectError::InvalidServiceName => format!("--service {service:?}: invalid service name"),
        e => format!("cannot connect to {service:?}: {e}"),
    }
}

fn run(cli: Cli) -> Result<Report, String> {
    let (common, rate) = match &cli.mode {
        Mode::PingPong { common } => (common, None),
        Mode::Rate {
            common,
            clients,
            hz,
        } => (common, Some((*clients as usize, *hz))),
    };
    let (scene, scene_desc) = load_scene(common)?;
    let template =
        Template::new(&scene, common.echo).map_err(|r| format!("scene does not fit: {r}"))?;
    let options = ClientOptions {
        spin: common.spin,
        ..Default::default()
    };
    let budget = Duration::from_secs_f64(common.budget_ms / 1e3);
    let timeout = common
        .timeout_ms
        .map(|t| Duration::from_secs_f64(t / 1e3))
        .unwrap_or(budget + Duration::from_secs(1));
    let duration = common.duration.map(Duration::from_secs_f64);
    // A first client: fails early with a clear message, finds the daemon pid.
    let client = PlannerClient::connect_with(&common.service, options)
        .map_err(|e| connect_error(&common.service, e))?;
    let daemon_pid = common.daemon_pid.or_else(|| client.daemon_pid());
    let mut cfg = RunConfig {
        budget,
        timeout,
        limits: Limits::new(common.count, duration, 1000),
        warmup: common.warmup,
        daemon_pid,
        progress: !common.no_progress && !common.json,
    };
    let mut report = Report {
        mode: "ping-pong",
        service: common.service.clone(),
        scene: scene_desc,
        actors: template.num_actors(),
        echo: common.echo,
        spin: common.spin,
        clients: 1,
        hz: None,
        budget_ms: common.budget_ms,
        stats: Default::default(),
        daemon_pid,
    };
    match rate {
        None => {
            report.stats = load::ping_pong(&client, &template, &cfg);
        }
        Some((clients, hz)) => {
            drop(client);
            if common.count.is_none() && duration.is_none() {
                cfg.limits = Limits::new(None, Some(Duration::from_secs(10)), 0);
            }
            let r = load::rate(&common.service, options, &template, clients, hz, &cfg)
                .map_err(|e| connect_error(&common.service, e))?;
            report.mode = "rate";
            report.clients = clients;
            report.hz = Some(hz);
            report.stats = r.stats;
            report.daemon_pid = daemon_pid.or(r.daemon_pid);
        }
    }
    Ok(report)
}

fn main() -> ExitCode {
    rp_client::init_iceoryx2_logging();
    let cli = Cli::parse();
    let json = match &cli.mode {
        Mode::PingPong { common } | Mode::Rate { common, .. } => common.json,
    };
    match run(cli) {
        Ok(report) => {
            if json {
                println!("{}", report.to_json());
            } else {
                print!("{}", report.to_table());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("planner-load: {e}");
            ExitCode::from(1)
        }
    }
}
