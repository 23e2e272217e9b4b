#!/usr/bin/env bash
# cargo with the sccache wrapper when sccache is installed (set-up installs it). The
# C/C++ of whisper.cpp (built by cmake) goes through the same cache via CMake's
# compiler-launcher variables.
set -euo pipefail
if command -v sccache >/dev/null 2>&1; then
  RUSTC_WRAPPER="$(command -v sccache)"
  export RUSTC_WRAPPER
  export CMAKE_C_COMPILER_LAUNCHER="$RUSTC_WRAPPER" CMAKE_CXX_COMPILER_LAUNCHER="$RUSTC_WRAPPER"
fi
exec cargo "$@"
