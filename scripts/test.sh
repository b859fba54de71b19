#!/usr/bin/env bash
# The test command: installs the system packages the tests need (when missing), then runs
# fmt, clippy, the dependency-rule check and every test. CI (.ci/run) calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."

# Reuse one target directory outside the clone so repeat runs are incremental.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/screwsplit-target}"
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"

need=()
command -v prusa-slicer >/dev/null 2>&1 || need+=(prusa-slicer)
command -v admesh >/dev/null 2>&1 || need+=(admesh)
command -v Xvfb >/dev/null 2>&1 || need+=(xvfb)
# The editor's window under Xvfb: Mesa's software GL and the X libraries winit loads;
# Mesa's EGL for the renderer's off-screen tests.
for pkg in libgl1-mesa-dri libegl1 libegl-mesa0 libgl1 libxkbcommon-x11-0 libxcursor1 libxrandr2 libxi6 libx11-xcb1; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
# VR: the Khronos OpenXR loader, its core validation layer and hello_xr (the test runtime
# in xr-test-runtime/ is checked against them); Xorg with the dummy driver for hello_xr,
# whose GL window needs XF86VidMode (Xvfb lacks it).
for pkg in libopenxr-loader1 libopenxr-utils openxr-layer-corevalidation xserver-xorg-core xserver-xorg-video-dummy; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  echo "== installing ${need[*]} (apt-get)"
  SUDO=""
  [ "$(id -u)" = 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}"
fi

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets -- -D warnings
echo "== dependency rules"
scripts/check-deps.sh
echo "== cargo test"
cargo test --workspace
