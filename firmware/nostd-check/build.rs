//! Link arguments for the host-target check binary (not through RUSTFLAGS, which would also
//! reach build scripts and proc macros): no C start files (we define `_start`), and libc for
//! `memcpy`/`memset`/`_exit`. Embedded targets need neither (compiler_builtins has the mem
//! functions, and the check only links and measures).
fn main() {
    let target = std::env::var("TARGET").unwrap_or_default();
    if target.contains("linux") {
        println!("cargo:rustc-link-arg-bins=-nostartfiles");
        println!("cargo:rustc-link-arg-bins=-lc");
    }
}
