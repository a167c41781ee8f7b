//! Locating sibling binaries, pinning to cores, and stopping children:
//! every child a test or bench starts is held by a [`ChildGuard`], which
//! always reaps it.

use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// The directory of the running executable (`target/<profile>`; for test
/// and bench executables in `deps/`, its parent).
pub fn exe_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    let mut dir = exe.parent().map(|p| p.to_path_buf()).unwrap_or_default();
    if dir.ends_with("deps") {
        dir.pop();
    }
    dir
}

/// Path of binary `name` of package `package`: `$<NAME>_BIN` if set, else
/// next to the running executable. When it is missing there and we run
/// under cargo (`$CARGO` set), it is built first with
/// `cargo build --release -p PACKAGE --bin NAME` (nothing happens if it is
/// up to date). Fails with a message saying how to build it.
pub fn locate_bin(name: &str, package: &str) -> Result<PathBuf, String> {
    let var = format!("{}_BIN", name.to_uppercase().replace('-', "_"));
    if let Some(p) = std::env::var_os(&var) {
        return Ok(PathBuf::from(p));
    }
    let p = exe_dir().join(name);
    if !p.exists() {
        if let Some(cargo) = std::env::var_os("CARGO") {
            let st = Command::new(cargo)
                .args(["build", "--release", "-p", package, "--bin", name])
                .status()
                .map_err(|e| format!("cargo build {name}: {e}"))?;
            if !st.success() {
                return Err(format!("cargo build -p {package} --bin {name} failed"));
            }
        }
    }
    if p.exists() {
        Ok(p)
    } else {
        Err(format!(
            "{} not found: run `cargo build --release -p {package} --bin {name}` or set {var}",
            p.display()
        ))
    }
}

/// Pins the calling thread (and threads it spawns later) to `cpus`.
/// Returns false if the kernel refused (e.g. fewer cores).
pub fn pin_self(cpus: &[usize]) -> bool {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET write inside it and
    // sched_setaffinity reads it; pid 0 is the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        for &c in cpus {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

/// Number of CPUs this process may run on.
pub fn available_cpus() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// Gives the calling thread SCHED_FIFO at `prio` (threads it spawns later
/// inherit it). False if not permitted.
pub fn set_fifo(prio: i32) -> bool {
    let p = libc::sched_param {
        sched_priority: prio,
    };
    // SAFETY: plain syscall wrapper on the calling thread with a valid param.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) == 0 }
}

/// A command running `bin ARGS` under `taskset -c CPUS` (if `taskset` is
/// present; otherwise unpinned), with `rt`: under `chrt -f 10` (SCHED_FIFO,
/// so other load on the machine cannot preempt it); iceoryx2 quiet and
/// stdout discarded.
pub fn pinned_command(cpus: &str, bin: &std::path::Path, rt: bool) -> Command {
    let taskset = ["/usr/bin/taskset", "/bin/taskset"]
        .into_iter()
        .find(|p| std::path::Path::new(p).exists());
    let mut c = match (taskset, rt) {
        (Some(t), true) => {
            let mut c = Command::new("chrt");
            c.args(["-f", "10"]).arg(t).arg("-c").arg(cpus).arg(bin);
            c
        }
        (Some(t), false) => {
            let mut c = Command::new(t);
            c.arg("-c").arg(cpus).arg(bin);
            c
        }
        (None, true) => {
            let mut c = Command::new("chrt");
            c.args(["-f", "10"]).arg(bin);
            c
        }
        (None, false) => Command::new(bin),
    };
    c.env(
        "IOX2_LOG_LEVEL",
        std::env::var("IOX2_LOG_LEVEL").unwrap_or_else(|_| "Error".into()),
    )
    .env("RUST_LOG", "warn")
    .stdin(std::process::Stdio::null())
    .stdout(std::process::Stdio::null());
    c
}

/// Starts `plannerd serve --service SERVICE ARGS...` under
/// [`pinned_command`] and waits (up to 30 s) until a client with `options`
/// gets an echo back; returns the guarded process and that client.
pub fn start_plannerd(
    bin: &std::path::Path,
    cpus: &str,
    rt: bool,
    service: &str,
    args: &[&str],
    options: rp_client::ClientOptions,
) -> Result<(ChildGuard, rp_client::PlannerClient), String> {
    let mut cmd = pinned_command(cpus, bin, rt);
    cmd.args(["serve", "--service", service]).args(args);
    let mut server = ChildGuard::new(cmd.spawn().map_err(|e| format!("plannerd: {e}"))?);
    let start = Instant::now();
    loop {
        match rp_client::PlannerClient::connect_with(service, options) {
            Ok(c) if c.echo(Duration::from_millis(500)).is_ok() => return Ok((server, c)),
            _ if start.elapsed() > Duration::from_secs(30) || !server.running() => {
                return Err(format!("plannerd on {service} did not come up"))
            }
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// A child process that is stopped (SIGTERM, then SIGKILL after a grace
/// period) and reaped when dropped.
pub struct ChildGuard {
    child: Option<Child>,
}

impl ChildGuard {
    /// Guards `child`.
    pub fn new(child: Child) -> Self {
        ChildGuard { child: Some(child) }
    }

    /// A guard holding no process yet.
    pub fn empty() -> Self {
        ChildGuard { child: None }
    }

    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map(|c| c.id()).unwrap_or(0)
    }

    /// True while the process runs.
    pub fn running(&mut self) -> bool {
        matches!(self.child.as_mut().map(|c| c.try_wait()), Some(Ok(None)))
    }

    /// True once the guard holds no process (stopped, killed or reaped).
    pub fn is_empty(&self) -> bool {
        self.child.is_none()
    }

    /// Sends signal `sig` to the process (if any); false when it failed.
    pub fn signal(&self, sig: i32) -> bool {
        let Some(c) = &self.child else {
            return false;
        };
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(c.id() as i32, sig) == 0 }
    }

    /// Waits up to `timeout` for the process to exit and reaps it; `None`
    /// (and the process still guarded) if it is still running then.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let c = self.child.as_mut()?;
        let start = Instant::now();
        loop {
            if let Ok(Some(st)) = c.try_wait() {
                self.child = None;
                return Some(st);
            }
            if start.elapsed() > timeout {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// SIGKILL at once and reap.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// SIGTERM, wait up to 5 s, then SIGKILL; always reaps.
    pub fn stop(&mut self) {
        if self.signal(libc::SIGTERM) && self.wait_exit(Duration::from_secs(5)).is_some() {
            return;
        }
        self.kill();
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        self.stop();
    }
}
