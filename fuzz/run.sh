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
    # Each target's input layout: an OBJ as is; a glTF behind its option byte; a glb
    # as an HTTP upload body ([POST][/v1/sessions][model/gltf-binary] + empty query).
    glbs=$(find "$data" \( -name '*.glb' -o -name '*.gltf' \) -size -1000k)
    case $target in
        import_obj) find "$data" -name '*reference.obj' -size -1300k -exec cp {} "$work/shared/" \; ;;
        import_gltf) for f in $glbs; do { printf '\000'; cat "$f"; } > "$work/shared/$(basename "$f")"; done ;;
        http) for f in $glbs; do { printf '\001\000\003\n'; cat "$f"; } > "$work/shared/$(basename "$f")"; done ;;
    esac
    seeds+=("$work/shared")
fi
mkdir -p "$work/new"
cargo +nightly fuzz run "$target" -s none -O "$work/new" "${seeds[@]}" -- \
    -max_total_time="$secs" -timeout=1 -rss_limit_mb=1024 -max_len=1300000 \
    -print_final_stats=1 "$@"
