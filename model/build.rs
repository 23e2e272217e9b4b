//! Every binary this crate links (its tests, benches and examples) finds libtorch through
//! an rpath to the folder torch-sys built against, so nothing needs `LD_LIBRARY_PATH`.

fn main() {
    // Set by torch-sys's build script (its `links = "tch"` metadata).
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
