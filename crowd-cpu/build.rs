//! Sets `crowd_avx512` when the compiler has stable AVX-512 (`target_feature = "avx512f"` and its
//! intrinsics, Rust 1.89) and the target is x86-64: the AVX-512 skinning kernel
//! (`src/skin/avx512.rs`) is then compiled, and picked at run time on CPUs that have it. Older
//! compilers (the workspace's minimum is 1.85) build without it.

fn main() {
    println!("cargo:rustc-check-cfg=cfg(crowd_avx512)");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=RUSTC");
    if std::env::var("CARGO_CFG_TARGET_ARCH").as_deref() != Ok("x86_64") {
        return;
    }
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_string());
    let Ok(out) = std::process::Command::new(rustc).arg("--version").output() else {
        return;
    };
    // "rustc 1.95.0 (59807616e 2026-04-14)"
    let text = String::from_utf8_lossy(&out.stdout);
    let minor = text
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.split('.').nth(1))
        .and_then(|m| m.parse::<u32>().ok());
    if minor.is_some_and(|m| m >= 89) {
        println!("cargo:rustc-cfg=crowd_avx512");
    }
}
