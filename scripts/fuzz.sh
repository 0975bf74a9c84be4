#!/usr/bin/env bash
# Fuzzes the .oss loader with libFuzzer for a bounded time (default 60 s) and prints the execution
# count. Usage: scripts/fuzz.sh [SECONDS]. Builds with clang into build/fuzz; ossify_rig and the
# target are compiled with -fsanitize=fuzzer-no-link,address,undefined so that coverage reaches
# the decoders and meshoptimizer calls.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
seconds="${1:-60}"
dir="$root/build/fuzz"
"$root/scripts/setup.sh"
cmake -S "$root" -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DOSSIFY_BUILD_TESTS=OFF -DOSSIFY_BUILD_BENCH=OFF -DOSSIFY_BUILD_FUZZ=ON >/dev/null
cmake --build "$dir" -j "$(nproc 2>/dev/null || echo 2)" --target fuzz_rig_loader make_seed_corpus >&2
corpus="$dir/corpus"
mkdir -p "$corpus"
"$dir/tests/fuzz/make_seed_corpus" "$corpus" >&2
log="$dir/fuzz.log"
"$dir/tests/fuzz/fuzz_rig_loader" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
  "$corpus" >"$log" 2>&1 || { tail -50 "$log" >&2; echo "ossify fuzz: the loader failed, see $log" >&2; exit 1; }
runs="$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || true)"
echo "ossify fuzz: ${runs:-?} executions in ${seconds} s, no crash ($(ls "$corpus" | wc -l) inputs in the corpus)"
