#!/usr/bin/env bash
# Idempotent set-up for a fresh machine of this project's kind (Debian, root, registries
# only). Quiet when everything is already there; prints what it installs; fails loudly.
#
#   scripts/setup.sh build   what `cargo build` needs (Debian packages, sccache)
#   scripts/setup.sh test    the above plus the Python reference packages the tests call
#                            (and the PyTorch reference venv)
set -euo pipefail
cd "$(dirname "$0")/.."

# Debian packages the build and tests need. Keep this list honest: add a package here
# in the same commit as the code that needs it.
APT_PACKAGES=(
  pkg-config clang libclang-dev                       # bindgen for ffmpeg-sys-next, whisper-rs-sys
  cmake                                               # builds whisper.cpp (whisper-rs-sys)
  libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libswresample-dev
  libavfilter-dev libavdevice-dev                     # ffmpeg-next (simulator video)
  espeak-ng                                           # the simulated participants' voices
  ffmpeg                                              # ffprobe, an independent reader in tests
  tmux                                                # drives the annotation UI end to end in tests
)

log() { printf 'setup: %s\n' "$*" >&2; }

apt_install() {
  local missing=()
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  log "apt-get install ${missing[*]}"
  local sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
}

pip_quiet() { python3 -m pip install --disable-pip-version-check -q "$@" 2>&1 | grep -v "Running pip as the 'root' user" || true; }

ensure_sccache() {
  # A compiler cache shared by this session and CI on the same machine; a binary wheel
  # from PyPI, so it needs no build of its own.
  command -v sccache >/dev/null 2>&1 && return 0
  log "pip install sccache"
  pip_quiet sccache
}

ensure_python_refs() {
  if python3 - <<'PY' 2>/dev/null
import importlib.metadata as m, pathlib, sys
for line in pathlib.Path("tests/python/requirements.txt").read_text().splitlines():
    line = line.split("#")[0].strip()
    if not line:
        continue
    name, version = line.split("==")
    if m.version(name) != version:
        sys.exit(1)
PY
  then return 0; fi
  log "pip install -r tests/python/requirements.txt"
  pip_quiet -r tests/python/requirements.txt
}

ensure_ref_venv() {
  # The official PyTorch implementations (transformers, sentence-transformers, bert_score)
  # that the Rust text encoder and BERTScore are checked against. A venv of its own:
  # several GB, so it lives in the user cache (brought to the pinned requirements
  # whenever they change), not in the checkout.
  local venv="${NARRATED_REF_VENV:-$HOME/.cache/narrated/ref-venv}"
  local req=tests/python/requirements-torch.txt
  local stamp; stamp=$(sha256sum "$req" | cut -d' ' -f1)
  if [ -x "$venv/bin/python" ] && [ "$(cat "$venv/.narrated-stamp" 2>/dev/null)" = "$stamp" ]; then
    return 0
  fi
  if [ -x "$venv/bin/python" ]; then
    # Requirements changed: pip brings the venv to the pins without starting over.
    log "updating the PyTorch reference venv in $venv"
  else
    log "creating the PyTorch reference venv in $venv (first time: a few minutes)"
    rm -rf "$venv"
    python3 -m venv "$venv"
  fi
  # No wheel cache: the CUDA wheels alone are ~3 GB, installed once and never read again.
  "$venv/bin/python" -m pip install --disable-pip-version-check -q --no-cache-dir -r "$req"
  echo "$stamp" > "$venv/.narrated-stamp"
}

