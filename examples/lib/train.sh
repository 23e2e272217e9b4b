# Sourced by the resumable example pipelines (examples/hapt/pipeline.sh,
# examples/narrator/acceptance.sh). They set `bin` (the narrated binary) and `dir` (the
# run folder, where times.log collects every step's wall time and peak memory).

timed() { /usr/bin/time -f "$1: %e s wall, %M kB max RSS" -a -o "$dir/times.log" "${@:2}"; }

# A training: fresh into an empty folder, resumed from its checkpoint, skipped when done
# (its report.json is written last).
train() {
  local run="$1" what="$2"
  shift 2
  [ -f "$run/report.json" ] && return 0
  if [ -d "$run" ]; then
    timed "$what (resumed)" "$bin" -q train "$@" --out "$run" --resume
  else
    timed "$what" "$bin" -q train "$@" --out "$run"
  fi
}
