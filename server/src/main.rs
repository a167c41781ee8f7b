//! `plannerd`: the reactive planner daemon and its tools.
//!
//! Exit codes: 0 success, 1 runtime failure, 2 bad usage or configuration,
//! 3 no daemon found (`status`).

use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use rp_planner::Engine;
use rp_proto::Scene;
mod demo;

use rp_server::{status, Daemon, ServerConfig, ServerError};
use std::path::{Path, PathBuf};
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
        /// How long to wait for a sample, ms. A running daemon hands its
        /// latest sample to a new reader within 0.1 s, whatever its
        /// `status_period_ms`.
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
        engine: EngineArgs,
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
        engine: EngineArgs,
    },
}

/// The engine's settings (all that `plan` and `explain` use); each flag
/// overrides the TOML file's key of the same name.
#[derive(Args, Default)]
struct EngineArgs {
    /// TOML configuration file (`plan` / `explain` use its `threads`,
    /// `weights_file` and `[params]`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Engine worker threads.
    #[arg(long)]
    threads: Option<usize>,
    /// Unary weights JSON file (`weights_file`; built-in weights when unset).
    #[arg(long)]
    weights: Option<PathBuf>,
}

/// Configuration flags of the daemon; each overrides the TOML file's key of
/// the same name. Shown defaults are `ServerConfig::default()`'s.
#[derive(Args, Default)]
struct ServeArgs {
    #[command(flatten)]
    engine: EngineArgs,
    /// Base service name.
    #[arg(long)]
    service: Option<String>,
    /// Cap on planning time per request (from the start of planning), ms.
    #[arg(long)]
    budget_ms: Option<f64>,
    /// Deadline safety margin, µs.
    #[arg(long)]
    margin_us: Option<u64>,
    /// Maximum client ports.
    #[arg(long)]
    max_clients: Option<usize>,
    /// Maximum in-flight requests per client.
    #[arg(long)]
    max_requests_per_client: Option<usize>,
    /// EDF queue slots.
    #[arg(long)]
    queue_depth: Option<usize>,
    /// Busy-poll instead of sleeping (lowest latency, costs a core).
    #[arg(long, overrides_with = "no_spin")]
    spin: bool,
    /// Sleep on the request listener (overrides `spin = true` in the file).
    #[arg(long, overrides_with = "spin")]
    no_spin: bool,
    /// Answer every request as echo, without planning.
    #[arg(long, overrides_with = "no_echo")]
    echo: bool,
    /// Plan requests (overrides `echo = true` in the file).
    #[arg(long, overrides_with = "echo")]
    no_echo: bool,
    /// Status publish period, ms.
    #[arg(long)]
    status_period_ms: Option<u64>,
    /// Summary log period, s; 0 = off.
    #[arg(long)]
    summary_secs: Option<u64>,
    /// On SIGTERM/SIGINT, in-flight requests are planned with deadline <= now + grace, ms.
    #[arg(long)]
    shutdown_grace_ms: Option<u64>,
    /// Record every accepted snapshot in this directory (snapshot streams for `planner-train join`) [default: off].
    #[arg(long)]
    record: Option<PathBuf>,
}

/// `Some(true)` for `--flag`, `Some(false)` for `--no-flag`, else `None`
/// (the last of the two given wins: clap's `overrides_with`).
fn flag(on: bool, off: bool) -> Option<bool> {
    match (on, off) {
        (true, _) => Some(true),
        (_, true) => Some(false),
        _ => None,
    }
}

impl EngineArgs {
    /// The file (or the defaults) with these flags applied, unchecked.
    fn apply(&self) -> Result<ServerConfig, ServerError> {
        let mut c = match &self.config {
            Some(p) => ServerConfig::from_file(p)?,
            None => ServerConfig::default(),
        };
        if let Some(t) = self.threads {
            c.threads = t;
        }
        if let Some(w) = &self.weights {
            c.weights_file = Some(w.clone());
        }
        Ok(c)
    }

    /// The engine built from the file and these flags.
    fn engine(&self) -> Result<Engine, ServerError> {
        let c = self.apply()?;
        c.check()?;
        Ok(c.build_engine()?)
    }
}

