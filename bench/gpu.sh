#!/usr/bin/env bash
# Per-stage GPU times of the crowd frame for 20,000, 100,000 and 1,000,000 instances of the default
# plaza, with the CPU backend's times for the same frames beside them.
#
#   bench/gpu.sh [CROWD_BIN]
#
# Runs a prebuilt `crowd` binary (default: target/release/crowd, else `crowd` on PATH): no Rust
# toolchain, no network. Every GPU figure is printed with the adapter's name. Figures from a software
# adapter (lavapipe/llvmpipe, device type Cpu) are correctness runs, never GPU performance; the
# script says so beside them.
#
# Environment (all optional):
#   SIZES="20000 100000 1000000"  instance counts
#   LOD=screen:1                  LOD policy (crowd render --lod)
#   BUDGET=2000000                frame vertex budget (--budget; "none" for no budget)
#   WIDTH=1280 HEIGHT=720         image size
#   TIMEOUT=100                   seconds allowed per crowd run (each size runs GPU then CPU)
#   WGPU_BACKEND, WGPU_ADAPTER_NAME  choose the adapter (wgpu's own variables)
#
# Each GPU figure is the GPU time between the timestamps around its stage's pass, for the second
# frame rendered (the first compiles the pipelines); "-" where the adapter has no timestamps. The
# CPU figures are wall-clock milliseconds of crowd-cpu's stages on this machine's cores. The GPU
# raster figure is crowd render's headless draw with the exact raster (each fragment recomputes the
# CPU's barycentrics and writes its depth, which costs the early depth test): an upper bound of an
# app's draw with GpuCrowdConfig::exact_raster off.
set -u
BIN="${1:-}"
if [ -z "$BIN" ]; then
  here="$(cd "$(dirname "$0")/.." && pwd)"
  if [ -x "$here/target/release/crowd" ]; then BIN="$here/target/release/crowd"; else BIN="$(command -v crowd || true)"; fi
fi
if [ -z "$BIN" ] || [ ! -x "$BIN" ]; then
  echo "bench/gpu.sh: no crowd binary (pass its path, or build one: cargo build --release)" >&2
  exit 2
fi
SIZES="${SIZES:-20000 100000 1000000}"
LOD="${LOD:-screen:1}"
BUDGET="${BUDGET:-2000000}"
WIDTH="${WIDTH:-1280}"
HEIGHT="${HEIGHT:-720}"
TIMEOUT="${TIMEOUT:-100}"
if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "${XDG_RUNTIME_DIR:-}" ]; then
  export XDG_RUNTIME_DIR="$(mktemp -d)"
  chmod 700 "$XDG_RUNTIME_DIR"
fi
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
budget_args=()
if [ "$BUDGET" != "none" ]; then budget_args=(--budget "$BUDGET"); fi

# The value of "key": in the pretty JSON on stdin ("-" for null or absent). Top-level keys and the
# keys of the "ms" object only, which is all this script reads.
field() {
  awk -v key="\"$1\":" -v sect="${2:-}" '
    /^  "ms": \{/ { in_ms = 1; next }
    in_ms && /^  \}/ { in_ms = 0 }
    {
      # Depth by indentation: 2 spaces at the top level, 4 inside "ms" (other objects are skipped).
      match($0, /^ */); depth = RLENGTH
      line = $0; sub(/^ +/, "", line)
      if (index(line, key) == 1 && depth == (sect == "ms" ? 4 : 2) && ((sect == "ms") == (in_ms == 1))) {
        v = substr(line, length(key) + 1); sub(/^ +/, "", v); sub(/,$/, "", v); gsub(/"/, "", v)
        print (v == "null" ? "-" : v); exit
      }
    }'
}

run() { # backend size -> json file (empty on failure)
  local backend="$1" n="$2" out="$work/$1-$2.json"
  # The CPU's occlusion and triangle culling have no GPU counterpart yet: off, so both do the same work.
  local extra=()
  [ "$backend" = cpu ] && extra=(--occlusion off)
  if ! timeout "$TIMEOUT" "$BIN" render --backend "$backend" --instances "$n" --lod "$LOD" \
      "${budget_args[@]}" "${extra[@]}" --width "$WIDTH" --height "$HEIGHT" --out "$work/$1-$2.png" --json \
      >"$out" 2>"$work/$1-$2.err"; then
    echo "  $backend run for $n instances failed or took over ${TIMEOUT}s: $(tail -n 1 "$work/$1-$2.err")" >&2
    : >"$out"
  fi
  echo "$out"
}

fmt() { # a number with 3 decimals, or "-"
  case "$1" in -|"") printf '%s' "-" ;; *) printf '%.3f' "$1" ;; esac
}

start=$(date +%s)
echo "crowd frame, per-stage times: $BIN"
echo "scene: default plaza, --lod $LOD ${budget_args[*]:-(no budget)}, ${WIDTH}x${HEIGHT}"
echo "cpu: $(nproc 2>/dev/null || echo '?') cores, $(uname -m) (crowd render --occlusion off: the same work as the GPU)"
adapter_printed=""
for n in $SIZES; do
  g="$(run gpu "$n")"
  c="$(run cpu "$n")"
  if [ -s "$g" ] && [ -z "$adapter_printed" ]; then
    adapter="$(field adapter <"$g")"
    software="$(field software_adapter <"$g")"
    echo "adapter: $adapter"
    if [ "$software" = "true" ]; then
      echo "NOTE: a software adapter (runs on the CPU): these GPU figures are correctness runs, not GPU performance."
    fi
    adapter_printed=1
  fi
  echo
  gv="-"; [ -s "$g" ] && gv="$(field visible <"$g") visible, $(field vertices <"$g") vertices, $(field triangles <"$g") triangles, overflow $(field overflow <"$g")"
  cv="-"; [ -s "$c" ] && cv="$(field visible <"$c") visible, $(field vertices <"$c") vertices, $(field triangles <"$c") triangles"
  echo "$n instances"
  echo "  gpu frame: $gv"
  echo "  cpu frame: $cv"
  printf '  %-9s %12s %12s\n' stage "gpu ms" "cpu ms"
  for s in cull select allocate generate skin raster total; do
    gm="-"; cm="-"
    [ -s "$g" ] && gm="$(field "$s" ms <"$g")"
    [ -s "$c" ] && cm="$(field "$s" ms <"$c")"
    printf '  %-9s %12s %12s\n' "$s" "$(fmt "$gm")" "$(fmt "$cm")"
  done
  if [ -s "$g" ]; then
    printf '  gpu wall-clock of the frame (submit to readback): %s ms\n' "$(fmt "$(awk '/"frame":/ {gsub(/[^0-9.]/, "", $2); print $2; exit}' "$g")")"
  fi
done
echo
echo "took $(( $(date +%s) - start )) s"
