#!/bin/sh
# Usage (from fuzz/): ./run.sh <target> <seconds> [extra libFuzzer flags]
# Runs the prebuilt binary in $FUZZ_BIN (default: cargo-fuzz's output) so that edits to core
# during a long run do not trigger rebuilds; one process, one job.
t=$1; secs=$2; shift 2
bin=${FUZZ_BIN:-${CARGO_TARGET_DIR:-target}/x86_64-unknown-linux-gnu/release}/$t
case $t in
  project|section) len=16384 ;;
  *) len=65536 ;;
esac
mkdir -p "corpus/$t" "artifacts/$t"
exec nice "$bin" -artifact_prefix="artifacts/$t/" -dict="dicts/$t.dict" -max_len=$len \
  -rss_limit_mb=2048 -timeout=10 -max_total_time="$secs" -print_final_stats=1 "$@" \
  "corpus/$t" "../tests/data/fuzz/$t"
