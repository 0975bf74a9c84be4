#!/usr/bin/env bash
# Runs every command of the README's ```sh blocks (the two commands, scripts/demo.sh and
# scripts/test.sh, excepted: CI runs them) in a scratch folder where build/release/tools/ossify is
# the CLI under test and samples/ is the repository's, so the README cannot go stale.
# Usage: readme_commands.sh REPO_ROOT OSSIFY_CLI SCRATCH_DIR
set -euo pipefail
root="$1"; cli="$2"; scratch="$3"
rm -rf "$scratch" && mkdir -p "$scratch/build/release/tools"
ln -s "$cli" "$scratch/build/release/tools/ossify"
ln -s "$root/samples" "$scratch/samples"
mapfile -t commands < <(python3 - "$root/README.md" <<'PY'
import sys
block = None
for line in open(sys.argv[1], encoding="utf-8"):
    s = line.rstrip("\n")
    if block is None:
        if s.startswith("```"):
            block = s[3:].strip()
        continue
    if s.startswith("```"):
        block = None
        continue
    if block == "sh" and s.strip() and not s.lstrip().startswith("#"):
        if "scripts/demo.sh" in s or "scripts/test.sh" in s:
            continue
        print(s)
PY
)
[ ${#commands[@]} -ge 3 ] || { echo "README: expected at least 3 commands in its sh blocks, found ${#commands[@]}" >&2; exit 1; }
cd "$scratch"
for c in "${commands[@]}"; do
  echo "+ $c"
  bash -euo pipefail -c "$c" >/dev/null || { echo "README command failed: $c" >&2; exit 1; }
done
echo "${#commands[@]} README commands ran"
