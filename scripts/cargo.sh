#!/usr/bin/env bash
# cargo with the sccache wrapper when sccache is installed (set-up installs it). The
# C/C++ of whisper.cpp (built by cmake) goes through the same cache via CMake's
# compiler-launcher variables; the model crate's libtorch and the transcription engine's
# CTranslate2 are found through here too.
set -euo pipefail
# The real binary, not a pyenv shim: a shim re-resolves the Python version on every one
# of thousands of compiler calls, and fails where a build script changes the environment.
sccache_bin() {
  local scripts; scripts=$(python3 -c 'import sysconfig; print(sysconfig.get_path("scripts"))' 2>/dev/null || true)
  if [ -n "$scripts" ] && [ -x "$scripts/sccache" ]; then echo "$scripts/sccache"; else command -v sccache || true; fi
}
SCCACHE="$(sccache_bin)"
if [ -n "$SCCACHE" ]; then
  RUSTC_WRAPPER="$SCCACHE"
  export RUSTC_WRAPPER
  export CMAKE_C_COMPILER_LAUNCHER="$RUSTC_WRAPPER" CMAKE_CXX_COMPILER_LAUNCHER="$RUSTC_WRAPPER"
fi
# CMake builds (whisper.cpp, CTranslate2) run one compiler per core: the cmake crate leaves
# make serial otherwise, and CTranslate2 alone is ~300 C++ files.
export CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc)}"
export CMAKE_PARALLEL="${CMAKE_PARALLEL:-$CMAKE_BUILD_PARALLEL_LEVEL}"
# libtorch for tch (installed by scripts/setup.sh) unless the caller names their own,
# e.g. a full CUDA PyTorch install.
if [ -z "${LIBTORCH:-}" ] && [ -z "${LIBTORCH_USE_PYTORCH:-}" ]; then
  LIBTORCH="$("$(dirname "$0")/libtorch.sh" libtorch)"
  export LIBTORCH
fi
# The prebuilt CTranslate2 (installed by scripts/setup.sh; narrated-transcribe's default
# feature ct2-prebuilt): ct2rs's build script takes its link path from LIBRARY_PATH,
# narrated-transcribe's (version check, rpath) from NARRATED_CT2_LIB.
NARRATED_CT2_LIB="$("$(dirname "$0")/ctranslate2.sh" dir)"
LIBRARY_PATH="$NARRATED_CT2_LIB${LIBRARY_PATH:+:$LIBRARY_PATH}"
export NARRATED_CT2_LIB LIBRARY_PATH
exec cargo "$@"
