//! The `narrated` binary and every test and bench of this package finds libtorch and the
//! prebuilt CTranslate2 through rpaths to the folders they were linked from, so nothing
//! needs `LD_LIBRARY_PATH`.

fn main() {
    // Set by torch-sys's build script (its `links = "tch"` metadata).
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
        // libtorch before CTranslate2 in the binaries' library order. Both bundle MKL and
        // oneDNN and export them; the dynamic linker binds a name to its first definition,
        // so with CTranslate2 first, libtorch's own sgemm calls landed in CTranslate2's MKL
        // ("Parameter 10 was incorrect on entry to SGEMM"). CTranslate2's references stay
        // inside it (set-up marks it DT_SYMBOLIC); libtorch's find libtorch's first.
        println!("cargo:rustc-link-search=native={lib}");
        println!("cargo:rustc-link-lib=dylib=torch_cpu");
    }
    // Set by narrated-transcribe's build script (feature ct2-prebuilt).
    if let Ok(lib) = std::env::var("DEP_NARRATED_CT2_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
    // `--features cuda`: keep libtorch_cuda linked although no symbol of it is referenced
    // (the linker's --as-needed would drop it, and libtorch would then see no GPU). Needs
    // a CUDA libtorch with its NVIDIA libraries; the CPU-only set-up has no such thing.
    if std::env::var_os("CARGO_FEATURE_CUDA").is_some() {
        println!("cargo:rustc-link-arg=-Wl,--no-as-needed,-ltorch_cuda,--as-needed");
    }
}
