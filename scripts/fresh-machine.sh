#!/usr/bin/env bash
# The README's two commands on a fresh Debian 12 machine, so that a missing install step
# fails here rather than on a new user's machine:
#   1. debootstrap a minimal bookworm root with only python3, python3-venv, git and
#      ca-certificates (what a new user has);
#   2. clone the repository's committed HEAD into it (/root/vsreplay);
#   3. inside it (chroot, empty environment): command one exactly,
#        bash scripts/setup.sh && .venv/bin/vsreplay demo
#      then command two on the smoke subset, `bash scripts/test.sh -m smoke`, which must
#      run exactly the expected number of smoke tests, all passing (test.sh turns
#      "no tests collected" into success, so the count is checked from a JUnit report);
#   4. print each phase's wall time and remove the root.
# Everything the commands write (.venv, datasets/out, pip's and numba's caches) stays in
# the root: the host checkout is only read, by `git clone`.
#
# Usage (as root): bash scripts/fresh-machine.sh [REPOSITORY]
#   REPOSITORY   what to clone (a path or URL; default: the checkout this script is in).
#                Only committed work is tested: commit to a scratch clone to try changes.
# Environment:
#   FRESH_KEEP=1          keep the root (and its mounts undone) for debugging
#   FRESH_DIR=/tmp        where the root's folder is made (needs FRESH_MIN_FREE_GB free)
#   FRESH_MIN_FREE_GB=6   measured: the root takes about 3 GB after the smoke tests
#   FRESH_FULL=1          also run the whole suite (`bash scripts/test.sh`) in the root
#   FRESH_SMOKE_EXPECTED  number of smoke tests (default: counted in the clone's tests/)
#   FRESH_MIRROR          Debian mirror (default http://deb.debian.org/debian)
#   FRESH_HOST_CA=0       do not give the root the host's extra CA certificates (below)
# Exit status: 0 if every phase passed; otherwise 1, the last line saying which failed.
set -uo pipefail

say() { printf 'fresh-machine: %s\n' "$*" >&2; }
trapped=0  # once the clean-up trap is set, it prints the one-line reason last
failed_phase=
die() {
  failed_phase="$*"
  [ "$trapped" = 1 ] || say "FAILED: $*"
  exit 1
}
now() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN {printf "%.1f", b - a}'; }
t_start=$(now)

