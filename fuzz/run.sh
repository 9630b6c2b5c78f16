#!/usr/bin/env bash
# Runs one fuzz target: fuzz/run.sh TARGET SECONDS [libFuzzer flags…]. Seeds: the
# committed corpus (fuzz/corpus/TARGET, made by seeds.py) and, when present, the shared
# meshes (../shared/data or $SHAPESHIFT_DATA; read, never copied into the corpus). New
# inputs go to a scratch folder; a crash, a timeout (> 1 s) or an allocation past 1 GB
# (RSS) fails the run.
set -euo pipefail
cd "$(dirname "$0")/.."
target=$1 secs=$2
shift 2
data=${SHAPESHIFT_DATA:-../shared/data}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
seeds=(fuzz/corpus/"$target")
if [ -d "$data" ]; then
    mkdir -p "$work/shared"
    case $target in
        import_obj) find "$data" -name '*.obj' -size -200k -exec cp {} "$work/shared/" \; ;;
        import_gltf) find "$data" \( -name '*.glb' -o -name '*.gltf' \) -size -400k \
            -exec sh -c 'for f; do { printf "\000"; cat "$f"; } > "$0/$(basename "$f")"; done' "$work/shared" {} + ;;
    esac
    seeds+=("$work/shared")
fi
mkdir -p "$work/new"
cargo +nightly fuzz run "$target" -s none -O "$work/new" "${seeds[@]}" -- \
    -max_total_time="$secs" -timeout=1 -rss_limit_mb=1024 -max_len=1048576 \
    -print_final_stats=1 "$@"
