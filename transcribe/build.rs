//! Where the CTranslate2 engine's library comes from.
//!
//! Feature `ct2-prebuilt` (the default): CTranslate2's release build, the shared library
//! of its PyPI wheel that `scripts/setup.sh` installs (`scripts/ctranslate2.sh` names the
//! version and folder, which `scripts/cargo.sh` passes on as `NARRATED_CT2_LIB`; set it
//! yourself to point elsewhere). This script puts that folder
//! on the link path of everything that links this crate and into the rpath of this
//! crate's own tests; dependents read it as `DEP_NARRATED_CT2_LIB` for theirs, so nothing
//! needs `LD_LIBRARY_PATH`. A library of one's own named by `NARRATED_CT2_LIB` must be
//! version 4.8.4 and, if it bundles MKL or oneDNN, be linked `-Bsymbolic` (or marked
//! `DT_SYMBOLIC` as set-up marks the wheel's): libtorch in the same process exports the
//! same names (ARCHITECTURE.md, Transcription): this script reads the library's dynamic
//! section ([`symbolic`]) and refuses one that is not, saying how to mark it. Feature
//! `ct2-source`: ct2rs builds CTranslate2 from its sources with `CMake` (ruy GEMM), for
//! platforms without a wheel.

#[path = "build/symbolic.rs"]
mod symbolic;

use std::path::PathBuf;

/// The CTranslate2 release whose headers ct2rs 0.10.3 compiles against: the library
/// must be this version exactly (a C++ ABI has no version check of its own).
const CT2_VERSION: &str = "4.8.4";

fn main() {
    println!("cargo:rerun-if-env-changed=NARRATED_CT2_LIB");
    let prebuilt = std::env::var_os("CARGO_FEATURE_CT2_PREBUILT").is_some();
    let source = std::env::var_os("CARGO_FEATURE_CT2_SOURCE").is_some();
    match (prebuilt, source) {
        (true, false) => {}
        (false, true) => return,
        (true, true) => panic!(
            "features ct2-prebuilt and ct2-source exclude each other; to build CTranslate2 \
             from source: --no-default-features --features ct2-source"
        ),
        (false, false) => panic!("enable one of the features ct2-prebuilt, ct2-source"),
    }
    // Not derived here: scripts/ctranslate2.sh is the one place naming the folder, and
    // ct2rs's own build needs scripts/cargo.sh's LIBRARY_PATH anyway.
    let Some(dir) = std::env::var_os("NARRATED_CT2_LIB").filter(|v| !v.is_empty()) else {
        panic!(
            "NARRATED_CT2_LIB is not set: build through scripts/cargo.sh (or make), or set it \
             to a folder with libctranslate2.so {CT2_VERSION}"
        );
    };
    let dir = PathBuf::from(dir);
    let lib = dir.join("libctranslate2.so");
    let Ok(real) = lib.canonicalize() else {
        panic!(
            "no CTranslate2 library at {}: run `scripts/setup.sh build` (or set \
             NARRATED_CT2_LIB to a folder with libctranslate2.so {CT2_VERSION})",
            lib.display()
        );
    };
    let name = real.file_name().unwrap_or_default().to_string_lossy();
    assert!(
        name.ends_with(&format!(".so.{CT2_VERSION}")),
        "{} is {name}, not CTranslate2 {CT2_VERSION}, the version ct2rs's headers are",
        lib.display()
    );
    println!("cargo:rerun-if-changed={}", real.display());
    #[allow(clippy::disallowed_methods)] // no fs_err in a build script; the message names the file
    let elf =
        std::fs::read(&real).unwrap_or_else(|e| panic!("cannot read {}: {e}", real.display()));
    let linkage = symbolic::inspect(&elf)
        .unwrap_or_else(|e| panic!("{} is no usable shared library: {e}", real.display()));
    assert!(
        !linkage.clashes(),
        "{} exports {} MKL and oneDNN names ({}, ...) and is not marked DT_SYMBOLIC: in one \
         process with libtorch, which exports the same names, one library's calls would land \
         in the other's copy (ARCHITECTURE.md, Transcription). Link it with -Wl,-Bsymbolic, \
         or mark it as set-up marks the wheel's: python3 scripts/mark_symbolic.py {}",
        real.display(),
        linkage.shared_names,
        linkage.example.unwrap_or_default(),
        real.display()
    );
    // The library this crate links, for its tests (tests/symbolic.rs).
    println!("cargo:rustc-env=NARRATED_CT2_LIB_FILE={}", real.display());
    let dir = dir.display();
    println!("cargo:rustc-link-search=native={dir}");
    println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    println!("cargo:lib={dir}");
}
