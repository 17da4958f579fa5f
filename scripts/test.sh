#!/usr/bin/env bash
# Run the whole test suite (sets up first: scripts/setup.sh is idempotent).
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -k camera`.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || exit $?
.venv/bin/ruff check vsreplay tests bench || exit $?
.venv/bin/python -m pytest "$@"
rc=$?
if [ "$rc" -eq 5 ]; then
  echo "test.sh: pytest collected no tests (exit 5); nothing failed" >&2
  exit 0
fi
exit "$rc"
