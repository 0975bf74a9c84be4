#!/usr/bin/env bash
# Issue 7's NVIDIA check, prepared for the device tool (/work/.library/device): the GPU tests and
# the GPU skinning benchmark on an NVIDIA card, with the card's own copy bandwidth beside them.
# The device machine has no Debian packages and no network, so the binaries built here travel
# with the shared libraries they need.
#
#   scripts/device_gpu_check.sh pack [build-dir]   # here: fills .device/ (ignored through .git/info/exclude)
#   scripts/device_gpu_check.sh run                # there: run(command="bash scripts/device_gpu_check.sh run",
#                                                  #        carry=[".device"], timeout_s=420)
#
# `run` writes to $OUT (the tool's result folder; /tmp/ossify-device elsewhere): nvidia-smi.txt,
# gpu_tests.txt (test_runtime's GPU tests), gpu_bench.json (BM_SkinGpuCompute at 10k, 100k and 1M
# vertices, 4 influences, with and without read-back; bytes_per_second counts the 40 bytes per
# vertex of DESIGN.md §8's roofline) and copy.txt (a device-to-device copy through PyTorch, when
# the image has it: the card's practical bandwidth). It also runs here, on llvmpipe, as a check
# of the script itself.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dev="$root/.device"

case "${1:-}" in
  pack)
    build="${2:-$root/build/release}"
    for b in bench/bench_runtime tests/test_runtime; do
      [ -x "$build/$b" ] || { echo "device_gpu_check: $build/$b is missing; build first (scripts/build.sh)" >&2; exit 1; }
    done
    rm -rf "$dev"
    mkdir -p "$dev/bin" "$dev/lib" "$dev/glvnd" "$dev/data/gltf-CesiumMan"
    cp "$build/bench/bench_runtime" "$build/tests/test_runtime" "$dev/bin/"
    # Every shared library outside the C runtime, which the newer image there provides.
    for b in "$dev"/bin/*; do
      ldd "$b" | awk '/=> \// {print $3}'
    done | sort -u | grep -v -E '/(libc|libm|libgcc_s|libstdc\+\+|ld-linux[^/]*)\.so' | while read -r lib; do
      cp -L "$lib" "$dev/lib/"
    done
    # glvnd's dispatch libraries, used there only when the image has no libEGL.so.1 of its own
    # (the runtime opens libEGL and libGL with dlopen, so ldd does not list them).
    for lib in libEGL.so.1 libGLdispatch.so.0 libOpenGL.so.0 libGL.so.1 libGLX.so.0; do
      for d in /lib/x86_64-linux-gnu /usr/lib/x86_64-linux-gnu; do
        if [ -e "$d/$lib" ]; then cp -L "$d/$lib" "$dev/glvnd/"; break; fi
      done
    done
    cp "$root/samples/data/CesiumMan.glb" "$dev/data/gltf-CesiumMan/"
    exclude="$(git -C "$root" rev-parse --git-path info/exclude 2>/dev/null || true)"
    if [ -n "$exclude" ]; then
      case "$exclude" in /*) ;; *) exclude="$root/$exclude" ;; esac
      mkdir -p "$(dirname "$exclude")"
      grep -qsx '/.device/' "$exclude" || echo '/.device/' >>"$exclude"
    fi
    du -sh "$dev"
    ;;
  run)
    [ -d "$dev/bin" ] || { echo "device_gpu_check: no .device/; run 'scripts/device_gpu_check.sh pack' here and carry .device" >&2; exit 1; }
    out="${OUT:-/tmp/ossify-device}"
    mkdir -p "$out"
    export LD_LIBRARY_PATH="$dev/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1 '; then export LD_LIBRARY_PATH="$LD_LIBRARY_PATH:$dev/glvnd"; fi
    for f in /usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json /usr/share/glvnd/egl_vendor.d/10_nvidia.json; do
      if [ -f "$f" ]; then export __EGL_VENDOR_LIBRARY_FILENAMES="$f"; break; fi
    done
    (nvidia-smi || echo "no nvidia-smi") >"$out/nvidia-smi.txt" 2>&1
    OSSIFY_DATA_DIR="$dev/data" "$dev/bin/test_runtime" --gtest_filter='Gpu*' >"$out/gpu_tests.txt" 2>&1 || true
    "$dev/bin/bench_runtime" --benchmark_filter='BM_SkinGpuCompute' --benchmark_repetitions=3 \
      --benchmark_format=json >"$out/gpu_bench.json" 2>"$out/gpu_bench.err" || true
    python3 - >"$out/copy.txt" 2>&1 <<'EOF' || true
import time
try:
    import torch
except ImportError:
    print("no PyTorch here: no copy bandwidth measured")
    raise SystemExit
if not torch.cuda.is_available():
    print("PyTorch sees no CUDA device")
    raise SystemExit
n = 1 << 28  # 1 GiB of float32
a = torch.empty(n, device="cuda"); b = torch.empty_like(a)
for _ in range(3): b.copy_(a)
torch.cuda.synchronize(); t = time.perf_counter()
for _ in range(20): b.copy_(a)
torch.cuda.synchronize(); s = (time.perf_counter() - t) / 20
print(f"{torch.cuda.get_device_name(0)}: device-to-device copy {2 * 4 * n / s / 1e9:.0f} GB/s (bytes read + written)")
EOF
    grep -h -E '^\[  (PASSED|FAILED|SKIPPED) |GL_RENDERER|renderer' "$out/gpu_tests.txt" | head -20 || true
    python3 - "$out/gpu_bench.json" <<'EOF' || true
import json, sys
for b in json.load(open(sys.argv[1]))["benchmarks"]:
    if b.get("aggregate_name") == "median":
        print(f'{b["name"]}: {b["items_per_second"] / 1e6:.0f} M vertices/s, {b["bytes_per_second"] / 1e9:.1f} GB/s, {b.get("label", "")}')
EOF
    cat "$out/copy.txt"
    ;;
  *)
    echo "usage: scripts/device_gpu_check.sh pack [build-dir] | run" >&2
    exit 2
    ;;
esac