here=$(cd "$(dirname "$0")/.." && pwd)
SRC=${1:-$here}
KEEP=${FRESH_KEEP:-0}
PARENT=${FRESH_DIR:-/tmp}
MIN_FREE_GB=${FRESH_MIN_FREE_GB:-6}
MIRROR=${FRESH_MIRROR:-http://deb.debian.org/debian}
CHROOT_PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin

[ "$(id -u)" -eq 0 ] || die "needs root (debootstrap, mount, chroot)"
for tool in git chroot mount umount df; do
  command -v "$tool" >/dev/null 2>&1 || die "host tool '$tool' not found"
done
if ! command -v debootstrap >/dev/null 2>&1; then
  # a tool of the host that runs the check, not of the machine under test
  say "installing debootstrap on the host"
  { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap \
      >/dev/null 2>&1 || { apt-get update -qq >/dev/null 2>&1 &&
      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      debootstrap >/dev/null 2>&1; }; } || die "cannot install debootstrap on the host"
fi
git ls-remote "$SRC" HEAD >/dev/null 2>&1 || die "$SRC: not a git repository with a HEAD"
if [ -d "$SRC/.git" ] && [ -n "$(git -C "$SRC" status --porcelain --untracked-files=no)" ]; then
  say "note: $SRC has uncommitted changes; only its committed HEAD is tested"
fi

mkdir -p "$PARENT" || die "cannot create $PARENT"
free_kb=$(df -Pk "$PARENT" | awk 'NR == 2 {print $4}')
if [ -z "$free_kb" ] || [ "$free_kb" -lt $((MIN_FREE_GB * 1024 * 1024)) ]; then
  die "$PARENT has $((${free_kb:-0} / 1024)) MiB free; the fresh root needs ${MIN_FREE_GB} GiB" \
      "(FRESH_DIR=another place, or FRESH_MIN_FREE_GB)"
fi
WORK=$(mktemp -d "$PARENT/vsreplay-fresh.XXXXXX") || die "cannot create a folder in $PARENT"
ROOT=$WORK/root
LOGS=$WORK/logs
mkdir -p "$LOGS"

# ---------------------------------------------------------------- clean-up, every exit path
mounted=()      # mount points in the order they were mounted
child=          # the running chroot (its own process group)
phases=()       # "name seconds status" of each phase run
root_mb=        # disk the root took, measured before it is removed
running=        # "name start" of the phase under way, for the report of an interrupted run

report() {
  local line name secs status
  if [ -n "$running" ]; then
    phases+=("${running% *} $(secs "${running##* }" "$(now)") interrupted")
    running=
  fi
  [ "${#phases[@]}" -gt 0 ] || return 0
  say "phase timings (wall, s):"
  for line in "${phases[@]}"; do
    read -r name secs status <<<"$line"
    printf 'fresh-machine:   %-14s %8s  %s\n' "$name" "$secs" "$status" >&2
  done
  printf 'fresh-machine:   %-14s %8s\n' total "$(secs "$t_start" "$(now)")" >&2
  [ -z "$root_mb" ] || say "the root took $root_mb MiB of disk"
}

stop_root_processes() {
  # the chroot's process group, then anything else still running inside the root
  if [ -n "$child" ]; then
    kill -TERM -- "-$child" 2>/dev/null
    sleep 1
    kill -KILL -- "-$child" 2>/dev/null
    wait "$child" 2>/dev/null
    child=
  fi
  local p r
  for p in /proc/[0-9]*; do
    r=$(readlink "$p/root" 2>/dev/null) || continue
    case $r in "$ROOT" | "$ROOT"/*) kill -KILL "${p#/proc/}" 2>/dev/null ;; esac
  done
}

unmount_all() {
  local i m ok=0
  for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do
    m=${mounted[i]}
    umount "$m" 2>/dev/null || umount -l "$m" 2>/dev/null || { say "cannot unmount $m"; ok=1; }
  done
  mounted=()
  return $ok
}

cleanup() {
  local rc=$?
  trap - EXIT INT TERM
  stop_root_processes
  [ -d "$ROOT" ] && root_mb=$(du -smx "$ROOT" 2>/dev/null | cut -f1)
  unmount_all
  if [ -n "$(awk -v r="$ROOT/" 'index($2, r) == 1' /proc/mounts)" ]; then
    say "something is still mounted under $ROOT: not removing it"
  elif [ "$KEEP" = 1 ]; then
    say "kept the root: $ROOT (remove it with: rm -rf --one-file-system $WORK)"
  elif [ "$rc" -eq 0 ]; then
    rm -rf --one-file-system "$WORK"
  else
    rm -rf --one-file-system "$ROOT"
    say "logs kept in $LOGS"
  fi
  report
  if [ "$rc" -eq 0 ]; then
    say "passed"
  else
    say "FAILED: ${failed_phase:-exit status $rc}"
  fi
  exit "$rc"
}
trap cleanup EXIT
trap 'failed_phase="${failed_phase:-interrupted (SIGINT)}"; exit 130' INT
trap 'failed_phase="${failed_phase:-terminated (SIGTERM)}"; exit 143' TERM
trapped=1

fail_phase() {  # name log reason...
  failed_phase="$1: ${*:3}"
  [ -f "$2" ] && { say "last lines of $2:"; tail -n 25 "$2" >&2; }
  exit 1
}

# A command in a session of its own, in the background, so that a signal reaches the
# trap at once (not after the command) and the clean-up can stop its whole group.
run_logged() {  # log command...
  local log=$1 rc
  shift
  setsid --wait "$@" >"$log" 2>&1 </dev/null &
  child=$!
  wait "$child"
  rc=$?
  child=
  return $rc
}
# inside the root: an empty environment, as for a new user's login shell
in_root() {  # log command...
  local log=$1
  shift
  run_logged "$log" chroot "$ROOT" env -i PATH="$CHROOT_PATH" HOME=/root LANG=C.UTF-8 "$@"
}

# ------------------------------------------------------------------------------ debootstrap
say "debootstrap bookworm into $ROOT"
t0=$(now) running="debootstrap $t0"
run_logged "$LOGS/debootstrap.log" debootstrap --variant=minbase \
  --include=python3,python3-venv,git,ca-certificates bookworm "$ROOT" "$MIRROR"
rc=$?
running= phases+=("debootstrap $(secs "$t0" "$(now)") $([ $rc -eq 0 ] && echo ok || echo FAILED)")
[ $rc -eq 0 ] || fail_phase debootstrap "$LOGS/debootstrap.log" "debootstrap exited $rc"

mount_in_root() {  # target mount-arguments...
  local target=$ROOT$1
  shift
  mount "$@" "$target" || die "cannot mount $target"
  mounted+=("$target")
}
mount_in_root /proc -t proc proc
mount_in_root /dev --bind /dev
mount_in_root /dev/pts --bind /dev/pts
mount_in_root /dev/shm -t tmpfs -o size=2g,mode=1777 tmpfs  # the root's own, not the host's
mount_in_root /sys -t sysfs -o ro sysfs


# Network trust: where this host reaches the internet through a TLS-intercepting proxy, its
# CA bundle holds certificates that Debian's does not; without them pip cannot reach PyPI.
# They are the network's, not the project's: give them to the root the way an
# administrator would (/usr/local/share/ca-certificates), and say so.
if [ "${FRESH_HOST_CA:-1}" != 0 ] && [ -f /etc/ssl/certs/ca-certificates.crt ]; then
  n=$(python3 - /etc/ssl/certs/ca-certificates.crt "$ROOT" <<'EOF'
import re
import sys
from pathlib import Path

pem = re.compile(r"-----BEGIN CERTIFICATE-----.+?-----END CERTIFICATE-----", re.S)
root = Path(sys.argv[2])
have = set(pem.findall((root / "etc/ssl/certs/ca-certificates.crt").read_text()))
extra = [c for c in pem.findall(Path(sys.argv[1]).read_text()) if c not in have]
for i, cert in enumerate(extra):
    (root / f"usr/local/share/ca-certificates/host-{i}.crt").write_text(cert + "\n")
print(len(extra))
EOF
) || die "cannot read the host's CA certificates (FRESH_HOST_CA=0 to skip)"
  if [ "$n" -gt 0 ]; then
    say "the host trusts $n CA certificate(s) that Debian does not (its network's proxy):" \
        "adding them to the root (FRESH_HOST_CA=0 not to)"
    in_root "$LOGS/ca.log" update-ca-certificates || fail_phase ca "$LOGS/ca.log" \
      "update-ca-certificates failed in the root"
  fi
fi

# ------------------------------------------------------------------------------- the clone
git clone --quiet --no-hardlinks "$SRC" "$ROOT/root/vsreplay" >"$LOGS/clone.log" 2>&1 ||
  fail_phase clone "$LOGS/clone.log" "git clone $SRC failed"
say "cloned $SRC at $(git -C "$ROOT/root/vsreplay" log -1 --format='%h %s' | cut -c1-70)"

# --------------------------------------------------------------- command one, then command two
# Command one runs exactly as the README has it; bash's trace (to a file of the root's
# /tmp) stamps when each of its two commands starts, which splits setup from demo.
t0=$(now) running="setup+demo $t0"
in_root "$LOGS/command-one.log" bash -c 'cd /root/vsreplay && exec 9>/tmp/fresh-trace &&
  BASH_XTRACEFD=9 && PS4="+ \$EPOCHREALTIME " && set -x &&
  bash scripts/setup.sh && .venv/bin/vsreplay demo'
rc=$?
t1=$(now) running=
trace=$ROOT/tmp/fresh-trace
t_setup=$(awk '$3 == "bash" && $4 == "scripts/setup.sh" {print $2; exit}' "$trace" 2>/dev/null)
t_demo=$(awk '$3 == ".venv/bin/vsreplay" && $4 == "demo" {print $2; exit}' "$trace" 2>/dev/null)
if [ -n "$t_demo" ]; then
  phases+=("setup $(secs "${t_setup:-$t0}" "$t_demo") ok")
  phases+=("demo $(secs "$t_demo" "$t1") $([ $rc -eq 0 ] && echo ok || echo FAILED)")
  [ $rc -eq 0 ] || fail_phase demo "$LOGS/command-one.log" ".venv/bin/vsreplay demo exited $rc"
else
  phases+=("setup $(secs "${t_setup:-$t0}" "$t1") FAILED")
  reason=$(grep -m1 '^setup: .*: missing system library' "$LOGS/command-one.log" ||
           grep '^setup: ' "$LOGS/command-one.log" | tail -n 1)
  fail_phase setup "$LOGS/command-one.log" "bash scripts/setup.sh exited $rc${reason:+: $reason}"
fi

# The expected number of smoke tests: every test of tests/test_smoke.py (the whole module
# is marked) and any other test decorated with @pytest.mark.smoke; a parametrised smoke
# test counts more than once, and then needs FRESH_SMOKE_EXPECTED.
count_smoke() {
  local tests=$1/tests module=0 decorated
  [ -f "$tests/test_smoke.py" ] && module=$(grep -c '^def test_' "$tests/test_smoke.py")
  decorated=$(cat "$tests"/test_*.py | grep -c '^@pytest\.mark\.smoke\b')
  echo $((module + decorated))
}
expected=${FRESH_SMOKE_EXPECTED:-$(count_smoke "$ROOT/root/vsreplay")}
t0=$(now) running="smoke-tests $t0"
in_root "$LOGS/smoke.log" bash -c 'cd /root/vsreplay && bash scripts/test.sh -m smoke --junitxml=/tmp/smoke.xml'
rc=$?
counts=$(python3 - "$ROOT/tmp/smoke.xml" 2>/dev/null <<'EOF'
import sys
import xml.etree.ElementTree as ET
root = ET.parse(sys.argv[1]).getroot()
suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
print(*(sum(int(s.get(k, 0)) for s in suites) for k in ("tests", "failures", "errors", "skipped")))
EOF
)
read -r n_tests n_fail n_err n_skip <<<"${counts:-? ? ? ?}"
ok=FAILED
[ $rc -eq 0 ] && [ "$n_tests" = "$expected" ] && [ "$n_fail$n_err$n_skip" = 000 ] && ok=ok
running= phases+=("smoke-tests $(secs "$t0" "$(now)") $ok")
[ $ok = ok ] || fail_phase smoke-tests "$LOGS/smoke.log" "bash scripts/test.sh -m smoke exited $rc;" \
  "ran ${n_tests} tests (expected $expected), ${n_fail} failed, ${n_err} errors, ${n_skip} skipped"
say "smoke: $n_tests of $expected tests passed"

if [ "${FRESH_FULL:-0}" = 1 ]; then
  t0=$(now) running="full-suite $t0"
  in_root "$LOGS/full-suite.log" bash -c 'cd /root/vsreplay && bash scripts/test.sh'
  rc=$?
  running= phases+=("full-suite $(secs "$t0" "$(now)") $([ $rc -eq 0 ] && echo ok || echo FAILED)")
  grep -E '^(FAILED|ERROR) |[0-9]+ (passed|failed)' "$LOGS/full-suite.log" | tail -n 30 >&2
  [ $rc -eq 0 ] || fail_phase full-suite "$LOGS/full-suite.log" "bash scripts/test.sh exited $rc"
fi
exit 0
