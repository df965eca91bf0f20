#!/usr/bin/env bash
# Runs the libFuzzer targets of a `fuzz` preset build for a bounded time each.
#
#   tests/fuzz/run_fuzzers.sh [-b BUILD_DIR] [-t SECONDS] [-j PARALLEL] [TARGET...]
#
# Defaults: build/fuzz, 600 s per target, 2 targets at a time, every target. Each target runs
# niced, in fork mode (it goes on after a crash, collecting every finding), with its
# dictionary from tests/fuzz/dict/ and its seeds from tests/fuzz/regress/<target>/; the growing
# corpus lives in BUILD_DIR/fuzz-corpus/<target>/, findings (crash-*, oom-*, timeout-*) in
# BUILD_DIR/fuzz-artifacts/<target>/, the log in BUILD_DIR/fuzz-logs/<target>.log. A summary
# line per target (executions, findings) is printed at the end.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
build="$here/../../build/fuzz"
seconds=600
parallel=2
while getopts "b:t:j:" o; do
  case $o in
    b) build=$OPTARG ;;
    t) seconds=$OPTARG ;;
    j) parallel=$OPTARG ;;
    *) echo "usage: $0 [-b BUILD_DIR] [-t SECONDS] [-j PARALLEL] [TARGET...]" >&2; exit 2 ;;
  esac
done
shift $((OPTIND - 1))
targets=("$@")
if ((${#targets[@]} == 0)); then
  targets=(nifti mgh inr metaimage nrrd png ply obj off vtk_legacy vtp freesurfer gifti)
fi
bin="$build/tests/fuzz"
for t in "${targets[@]}"; do
  if [[ ! -x "$bin/${t}_fuzz" ]]; then
    echo "run_fuzzers: error: $bin/${t}_fuzz not built (cmake --preset fuzz && cmake --build --preset fuzz)" >&2
    exit 1
  fi
done
mkdir -p "$build/fuzz-corpus" "$build/fuzz-artifacts" "$build/fuzz-logs"

run_one() {
  local t=$1 max_len=4096
  case $t in gifti | vtp | vtk_legacy | ply | obj | off | nrrd | metaimage) max_len=16384 ;; esac
  local dict=()
  [[ -f "$here/dict/$t.dict" ]] && dict=(-dict="$here/dict/$t.dict")
  mkdir -p "$build/fuzz-corpus/$t" "$build/fuzz-artifacts/$t"
  nice -n 19 "$bin/${t}_fuzz" -fork=1 -ignore_crashes=1 -ignore_ooms=1 -ignore_timeouts=1 \
    -max_total_time="$seconds" -max_len="$max_len" -rss_limit_mb=2048 -malloc_limit_mb=1024 \
    -timeout=10 -print_final_stats=1 "${dict[@]}" \
    -artifact_prefix="$build/fuzz-artifacts/$t/" \
    "$build/fuzz-corpus/$t" "$here/regress/$t" >"$build/fuzz-logs/$t.log" 2>&1 || true
}

running=0
for t in "${targets[@]}"; do
  run_one "$t" &
  running=$((running + 1))
  if ((running >= parallel)); then
    wait -n || true
    running=$((running - 1))
  fi
done
wait || true

printf '%-12s %12s %8s %s\n' target executions findings "(crash/oom/timeout)"
for t in "${targets[@]}"; do
  log="$build/fuzz-logs/$t.log"
  execs=$(grep -oE '^#[0-9]+' "$log" | tail -1 | tr -d '#' || true)
  n_crash=$(find "$build/fuzz-artifacts/$t" -name 'crash-*' | wc -l)
  n_oom=$(find "$build/fuzz-artifacts/$t" -name 'oom-*' | wc -l)
  n_to=$(find "$build/fuzz-artifacts/$t" -name 'timeout-*' | wc -l)
  printf '%-12s %12s %8s %s\n' "$t" "${execs:-?}" $((n_crash + n_oom + n_to)) "($n_crash/$n_oom/$n_to)"
done
