#!/usr/bin/env bash
# The one place that names the CTranslate2 library the transcription engine links (the
# version ct2rs 0.10.3 bundles the headers of: the C++ ABI must match exactly) and where
# set-up puts it. The library is CTranslate2's own release build from its PyPI wheel —
# the one faster-whisper runs, with oneDNN and MKL inside and CPU dispatch at run time.
#
#   scripts/ctranslate2.sh version    4.8.4
#   scripts/ctranslate2.sh dir        the folder holding libctranslate2.so
#   scripts/ctranslate2.sh platform   the wheel's platform tag for this machine
set -euo pipefail
VERSION=4.8.4
DIR="${NARRATED_CT2_LIB:-${XDG_CACHE_HOME:-$HOME/.cache}/narrated/ctranslate2/ctranslate2-$VERSION/lib}"
case "${1:-}" in
  version) echo "$VERSION" ;;
  dir) echo "$DIR" ;;
  platform)
    case "$(uname -s)-$(uname -m)" in
      Linux-x86_64) echo manylinux_2_28_x86_64 ;;
      Linux-aarch64) echo manylinux_2_28_aarch64 ;;
      *) echo "no CTranslate2 wheel for $(uname -s)-$(uname -m): build with --no-default-features --features ct2-source" >&2; exit 1 ;;
    esac ;;
  *) echo "usage: $0 version|dir|platform" >&2; exit 2 ;;
esac
