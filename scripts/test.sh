#!/usr/bin/env bash
# The test command (README, .ci/run): set up the environment if needed, then the default test suite.
# Long tests are marked `slow`; run them with `bash scripts/test.sh -m slow`. Extra arguments go to pytest.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$GALA_ROOT"
if [ "$#" -eq 0 ]; then set -- -m "not slow"; fi
exec python -m pytest "$@"
