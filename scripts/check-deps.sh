#!/usr/bin/env bash
# Architecture invariants checked on the real dependency graph (as rerun does):
# core depends on no UI, windowing, GL or XR crate; the renderer on no UI, window or XR
# crate; vr never depends on app; one glow.
set -euo pipefail
cd "$(dirname "$0")/.."
fail=0
bad=$(cargo tree -p screwsplit-core -e normal --prefix none 2>/dev/null \
  | grep -E '^(egui|eframe|egui_glow|three-d|winit|glutin|openxr|rfd|glow) ' | sort -u || true)
if [ -n "$bad" ]; then echo "core depends on UI/GL/XR crates: $bad"; fail=1; fi
bad=$(cargo tree -p screwsplit-render -e normal --prefix none 2>/dev/null \
  | grep -E '^(egui|eframe|egui_glow|winit|openxr|rfd|screwsplit-app|screwsplit-vr) ' | sort -u || true)
if [ -n "$bad" ]; then echo "the renderer depends on UI/window/XR crates: $bad"; fail=1; fi
if cargo tree -p screwsplit-vr -e normal --prefix none 2>/dev/null | grep -q '^screwsplit-app '; then
  echo "vr depends on app"; fail=1
fi
n=$(grep -c '^name = "glow"$' Cargo.lock || true)
if [ "$n" -gt 1 ]; then echo "Cargo.lock has $n versions of glow"; fail=1; fi
if cargo tree -d -i glow 2>/dev/null | grep -q '^glow v'; then
  echo "two glow versions in the graph (cargo tree -d -i glow): three-d and eframe must share one"; fail=1
fi
[ $fail = 0 ] && echo "dependency rules hold"
exit $fail