ensure_libtorch() {
  # libtorch for the `tch` crate (the model crate's tensor engine), taken from PyTorch's
  # PyPI wheel: only the two CUDA runtime libraries libtorch_cpu.so links against come
  # with it, so it loads without a GPU (the full wheel, with its CUDA dependencies, runs
  # the same binary on a GPU). It lives in the user cache beside the model weights — one
  # 1.2 GB copy per machine, not per checkout, at a stable path that the binaries' rpath
  # and the compiler cache can rely on. scripts/libtorch.sh names the version and path.
  local dir; dir=$(scripts/libtorch.sh dir)
  [ -f "$dir/.narrated-complete" ] && return 0
  log "pip install libtorch $(scripts/libtorch.sh version) into $dir (first time: ~1.2 GB)"
  rm -rf "$dir" "$dir.partial"
  python3 -m pip install --disable-pip-version-check -q --no-cache-dir --no-deps --target "$dir.partial" \
    $(scripts/libtorch.sh requirements) 2>&1 | grep -v "as the 'root' user" || true
  [ -f "$dir.partial/torch/lib/libtorch_cpu.so" ] || { log "libtorch install failed"; exit 1; }
  mv "$dir.partial" "$dir"
  touch "$dir/.narrated-complete"
}

ensure_ctranslate2() {
  # CTranslate2 for the transcription engine (ct2rs, feature ct2-prebuilt): the shared
  # library from CTranslate2's PyPI wheel, the build faster-whisper runs (oneDNN and MKL
  # linked in, CPU dispatch at run time), so nothing of its C++ is compiled here. Only
  # the library folder of the wheel is kept (the Python extension is not). ct2rs's system
  # mode also links `cpu_features` (inside the wheel's library already) and, unless told
  # CUDA is loaded dynamically, the static cuBLAS (the wheel dlopens cuBLAS only on a
  # GPU): empty archives of those names satisfy the linker with nothing. The library is
  # marked DT_SYMBOLIC (scripts/mark_symbolic.py: libtorch in the same process bundles the
  # same MKL and oneDNN names). scripts/ctranslate2.sh names version and path.
  local dir; dir=$(scripts/ctranslate2.sh dir)
  [ -f "$dir/.narrated-complete" ] && return 0
  local version; version=$(scripts/ctranslate2.sh version)
  local platform; platform=$(scripts/ctranslate2.sh platform)
  log "pip download ctranslate2 $version ($platform) into $dir"
  local tmp; tmp=$(mktemp -d)
  # The wheel is per Python version only for its extension; pin one so every machine
  # fetches the same library.
  python3 -m pip download --disable-pip-version-check -q --no-deps --only-binary=:all: \
    --platform "$platform" --python-version 3.11 --implementation cp --abi cp311 \
    -d "$tmp" "ctranslate2==$version" 2>&1 | grep -v "as the 'root' user" || true
  local wheel; wheel=$(ls "$tmp"/ctranslate2-"$version"-*.whl 2>/dev/null | head -1)
  [ -n "$wheel" ] || { log "ctranslate2 $version wheel download failed"; exit 1; }
  rm -rf "$dir" "$dir.partial"; mkdir -p "$dir.partial"
  python3 - "$wheel" "$dir.partial" <<'PY'
import pathlib, sys, zipfile
wheel, out = sys.argv[1], pathlib.Path(sys.argv[2])
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        if name.startswith("ctranslate2.libs/") and not name.endswith("/"):
            target = out / pathlib.Path(name).name
            target.write_bytes(z.read(name))
            target.chmod(0o755)
PY
  local lib; lib=$(cd "$dir.partial" && ls libctranslate2-*.so."$version" 2>/dev/null | head -1)
  [ -n "$lib" ] || { log "no libctranslate2 in $wheel"; exit 1; }
  python3 scripts/mark_symbolic.py "$dir.partial/$lib"
  ln -s "$lib" "$dir.partial/libctranslate2.so"
  for stub in cpu_features cublas_static cublasLt_static culibos; do
    printf '!<arch>\n' > "$dir.partial/lib$stub.a"
  done
  rm -rf "$tmp"
  mv "$dir.partial" "$dir"
  touch "$dir/.narrated-complete"
}

case "${1:-build}" in
  build) apt_install "${APT_PACKAGES[@]}"; ensure_sccache; ensure_libtorch; ensure_ctranslate2 ;;
  test) apt_install "${APT_PACKAGES[@]}"; ensure_sccache; ensure_libtorch; ensure_ctranslate2; ensure_python_refs; ensure_ref_venv ;;
  *) echo "usage: $0 build|test" >&2; exit 2 ;;
esac
