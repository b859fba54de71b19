#!/usr/bin/env bash
# Measures the editor's frame intervals around one command, as the user sees them: starts
# BINARY on MODEL in a virtual X display (Xvfb + Mesa), runs STEP (a SCREWSPLIT_SCRIPT
# step such as `rename:root=bear` or `printer:1000,1000,1000`) and prints the longest
# the command's time as the UI saw it (its busy frames) and the intervals of the frames
# that draw its result, beside the idle frames before it.
# Usage: scripts/frame-after-command.sh BINARY MODEL STEP [DISPLAY_NUMBER]
set -euo pipefail
bin=$1 model=$2 step=$3 n=${4:-91}
Xvfb ":$n" -screen 0 1280x800x24 -nolisten tcp >/dev/null 2>&1 &
xvfb=$!
trap 'kill $xvfb 2>/dev/null || true' EXIT
for _ in $(seq 100); do [ -e "/tmp/.X11-unix/X$n" ] && break; sleep 0.05; done
log=$(mktemp)
data=$(mktemp -d)
DISPLAY=":$n" LIBGL_ALWAYS_SOFTWARE=1 SCREWSPLIT_TRACE_FRAMES=1 SCREWSPLIT_DATA_DIR="$data" \
  SCREWSPLIT_SCRIPT="frames:40;touch:before;$step;wait;frames:40;quit" SCREWSPLIT_SCRIPT_OUT="$data" \
  "$bin" "$model" 2>"$log" >/dev/null || true
# Frames are printed as "idle|busy frame: ui X ms, interval Y ms"; the command's job makes
# the busy ones; the first frame after them draws its result.
awk '
  /frame: ui/ { n++; kind[n]=$1; iv[n]=$(NF-1)+0 }
  END {
    fb=0; lb=0
    for (i=1;i<=n;i++) if (kind[i]=="busy") { if (!fb) fb=i; lb=i }
    m=0; for (i=fb-11;i<fb-1;i++) if (i>0) { s[++m]=iv[i] }
    asort(s); med=s[int((m+1)/2)]
    busy=0; for (i=fb;i<=lb;i++) busy+=iv[i]
    printf "idle frame before: median %.1f ms; command (busy frames): %.1f ms; first frame after: %.1f ms, second: %.1f ms\n", med, busy, iv[lb+1], iv[lb+2]
  }
' "$log"
rm -rf "$log" "$data"
