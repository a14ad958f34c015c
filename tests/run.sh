#!/usr/bin/env bash
# The whole test suite on a fresh machine: installs what the tests need
# (Python venv with the ROS 2 wheels and rosbags, the fiber_ends_msgs
# package built against them), checks style and the API docs' links, then
# runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo >/dev/null; then
    echo "cargo not found: install the Rust toolchain first" >&2
    exit 1
fi

# A fresh clone needs about 1.5 GB of disk (venv 0.4, target 0.9); say how much
# there is, so a full disk shows up in the log before the compiler's own error.
df -h . | tail -n 1 | awk '{print "disk free at " $6 ": " $4}'

bash tests/support/setup_python_env.sh

cargo fmt --check
cargo clippy --release --all-targets -- -D warnings
# Broken links in the documentation fail too: in the public API (where a link to
# a private item is broken as well), and with the private items documented.
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --quiet
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --document-private-items --quiet
cargo test --release
