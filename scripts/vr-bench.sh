#!/usr/bin/env bash
# VR frame pacing while the document host computes: the release editor enters VR through
# the real Khronos loader and our test runtime (xr-test-runtime, release build) on MODEL,
# replays the recorded session (aim at the arm, pull the trigger: the host cuts), and
# prints the headset's frame intervals (median, p99, max) while the host was busy, beside
# the same before the cut (the baseline, same run) and the runtime's display period, and
# the desktop's frame intervals over the same busy stretch.
# Usage: scripts/vr-bench.sh [MODEL (default @demo:1, 110k triangles)] [EYE_WxH (640x640)]
# Needs Xvfb, Mesa, libopenxr-loader1 and jq (scripts/test.sh installs the first three).
set -euo pipefail
cd "$(dirname "$0")/.."
model=${1:-@demo:1}
eye=${2:-640x640}
ew=${eye%x*} eh=${eye#*x}
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$HOME/.cache/screwsplit-target}
cargo build --release -q -p screwsplit-app -p screwsplit-xr-test-runtime
bin=$CARGO_TARGET_DIR/release/screwsplit
lib=$CARGO_TARGET_DIR/release/libscrewsplit_xr_test_runtime.so
work=$(mktemp -d)
n=97
Xvfb ":$n" -screen 0 1280x800x24 -nolisten tcp >/dev/null 2>&1 &
xvfb=$!
trap 'kill $xvfb 2>/dev/null || true; rm -rf "$work"' EXIT
for _ in $(seq 100); do [ -e "/tmp/.X11-unix/X$n" ] && break; sleep 0.05; done
jq -n --arg lib "$lib" \
  '{file_format_version: "1.0.0", runtime: {name: "screwsplit test runtime", library_path: $lib}}' \
  >"$work/runtime.json"
jq -n --argjson w "$ew" --argjson h "$eh" --arg trace "$PWD/tests/data/vr/session-grab-cut-undo-redo-leave.json" \
  '{eye_size: [$w, $h], profile: "oculus/touch_controller", trace: $trace}' >"$work/settings.json"
mkdir -p "$work/data"
# The leading busy frames (opening the model) are not counted for the desktop.
# Frame 200 of the trace pulls the trigger; 'wait' returns when the host is idle again.
DISPLAY=":$n" LIBGL_ALWAYS_SOFTWARE=1 SCREWSPLIT_TRACE_FRAMES=1 SCREWSPLIT_DATA_DIR="$work/data" \
  XR_RUNTIME_JSON="$work/runtime.json" SCREWSPLIT_XR_RUNTIME_CONFIG="$work/settings.json" \
  SCREWSPLIT_SCRIPT="frames:5;vr:enter;vrframes:130;dump:before;vrframes:215;wait;frames:3;dump:after;vr:leave;vrend;quit" \
  SCREWSPLIT_SCRIPT_OUT="$work" timeout 600 "$bin" "$model" 2>"$work/log" >/dev/null || true
if [ ! -s "$work/after.json" ]; then
  echo "the VR run did not finish; its log:" >&2
  tail -30 "$work/log" >&2
  exit 1
fi
stats='def q(p): sort | if length == 0 then "none" else .[((length - 1) * p | floor)] * 10 | round / 10 end;
  "median \(q(0.5)) ms, p99 \(q(0.99)) ms, max \(q(1.0)) ms over \(length) frames"'
echo "model $model, eye ${ew}x${eh} per eye, runtime period $(jq '.vr.period_ms * 100 | round / 100' "$work/after.json") ms"
echo "cuts made: $(jq .cuts "$work/after.json"), errors: $(jq -c .errors "$work/after.json")"
echo "VR before the cut (host idle): $(jq -r ".vr.frame_intervals_ms[10:] | $stats" "$work/before.json")"
echo "VR while the host computed:    $(jq -r ".vr.busy_frame_intervals_ms | $stats" "$work/after.json")"
echo "the host was busy for $(jq '.vr.busy_frame_intervals_ms | add // 0 | round' "$work/after.json") ms of headset time; a stalled headset would show one interval that long"
echo "desktop while the host computed: $(awk '/^idle frame/ { seen = 1 } /^busy frame/ && seen { print $(NF-1) }' "$work/log" | jq -s -r "$stats")"
echo "desktop slowest busy interval: $(jq .max_busy_interval_ms "$work/after.json") ms"