impl ServeArgs {
    fn config(&self) -> Result<ServerConfig, ServerError> {
        let mut c = self.engine.apply()?;
        macro_rules! set {
            ($($f:ident),*) => {$( if let Some(v) = &self.$f { c.$f = v.clone(); } )*};
        }
        set!(
            service,
            budget_ms,
            margin_us,
            max_clients,
            max_requests_per_client,
            queue_depth,
            status_period_ms,
            summary_secs,
            shutdown_grace_ms
        );
        if let Some(v) = flag(self.spin, self.no_spin) {
            c.spin = v;
        }
        if let Some(v) = flag(self.echo, self.no_echo) {
            c.echo = v;
        }
        if let Some(d) = &self.record {
            c.record_dir = Some(d.clone());
        }
        c.check()?;
        Ok(c)
    }
}

/// The command line with every configuration flag's help ending in
/// `[default: V]`, V taken from `ServerConfig::default()` (the one source
/// of the defaults; `--weights` is the key `weights_file`).
fn command() -> clap::Command {
    let defaults = toml::Table::try_from(ServerConfig::default()).expect("defaults serialise");
    let mut cmd = Cli::command();
    for sub in ["serve", "demo", "plan", "explain"] {
        cmd = cmd.mut_subcommand(sub, |mut c| {
            let ids: Vec<String> = c.get_arguments().map(|a| a.get_id().to_string()).collect();
            for id in ids {
                let key = if id == "weights" { "weights_file" } else { &id };
                let shown = match defaults.get(key) {
                    Some(toml::Value::String(s)) => s.clone(),
                    Some(toml::Value::Float(f)) => f.to_string(),
                    Some(toml::Value::Table(_)) | None => continue,
                    Some(v) => v.to_string(),
                };
                c = c.mut_arg(&id, |a| {
                    let help = a.get_help().map(|h| h.to_string()).unwrap_or_default();
                    a.help(format!("{help} [default: {shown}]"))
                });
            }
            c
        });
    }
    cmd
}

fn serve(args: &ServeArgs) -> Result<(), ServerError> {
    let mut d = Daemon::new(args.config()?)?;
    d.run()
}

fn status_cmd(service: &str, json: bool, timeout_ms: u64) -> Result<(), ServerError> {
    match status::read_status(service, Duration::from_millis(timeout_ms)) {
        Ok(s) if json => out(&serde_json::to_string_pretty(&s).expect("status serialises")),
        Ok(s) => out(&status::render(&s)),
        Err(e @ (status::StatusError::NoDaemon | status::StatusError::NoSample)) => {
            Err(ServerError::NoDaemon {
                service: service.to_string(),
                problem: e,
            })
        }
        Err(e) => Err(ServerError::ipc("status subscriber", e)),
    }
}

fn demo(scene: Option<&PathBuf>, deadline_ms: f64, args: &ServeArgs) -> Result<(), ServerError> {
    let cfg = args.config()?;
    if !(deadline_ms.is_finite() && deadline_ms > 0.0) {
        return Err(ServerError::Usage(format!(
            "--deadline-ms {deadline_ms} is out of range: must be > 0"
        )));
    }
    let deadline = Duration::from_secs_f64(deadline_ms / 1e3);
    let r = demo::run(cfg, scene.map(|p| p.as_path()), deadline)?;
    out(demo::render(&r).trim_end())
}

fn read_scene(scene: &Path) -> Result<Scene, ServerError> {
    Scene::read_json_file(scene).map_err(|e| ServerError::Scene {
        path: scene.display().to_string(),
        problem: e.to_string(),
    })
}

fn plan(scene: &Path, args: &EngineArgs) -> Result<(), ServerError> {
    let mut engine = args.engine()?;
    let s = read_scene(scene)?;
    let p = engine
        .plan_scene(&s, None)
        .map_err(ServerError::SceneRejected)?;
    out(&serde_json::to_string_pretty(&p).expect("plans serialise"))
}

fn explain(scene: &Path, dump: &Path, args: &EngineArgs) -> Result<(), ServerError> {
    let mut engine = args.engine()?;
    let s = read_scene(scene)?;
    let (p, x) = engine.explain(&s).map_err(ServerError::SceneRejected)?;
    let text = serde_json::to_string_pretty(&x).expect("explanations serialise");
    std::fs::write(dump, text).map_err(|source| ServerError::Output {
        path: dump.display().to_string(),
        source,
    })?;
    out(&serde_json::to_string_pretty(&p).expect("plans serialise"))
}

