#!/usr/bin/env bash
# The compose end-to-end test (tests/tools/test_compose_engine.py) in a real Docker engine.
# Starts the engine and the base-image stand-ins with .ci/docker-engine.sh; when that is not
# possible, prints why and exits 0 (the run is skipped, not failed). A failing e2e test
# exits non-zero. The log with the times (build, all healthy, robots at goals) is written
# to out/compose-e2e.log (SOCCER_COMPOSE_E2E_LOG overrides).
#   .ci/compose-e2e.sh              # from a clean clone: make venv first (.ci/run does)
#   SOCCER_COMPOSE=docker-compose .ci/compose-e2e.sh   # force the v1 client
set -uo pipefail
cd "$(dirname "$0")/.."
if ! reason=$(.ci/docker-engine.sh 2>&1 >/dev/null); then
  echo "compose e2e: SKIPPED, no Docker engine: ${reason##*docker-engine: }"
  exit 0
fi
export SOCCER_COMPOSE_E2E=1
export SOCCER_COMPOSE_E2E_LOG=${SOCCER_COMPOSE_E2E_LOG:-out/compose-e2e.log}
mkdir -p "$(dirname "$SOCCER_COMPOSE_E2E_LOG")"
: >"$SOCCER_COMPOSE_E2E_LOG"
echo "compose e2e: engine up; running tests/tools/test_compose_engine.py (log: $SOCCER_COMPOSE_E2E_LOG)"
nice -n 10 .venv/bin/python -m pytest -q -s -p no:rerunfailures -m docker \
  tests/tools/test_compose_engine.py
rc=$?
# each rebuild re-tags soccer-host and leaves the previous image untagged; on the vfs storage
# driver every layer is a full copy, so they add up quickly: remove ours (by label) only
docker image prune -f --filter "label=org.opencontainers.image.title=soccer-host" >/dev/null 2>&1 || true
grep -E 'TIME|TIMES' "$SOCCER_COMPOSE_E2E_LOG" || true
exit $rc
