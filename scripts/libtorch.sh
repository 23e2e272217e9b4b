#!/usr/bin/env bash
# The one place that names the libtorch the model crate builds against (tch 0.26 pairs
# with PyTorch 2.13.0) and where set-up puts it.
#
#   scripts/libtorch.sh version        2.13.0
#   scripts/libtorch.sh dir            the install folder (site-packages layout)
#   scripts/libtorch.sh libtorch       what LIBTORCH must be for torch-sys
#   scripts/libtorch.sh requirements   the pinned wheels
set -euo pipefail
VERSION=2.13.0
DIR="${NARRATED_LIBTORCH_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/narrated/libtorch/torch-$VERSION}"
case "${1:-}" in
  version) echo "$VERSION" ;;
  dir) echo "$DIR" ;;
  libtorch) echo "$DIR/torch" ;;
  requirements) echo "torch==$VERSION nvidia-cuda-runtime==13.0.96 nvidia-cuda-cupti==13.0.85" ;;
  *) echo "usage: $0 version|dir|libtorch|requirements" >&2; exit 2 ;;
esac