/// Prints `text` and a newline to stdout; a closed pipe (`plannerd plan |
/// head`) ends the command quietly instead of panicking.
fn out(text: &str) -> Result<(), ServerError> {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    match writeln!(o, "{text}").and_then(|_| o.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(source) => Err(ServerError::Output {
            path: "-".into(),
            source,
        }),
    }
}

/// Whether log lines get colour: only when stderr is a terminal and
/// `NO_COLOR` is unset or empty (<https://no-color.org>), so log files
/// and pipes hold plain text.
fn log_colour() -> bool {
    use std::io::IsTerminal;
    let no_color = std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty());
    !no_color && std::io::stderr().is_terminal()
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
        .with_ansi(log_colour())
        .try_init();
    rp_client::init_iceoryx2_logging();
}

fn main() -> ExitCode {
    let cli = Cli::from_arg_matches(&command().get_matches()).unwrap_or_else(|e| e.exit());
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
        Cmd::Plan { scene, engine } => plan(scene, engine),
        Cmd::Explain {
            scene,
            dump,
            engine,
        } => explain(scene, dump, engine),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Also for a signal during start-up (exit 0): say why nothing
            // was served.
            eprintln!("plannerd: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        let m = command().try_get_matches_from(args)?;
        Cli::from_arg_matches(&m)
    }

    fn serve_config(args: &[&str]) -> ServerConfig {
        let Cmd::Serve(a) = parse(args).unwrap().cmd else {
            panic!("not serve")
        };
        a.config().unwrap()
    }

    #[test]
    fn cli_is_consistent() {
        command().debug_assert();
    }

    #[test]
    fn flags_override_the_file() {
        let c = serve_config(&[
            "plannerd",
            "serve",
            "--service",
            "a/b",
            "--queue-depth",
            "7",
            "--spin",
        ]);
        assert_eq!(
            (c.service.as_str(), c.queue_depth, c.spin),
            ("a/b", 7, true)
        );
    }

    #[test]
    fn negation_flags_override_the_file_and_each_other() {
        let dir = std::env::temp_dir().join(format!("plannerd-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("on.toml");
        std::fs::write(&file, "spin = true\necho = true\n").unwrap();
        let f = file.to_str().unwrap();
        let c = serve_config(&["plannerd", "serve", "--config", f]);
        assert!(c.spin && c.echo);
        let c = serve_config(&["plannerd", "serve", "--config", f, "--no-spin", "--no-echo"]);
        assert!(!c.spin && !c.echo);
        // The last of --spin / --no-spin wins.
        let c = serve_config(&["plannerd", "serve", "--no-spin", "--spin"]);
        assert!(c.spin);
        let c = serve_config(&["plannerd", "serve", "--config", f, "--spin", "--no-spin"]);
        assert!(!c.spin);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unset_flags_leave_the_defaults() {
        assert_eq!(
            serve_config(&["plannerd", "serve"]),
            ServerConfig::default()
        );
    }

    #[test]
    fn help_shows_the_defaults_of_server_config() {
        let d = ServerConfig::default();
        let mut cmd = command();
        let serve = cmd.find_subcommand_mut("serve").unwrap();
        let help = serve.render_help().to_string();
        for shown in [
            format!("[default: {}]", d.budget_ms),
            format!("[default: {}]", d.threads),
            format!("[default: {}]", d.queue_depth),
            format!("[default: {}]", d.service),
            format!("[default: {}]", d.shutdown_grace_ms),
        ] {
            assert!(help.contains(&shown), "{shown} missing in:\n{help}");
        }
    }

    #[test]
    fn plan_and_explain_take_only_engine_options() {
        for sub in ["plan", "explain"] {
            let mut args = vec!["plannerd", sub, "--scene", "x.json"];
            if sub == "explain" {
                args.extend(["--dump", "y.json"]);
            }
            let mut ok = args.clone();
            ok.extend([
                "--threads",
                "2",
                "--weights",
                "w.json",
                "--config",
                "c.toml",
            ]);
            assert!(parse(&ok).is_ok(), "{sub}");
            for flag in ["--queue-depth", "--budget-ms", "--service", "--max-clients"] {
                let mut bad = args.clone();
                bad.extend([flag, "3"]);
                assert!(parse(&bad).is_err(), "{sub} accepts {flag}");
            }
            let mut bad = args.clone();
            bad.push("--spin");
            assert!(parse(&bad).is_err(), "{sub} accepts --spin");
        }
    }
}
