#!/usr/bin/env bash
# cargo with the sccache wrapper when sccache is installed (set-up installs it).
set -euo pipefail
if command -v sccache >/dev/null 2>&1; then
  export RUSTC_WRAPPER="$(command -v sccache)"
fi
exec cargo "$@"
