#!/usr/bin/env bash
# Publish -> result latency of `fiber-ends node` at 15 fps with 1600x1200 mono8
# frames, measured by an rclpy peer; also the node's peak RSS (VmHWM).
#
# Usage: [METHOD=paper|graph] tests/bench/node_latency.sh [IMAGE.png] [-- extra node_latency.py args]
# Defaults: testdata/dry_straight_1600x1200.png when present, else a frame made
# by `fiber-ends synth --scenario dry_straight`; 300 frames, best-effort. Uses the release build, a private
# ROS_DOMAIN_ID and loopback-only discovery.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
"$root/tests/support/setup_python_env.sh"
# shellcheck source=../support/ros_env.sh
source "$root/tests/support/ros_env.sh"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 180) + 20 ))}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

image="${1:-$root/testdata/dry_straight_1600x1200.png}"
[[ $# -gt 0 ]] && shift
[[ "${1:-}" == "--" ]] && shift

# PROFILE=debug measures the debug build instead (much slower detection); NO_BUILD=1 skips
# the build.
profile="${PROFILE:-release}"
if [[ -n "${NO_BUILD:-}" ]]; then
    : # NO_BUILD=1: measure the binary already in target/ (e.g. the one `cargo test --release` built)
elif [[ "$profile" == release ]]; then
    (cd "$root" && cargo build --release --quiet)
else
    (cd "$root" && cargo build --quiet)
fi
bin="$root/target/$profile/fiber-ends"

work="$(mktemp -d)"
if [[ ! -f "$image" ]]; then
    "$bin" synth --scenario dry_straight --n 1 --name frame --out "$work" >/dev/null
    image="$work/frame.png"
fi
node_pid=""
cleanup() {
    if [[ -n "$node_pid" ]]; then kill "$node_pid" 2>/dev/null || true; wait "$node_pid" 2>/dev/null || true; fi
    rm -rf "$work"
}
trap cleanup EXIT

# Raw mono8 bytes of the image.
python - "$image" "$work/frame.raw" <<'PY'
import os, sys
src, out = sys.argv[1], sys.argv[2]
w, h = 1600, 1200
if os.path.exists(src):
    import zlib, struct
    # Minimal PNG reader for 8-bit grayscale, non-interlaced (what the testdata uses).
    data = open(src, "rb").read()
    pos, idat, hdr = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            hdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    w, h, depth, color = hdr[0], hdr[1], hdr[2], hdr[3]
    assert depth == 8 and color == 0, "expected an 8-bit grayscale PNG"
    raw = zlib.decompress(idat)
    rows, prev, i = [], bytearray(w), 0
    for _ in range(h):
        f = raw[i]; line = bytearray(raw[i + 1:i + 1 + w]); i += 1 + w
        for x in range(w):
            a = line[x - 1] if x else 0; b = prev[x]; c = prev[x - 1] if x else 0
            if f == 1: line[x] = (line[x] + a) & 255
            elif f == 2: line[x] = (line[x] + b) & 255
            elif f == 3: line[x] = (line[x] + (a + b) // 2) & 255
            elif f == 4:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line)); prev = line
    open(out, "wb").write(b"".join(rows))
else:
    sys.exit(f"{src}: no such image")
print(f"{w}x{h}", file=sys.stderr)
PY

method_args=()
[[ -n "${METHOD:-}" ]] && method_args=(-p "detector.method:=$METHOD")
"$bin" node --ros-args --log-level warn "${method_args[@]}" 2>"$work/node.log" &
node_pid=$!

python "$root/tests/bench/node_latency.py" --image "$work/frame.raw" "$@" | tee "$work/summary.json"
peak_kb="$(awk '/VmHWM/ {print $2}' "/proc/$node_pid/status")"
echo "node peak RSS (VmHWM): $((peak_kb / 1024)) MiB ($profile build, method ${METHOD:-default}, $(nproc) cores)"
echo "load: $(uptime)"
echo "node log (warnings and errors):"
sed -n '1,20p' "$work/node.log"
