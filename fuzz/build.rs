//! Leaves out the checks of files when the `files` feature is off.
fn main() {
    println!("cargo::rustc-check-cfg=cfg(no_file_decoders)");
    if std::env::var_os("CARGO_FEATURE_FILES").is_none() {
        println!("cargo::rustc-cfg=no_file_decoders");
    }
}
