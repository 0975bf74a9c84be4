#!/usr/bin/env bash
# Fuzzes with libFuzzer, each target for a bounded time (default 60 s), and prints the execution
# counts: the .oss loader (fuzz_rig_loader), the mesh-animation readers, OBJ, PC2, MDD, glTF, FBX and Collada
# (fuzz_input_readers), and the whole encoder on small decoded animations (fuzz_encoder).
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]. Builds with clang into build/fuzz; the libraries
# and the targets are compiled with -fsanitize=fuzzer-no-link,address,undefined so that coverage
# reaches the decoders, the meshoptimizer calls, tinygltf and the encoder's stages.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
seconds="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(fuzz_rig_loader fuzz_input_readers fuzz_encoder)
dir="$root/build/fuzz"
"$root/scripts/setup.sh"
cmake -S "$root" -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DOSSIFY_BUILD_TESTS=OFF -DOSSIFY_BUILD_BENCH=OFF -DOSSIFY_BUILD_FUZZ=ON >/dev/null
cmake --build "$dir" -j "$(nproc 2>/dev/null || echo 2)" --target "${targets[@]}" make_seed_corpus >&2
for target in "${targets[@]}"; do
  corpus="$dir/corpus-$target"
  mkdir -p "$corpus"
  case "$target" in
    fuzz_rig_loader) "$dir/tests/fuzz/make_seed_corpus" "$corpus" >&2 ;;
    fuzz_input_readers) "$dir/tests/fuzz/make_seed_corpus" --inputs "$corpus" >&2 ;;
    fuzz_encoder) "$dir/tests/fuzz/make_seed_corpus" --encoder "$corpus" >&2 ;;
    *) echo "ossify fuzz: unknown target $target" >&2; exit 2 ;;
  esac
  log="$dir/$target.log"
  # The readers write each input to a scratch folder of their own under TMPDIR.
  scratch="$(mktemp -d)"
  TMPDIR="$scratch" LSAN_OPTIONS="suppressions=$root/tests/lsan_suppressions.txt" "$dir/tests/fuzz/$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$dir/$target-" \
    "$corpus" >"$log" 2>&1 || { tail -60 "$log" >&2; rm -rf "$scratch"; echo "ossify fuzz: $target failed, see $log" >&2; exit 1; }
  rm -rf "$scratch"
  runs="$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$' || true)"
  echo "ossify fuzz: $target: ${runs:-?} executions in ${seconds} s, no crash ($(ls "$corpus" | wc -l) inputs in the corpus)"
done
