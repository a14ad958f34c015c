//! Shared helpers of the tests that talk to real ROS 2 (rclpy) peers.
#![allow(dead_code)] // each test binary uses a different subset

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The venv's Python, or a panic saying how to create it (never a silent skip).
pub fn venv_python() -> PathBuf {
    let root = repo_root();
    let python = root.join(".venv/bin/python");
    let msgs = root.join("tests/.build/msg-install");
    assert!(
        python.exists() && msgs.exists(),
        "the Python ROS 2 environment is missing: run `tests/support/setup_python_env.sh` first \
         (it creates .venv/ and builds msg/ into tests/.build/msg-install)"
    );
    python
}

/// A ROS_DOMAIN_ID private to this test process and test, in 1..=200.
pub fn domain_id(test_offset: u32) -> u32 {
    1 + (std::process::id()
        .wrapping_mul(13)
        .wrapping_add(test_offset * 37))
        % 200
}

/// The run-time environment of rclpy peers (mirrors tests/support/ros_env.sh)
/// plus loopback-only discovery on a private domain.
pub fn ros_env(cmd: &mut Command, domain: u32) {
    let root = repo_root();
    let venv = root.join(".venv");
    let install = root.join("tests/.build/msg-install");
    let join = |a: &Path, b: &Path| format!("{}:{}", a.display(), b.display());
    cmd.env("AMENT_PREFIX_PATH", join(&install, &venv))
        .env("LD_LIBRARY_PATH", install.join("lib"))
        .env("PYTHONPATH", install.join("lib/python3.11/site-packages"))
        .env("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("PYTHONUNBUFFERED", "1")
        .env_remove("ROS_LOCALHOST_ONLY");
}

/// A Python peer script from tests/peers/, with the ROS environment.
pub fn peer(script: &str, domain: u32) -> Command {
    let mut cmd = Command::new(venv_python());
    cmd.arg(repo_root().join("tests/peers").join(script));
    ros_env(&mut cmd, domain);
    cmd
}

/// Kills and reaps every child it holds when dropped, also when a test panics.
#[derive(Default)]
pub struct ProcessGuard {
    children: Vec<(String, Child)>,
}

impl ProcessGuard {
    pub fn spawn(&mut self, name: &str, cmd: &mut Command) -> usize {
        let child = cmd
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        self.children.push((name.to_string(), child));
        self.children.len() - 1
    }

    pub fn child(&mut self, index: usize) -> &mut Child {
        &mut self.children[index].1
    }

    /// Waits at most `timeout` for child `index` to exit; `None` if it is still running.
    pub fn wait_timeout(
        &mut self,
        index: usize,
        timeout: Duration,
    ) -> Option<std::process::ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Ok(Some(status)) = self.children[index].1.try_wait() {
                return Some(status);
            }
            if Instant::now() > deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for ProcessGuard {
    fn drop(&mut self) {
        for (_, child) in &mut self.children {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}
