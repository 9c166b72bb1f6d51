//! A private network namespace for every test that starts DDS (DESIGN §8): `lo` up, multicast
//! routed to it, nothing else. The test re-runs itself (by its exact name) under `unshare`, and
//! the body runs in that child, which checks first that `lo` is its only interface.

use std::ffi::OsStr;
use std::process::Command;

pub type TestResult = Result<(), Box<dyn std::error::Error>>;

/// Set in the re-run test process once it is inside the namespace.
pub const IN_NETNS_ENV: &str = "DOVSG_TEST_IN_NETNS";
/// Brings up `lo` and routes multicast (SPDP discovery) to it, then runs the command.
pub const NETNS_SCRIPT: &str =
    r#"ip link set lo up && ip route add 224.0.0.0/4 dev lo && exec "$@""#;

/// True in the child that runs inside the namespace.
pub fn inside() -> bool {
    std::env::var_os(IN_NETNS_ENV).is_some()
}

/// Runs `body` inside a private network namespace. Outside one, it re-runs the test
/// `test_name` of module `module` (pass `module_path!()`) under `unshare`, with `env` added,
/// and checks that the child ran it and passed.
pub fn in_netns(
    module: &str,
    test_name: &str,
    env: &[(&str, &OsStr)],
    body: impl FnOnce() -> TestResult,
) -> TestResult {
    // libtest names a test by its path below the crate root: `ros_dds::name`.
    let module = module.split_once("::").map_or("", |(_, m)| m);
    let test_name = &format!("{module}::{test_name}");
    if inside() {
        only_loopback()?;
        return body();
    }
    let flags = unshare_flags().ok_or(
        "cannot create a network namespace (`unshare -n` and `unshare -rn` both failed); \
         DDS tests never run outside one",
    )?;
    let mut cmd = Command::new("unshare");
    cmd.args(flags)
        .args(["sh", "-c", NETNS_SCRIPT, "sh"])
        .arg(std::env::current_exe()?)
        .args(["--exact", test_name, "--nocapture", "--test-threads=1"])
        .env(IN_NETNS_ENV, "1");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output()?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    print!("{stdout}");
    eprint!("{}", String::from_utf8_lossy(&out.stderr));
    if !out.status.success() {
        return Err(format!("{test_name} failed inside the namespace: {}", out.status).into());
    }
    // `--exact` with a wrong name runs nothing and still exits 0.
    if !stdout.contains("test result: ok. 1 passed") {
        return Err(format!("{test_name} did not run inside the namespace").into());
    }
    Ok(())
}

/// `unshare` flags that work here: a plain network namespace as root, else one inside a user
/// namespace (unprivileged).
pub fn unshare_flags() -> Option<&'static [&'static str]> {
    [&["-n"][..], &["-r", "-n"][..]].into_iter().find(|flags| {
        Command::new("unshare")
            .args(*flags)
            .arg("true")
            .status()
            .is_ok_and(|s| s.success())
    })
}

/// Refuses to start DDS unless `lo` is the only interface of this process's namespace
/// (`/proc/net/dev` is per namespace; `/sys/class/net` is not, without a remount).
pub fn only_loopback() -> TestResult {
    let dev = std::fs::read_to_string("/proc/net/dev")?;
    let interfaces: Vec<&str> = dev
        .lines()
        .skip(2)
        .filter_map(|line| line.split(':').next())
        .map(str::trim)
        .collect();
    if interfaces != ["lo"] {
        return Err(format!("not in a loopback-only namespace: interfaces {interfaces:?}").into());
    }
    Ok(())
}

/// A `dovsg` child process (on ROS domain `domain`, logs at warn) that is killed if the test
/// ends before it is waited for.
pub struct Process(Option<std::process::Child>);

impl Process {
    pub fn spawn(domain: u16, args: &[&str]) -> std::io::Result<Self> {
        std::process::Command::new(env!("CARGO_BIN_EXE_dovsg"))
            .args(["--log", "warn"])
            .args(args)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .map(|c| Process(Some(c)))
    }

    pub fn signal(&self, name: &str) -> TestResult {
        let pid = self.0.as_ref().ok_or("process already waited for")?.id();
        let ok = Command::new("kill")
            .args([format!("-{name}"), pid.to_string()])
            .status()?
            .success();
        if ok {
            Ok(())
        } else {
            Err(format!("kill -{name} {pid} failed").into())
        }
    }

    pub fn running(&mut self) -> Result<bool, std::io::Error> {
        match self.0.as_mut() {
            Some(c) => Ok(c.try_wait()?.is_none()),
            None => Ok(false),
        }
    }

    /// Waits for the exit (killing the process after `limit`).
    pub fn finish(
        &mut self,
        limit: std::time::Duration,
    ) -> Result<std::process::Output, Box<dyn std::error::Error>> {
        let deadline = std::time::Instant::now() + limit;
        while self.running()? {
            if std::time::Instant::now() > deadline {
                self.signal("KILL")?;
                return Err(format!("process still running after {limit:?}").into());
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let child = self.0.take().ok_or("process already waited for")?;
        Ok(child.wait_with_output()?)
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
