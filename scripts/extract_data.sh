#!/usr/bin/env bash
# Usage: extract_data.sh DEST [DEFAULT_DATA_DIR]
# Extracts the archived datasets of $OSSIFY_DATA_DIR (else DEFAULT_DATA_DIR) into DEST, inside the
# build tree: the data folder itself is read-only. Does nothing, successfully, when there is no data
# folder. Re-extracts an archive only when it is newer than its stamp.
set -euo pipefail
dst="$1"; src="${OSSIFY_DATA_DIR:-${2:-}}"
[ -d "$src" ] || { echo "no data folder at $src: data tests will skip"; exit 0; }
mkdir -p "$dst"
for archive in "$src"/*/*.tar.xz "$src"/*/*.tgz; do
  [ -e "$archive" ] || continue
  name="$(basename "$archive")"
  case "$name" in *-ssd-reference*) sub="ssd-reference/${name%%.*}";; *) sub="";; esac
  stamp="$dst/.${name}.stamp"
  [ -f "$stamp" ] && [ "$stamp" -nt "$archive" ] && continue
  mkdir -p "$dst/$sub"
  case "$name" in
    *.tar.xz) tar -xJf "$archive" -C "$dst/$sub" ;;
    *.tgz) tar -xzf "$archive" -C "$dst/$sub" ;;
  esac
  touch "$stamp"
done
echo "data extracted to $dst"
