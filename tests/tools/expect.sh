# Helpers of the command-line tests (sourced): `fail MESSAGE` exits 1 with it; `expect_code CODE
# COMMAND...` runs the command with its stdout in $work/out and stderr in $work/err and fails unless
# it exits with CODE. The sourcing script sets `work` (a temporary folder).
fail() { echo "FAIL: $*" >&2; exit 1; }
expect_code() {
  local want=$1 got=0
  shift
  "$@" > "$work/out" 2> "$work/err" || got=$?
  [ "$got" = "$want" ] || fail "exit $got (want $want): $* -- $(head -c 400 "$work/err")"
}
