//! `plannerd`: the reactive planner daemon and its tools.
//!
//! Exit codes: 0 success, 1 runtime failure, 2 bad usage or configuration,
//! 3 no daemon found (`status`).

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use rp_planner::Engine;
use rp_proto::Scene;
use rp_server::{status, Daemon, ServeError, ServeErrorKind, ServerConfig};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "plannerd",
    version,
    about = "Reactive motion-planning daemon over iceoryx2"
)]
struct Cli {
    /// Log filter (tracing env-filter syntax); overrides RUST_LOG.
    #[arg(long, global = true)]
    log: Option<String>,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Serve plan requests on an iceoryx2 service until SIGINT/SIGTERM.
    Serve(ServeArgs),
    /// Print the status topic of a running daemon.
    Status {
        /// Base service name.
        #[arg(long, default_value = rp_proto::names::DEFAULT_SERVICE)]
        service: String,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// How long to wait for a sample, ms.
        #[arg(long, default_value_t = 3000)]
        timeout_ms: u64,
    },
    /// Start a private daemon, plan the merge scene through the Rust client, print it.
    Demo {
        /// Scene JSON (default: examples/scenes/lane_merge.json or the built-in one).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// The request's deadline, ms after its stamp.
        #[arg(long, default_value_t = 100.0)]
        deadline_ms: f64,
        #[command(flatten)]
        serve: ServeArgs,
    },
    /// Plan a scene file in-process (no deadline) and print the plan as JSON.
    Plan {
        /// Scene JSON file.
        #[arg(long)]
        scene: PathBuf,
        #[command(flatten)]
        serve: ServeArgs,
    },
    /// Plan a scene in-process, print the plan and dump every term as JSON.
    Explain {
        /// Scene JSON file.
        #[arg(long)]
        scene: PathBuf,
        /// Output JSON file.
        #[arg(long)]
        dump: PathBuf,
        #[command(flatten)]
        serve: ServeArgs,
    },
}

/// Configuration flags; each overrides the TOML file's key of the same name.
#[derive(Args, Default)]
struct ServeArgs {
    /// TOML configuration file.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Base service name [default: rp/plan].
    #[arg(long)]
    service: Option<String>,
    /// Engine worker threads [default: 1].
    #[arg(long)]
    threads: Option<usize>,
    /// Unary weights JSON file [default: built-in].
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Cap on planning time per request (from the start of planning), ms [default: 100].
    #[arg(long)]
    budget_ms: Option<f64>,
    /// Deadline safety margin, µs [default: 200].
    #[arg(long)]
    margin_us: Option<u64>,
    /// Maximum client ports [default: 16].
    #[arg(long)]
    max_clients: Option<usize>,
    /// Maximum in-flight requests per client [default: 4].
    #[arg(long)]
    max_requests_per_client: Option<usize>,
    /// EDF queue slots [default: 64].
    #[arg(long)]
    queue_depth: Option<usize>,
    /// Busy-poll instead of sleeping (lowest latency, costs a core).
    #[arg(long)]
    spin: bool,
    /// Answer every request as echo, without planning.
    #[arg(long)]
    echo: bool,
    /// Status publish period, ms [default: 500].
    #[arg(long)]
    status_period_ms: Option<u64>,
    /// Summary log period, s; 0 = off [default: 10].
    #[arg(long)]
    summary_secs: Option<u64>,
    /// Record every accepted snapshot in this directory (snapshot streams for `planner-train join`) [default: off].
    #[arg(long)]
    record: Option<PathBuf>,
}

impl ServeArgs {
    fn config(&self) -> anyhow::Result<ServerConfig> {
        let mut c = match &self.config {
            Some(p) => ServerConfig::from_file(p)?,
            None => ServerConfig::default(),
        };
        macro_rules! set {
            ($($f:ident => $k:ident),*) => {$( if let Some(v) = &self.$f { c.$k = v.clone(); } )*};
        }
        set!(service => service, threads => threads, budget_ms => budget_ms,
             margin_us => margin_us, max_clients => max_clients,
             max_requests_per_client => max_requests_per_client, queue_depth => queue_depth,
             status_period_ms => status_period_ms, summary_secs => summary_secs);
        if let Some(w) = &self.weights {
            c.weights_file = Some(w.clone());
        }
        if let Some(d) = &self.record {
            c.record_dir = Some(d.clone());
        }
        c.spin |= self.spin;
        c.echo |= self.echo;
        c.check()?;
        Ok(c)
    }
}

/// A failure with its exit code.
struct Failure(u8, anyhow::Error);

fn usage(e: anyhow::Error) -> Failure {
    Failure(2, e)
}

fn runtime(e: anyhow::Error) -> Failure {
    Failure(1, e)
}

fn serve(args: &ServeArgs) -> Result<(), Failure> {
    let cfg = args.config().map_err(usage)?;
    let mut d = Daemon::new(cfg).map_err(serve_failure)?;
    d.run().map_err(serve_failure)
}

