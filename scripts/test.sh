#!/usr/bin/env bash
# The test command (README, .ci/run): set up the environment if needed, then the default test suite.
# Long tests are marked `slow`; run them with `bash scripts/test.sh -m slow`. Extra arguments go to pytest, and
# `-m "not slow"` stays in force unless they choose their own marker expression.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$GALA_ROOT"
case " $* " in
  *" -m "*) ;;
  *) set -- -m "not slow" "$@" ;;
esac
exec python -m pytest "$@"
