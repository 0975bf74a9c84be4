#!/usr/bin/env bash
# Fuzzes with libFuzzer, each target for a bounded time (default 60 s), and prints the execution
# counts: the .oss loader (fuzz_rig_loader), the mesh-animation readers, OBJ, PC2, MDD, glTF, FBX and Collada
# (fuzz_input_readers), and the whole encoder on small decoded animations (fuzz_encoder).
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]. The targets run side by side, one per core, so
# the run takes about SECONDS per core's worth of targets. Builds with clang into build/fuzz; the libraries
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
# One target: its seed corpus, then libFuzzer for the bounded time; its summary goes to
# $dir/$target.summary. The targets run side by side, one per core, each on a core of its own.
fuzz_one() {
  local target="$1" corpus="$dir/corpus-$1" log="$dir/$1.log" scratch runs
  mkdir -p "$corpus"
  case "$target" in
    fuzz_rig_loader) "$dir/tests/fuzz/make_seed_corpus" "$corpus" >&2 ;;
    fuzz_input_readers) "$dir/tests/fuzz/make_seed_corpus" --inputs "$corpus" >&2 ;;
    fuzz_encoder) "$dir/tests/fuzz/make_seed_corpus" --encoder "$corpus" >&2 ;;
    *) echo "ossify fuzz: unknown target $target" >&2; return 2 ;;
  esac
  # The readers write each input to a scratch folder of their own under TMPDIR.
  scratch="$(mktemp -d)"
  if ! TMPDIR="$scratch" LSAN_OPTIONS="suppressions=$root/tests/lsan_suppressions.txt" "$dir/tests/fuzz/$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$dir/$target-" \
    "$corpus" >"$log" 2>&1; then
    tail -60 "$log" >&2
    rm -rf "$scratch"
    echo "ossify fuzz: $target failed, see $log" >"$dir/$target.summary"
    return 1
  fi
  rm -rf "$scratch"
  runs="$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$' || true)"
  echo "ossify fuzz: $target: ${runs:-?} executions in ${seconds} s, no crash ($(ls "$corpus" | wc -l) inputs in the corpus)" >"$dir/$target.summary"
}
cores="$(nproc 2>/dev/null || echo 2)"
for target in "${targets[@]}"; do
  rm -f "$dir/$target.summary"
  # At most one target per core at a time: each gets the whole of its bounded time on a core.
  while [ "$(jobs -rp | wc -l)" -ge "$cores" ]; do wait -n || true; done
  fuzz_one "$target" &
done
wait || true
# Each target's summary says how it went (a target that failed says so, one that died says nothing).
failed=0
for target in "${targets[@]}"; do
  if [ -f "$dir/$target.summary" ]; then
    cat "$dir/$target.summary"
    grep -q "no crash" "$dir/$target.summary" || failed=1
  else
    echo "ossify fuzz: $target left no summary" >&2
    failed=1
  fi
done
exit "$failed"