/// Exit code by kind: configuration and service conflicts 2, a signal
/// during start-up 0, anything else 1.
fn serve_failure(e: ServeError) -> Failure {
    let code = match e.kind {
        ServeErrorKind::Config | ServeErrorKind::Conflict => 2,
        ServeErrorKind::Interrupted => 0,
        ServeErrorKind::Runtime => 1,
    };
    Failure(code, e.into())
}

fn status_cmd(service: &str, json: bool, timeout_ms: u64) -> Result<(), Failure> {
    match status::read_status(service, Duration::from_millis(timeout_ms)) {
        Ok(s) if json => out(&serde_json::to_string_pretty(&s).map_err(|e| runtime(e.into()))?),
        Ok(s) => out(&status::render(&s)),
        Err(e @ (status::StatusError::NoDaemon | status::StatusError::NoSample)) => {
            Err(Failure(3, anyhow::anyhow!("{service}: {e}")))
        }
        Err(e) => Err(runtime(e.into())),
    }
}

fn demo(scene: Option<&PathBuf>, budget_ms: f64, args: &ServeArgs) -> Result<(), Failure> {
    let cfg = args.config().map_err(usage)?;
    if !(budget_ms.is_finite() && budget_ms > 0.0) {
        return Err(usage(anyhow::anyhow!("--deadline-ms must be > 0")));
    }
    let budget = Duration::from_secs_f64(budget_ms / 1e3);
    let r = rp_server::demo::run(cfg, scene.map(|p| p.as_path()), budget)
        .map_err(|e| runtime(anyhow::anyhow!(e)))?;
    out(rp_server::demo::render(&r).trim_end())
}

fn engine_and_scene(scene: &std::path::Path, args: &ServeArgs) -> Result<(Engine, Scene), Failure> {
    let cfg = args.config().map_err(usage)?;
    let ecfg = cfg.engine_config().map_err(|e| usage(e.into()))?;
    let engine = Engine::new(ecfg).map_err(|e| usage(e.into()))?;
    let s = Scene::read_json_file(scene)
        .with_context(|| scene.display().to_string())
        .map_err(usage)?;
    Ok((engine, s))
}

fn plan(scene: &std::path::Path, args: &ServeArgs) -> Result<(), Failure> {
    let (mut engine, s) = engine_and_scene(scene, args)?;
    let p = engine
        .plan_scene(&s, None)
        .map_err(|e| usage(anyhow::anyhow!("scene rejected: {e}")))?;
    out(&serde_json::to_string_pretty(&p).map_err(|e| runtime(e.into()))?)
}

fn explain(scene: &std::path::Path, dump: &PathBuf, args: &ServeArgs) -> Result<(), Failure> {
    let (mut engine, s) = engine_and_scene(scene, args)?;
    let (p, x) = engine
        .explain(&s)
        .map_err(|e| usage(anyhow::anyhow!("scene rejected: {e}")))?;
    let text = serde_json::to_string_pretty(&x).map_err(|e| runtime(e.into()))?;
    std::fs::write(dump, text)
        .with_context(|| dump.display().to_string())
        .map_err(runtime)?;
    out(&serde_json::to_string_pretty(&p).map_err(|e| runtime(e.into()))?)
}

/// Prints `text` and a newline to stdout; a closed pipe (`plannerd plan |
/// head`) ends the command quietly instead of panicking.
fn out(text: &str) -> Result<(), Failure> {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    match writeln!(o, "{text}").and_then(|_| o.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(runtime(e.into())),
    }
}

fn init_logging(filter: Option<&str>) {
    use tracing_subscriber::EnvFilter;
    let f = match filter {
        Some(f) => EnvFilter::new(f),
        None => EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")),
    };
    let _ = tracing_subscriber::fmt()
        .with_env_filter(f)
        .with_writer(std::io::stderr)
        .try_init();
    rp_client::init_iceoryx2_logging();
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.log.as_deref());
    let r = match &cli.cmd {
        Cmd::Serve(a) => serve(a),
        Cmd::Status {
            service,
            json,
            timeout_ms,
        } => status_cmd(service, *json, *timeout_ms),
        Cmd::Demo {
            scene,
            deadline_ms,
            serve,
        } => demo(scene.as_ref(), *deadline_ms, serve),
        Cmd::Plan { scene, serve } => plan(scene, serve),
        Cmd::Explain { scene, dump, serve } => explain(scene, dump, serve),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure(code, e)) => {
            eprintln!("plannerd: {e:#}");
            ExitCode::from(code)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn flags_override_the_file() {
        let cli = Cli::try_parse_from([
            "plannerd",
            "serve",
            "--service",
            "a/b",
            "--queue-depth",
            "7",
            "--spin",
        ])
        .unwrap();
        let Cmd::Serve(a) = cli.cmd else { panic!() };
        let c = a.config().unwrap();
        assert_eq!(
            (c.service.as_str(), c.queue_depth, c.spin),
            ("a/b", 7, true)
        );
    }
}
