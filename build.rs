//! Bakes libtorch's library folder into the run path of every binary and test of this package,
//! so the programs run without LD_LIBRARY_PATH (tch's own build sets none on final binaries).
fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
