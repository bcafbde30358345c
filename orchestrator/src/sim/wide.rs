//! Whether the simulator's array loops (the nominal chain, and the bench's bare loop it
//! is compared with) run compiled for AVX2, chosen once per process: the one copy of that
//! rule.
//!
//! Why: the workspace is built for the baseline x86-64 (SSE2), so the loops that step
//! 100 to 2000 agents' `[f64; 3]`s use 128-bit registers and two-operand instructions.
//! The same code compiled with AVX2 enabled does the same IEEE operations in the same
//! order (Rust never contracts `a * b + c` into an FMA, and no `mul_add` is written), so
//! its results are the same bits; only the encoding and the register width change.
//! `both_builds_of_the_step_give_the_same_bits` compares the two builds with each other
//! and the baseline one with the chain of robots, wherever the tests run on a CPU with
//! AVX2.
//!
//! `WAVECHAIN_SIMD=baseline` keeps the baseline loops (how the two are measured against
//! each other in one build).

/// The environment variable that turns the AVX2 loops off (`baseline`).
pub const ENV: &str = "WAVECHAIN_SIMD";

/// Whether this process runs the AVX2 loops: the CPU has AVX2 and `WAVECHAIN_SIMD` is not
/// `baseline`. Read once (the environment and the CPU do not change under a run).
pub fn avx2() -> bool {
    static AVX2: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *AVX2.get_or_init(|| std::env::var(ENV).map_or(true, |v| v != "baseline") && cpu_has_avx2())
}

/// Whether the CPU has AVX2, whatever `WAVECHAIN_SIMD` says (the precondition of every
/// AVX2 build; tests that run both builds ask this).
pub fn cpu_has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    return false;
}
