#!/usr/bin/env bash
# Checks that every tracked .h/.cc is formatted by .clang-format (clang-format 14, Debian 12's) and
# that no comment runs past the column limit (scripts/refill_comments.py). Run by .ci/run.
#   scripts/check_format.sh          check; lists the files that differ and exits 1
#   scripts/check_format.sh --fix    formats them in place (comments refilled first)
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v clang-format-14 >/dev/null; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "[format] installing clang-format-14"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends clang-format-14 ||
    { $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
        $SUDO apt-get install -y -qq --no-install-recommends clang-format-14; }
fi
mapfile -t files < <(git ls-files '*.h' '*.cc')
if [ "${1:-}" = --fix ]; then
  /usr/bin/python3 scripts/refill_comments.py "${files[@]}"
  clang-format-14 -i "${files[@]}"
  exit 0
fi
status=0
/usr/bin/python3 scripts/refill_comments.py --check "${files[@]}" || status=1
bad=()
for f in "${files[@]}"; do
  clang-format-14 --dry-run -Werror "$f" >/dev/null 2>&1 || bad+=("$f")
done
if [ ${#bad[@]} -gt 0 ]; then
  printf '[format] not clang-formatted: %s\n' "${bad[@]}" >&2
  echo "[format] fix with: bash scripts/check_format.sh --fix" >&2
  status=1
fi
[ $status = 0 ] && echo "[format] ${#files[@]} files formatted"
exit $status
