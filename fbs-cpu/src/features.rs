//! What this CPU runs: the instruction sets the vector paths are compiled for, and its name.

/// Proof that this CPU has AVX-512 (F, DQ, VL, BW) and AVX2: made only by [`Avx512::detect`],
/// so the functions compiled for those features (phase 1's coarse filter, the cells' sphere
/// and ellipsoid columns and slopes) are entered only where their instructions exist; they give the same
/// results as the portable ones.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Avx512(());

impl Avx512 {
    /// The proof, where this CPU has the features.
    pub(crate) fn detect() -> Option<Avx512> {
        has_avx512().then_some(Avx512(()))
    }
}

/// Proof that this CPU has AVX2: made only by [`Avx2::detect`], so the functions compiled for
/// it (the cells' ellipsoid columns and slopes, four terms at a time) are entered only where
/// its instructions exist; they give the same results as the portable ones.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Avx2(());

impl Avx2 {
    /// The proof, where this CPU has AVX2.
    pub(crate) fn detect() -> Option<Avx2> {
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx2").then_some(Avx2(()))
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            None
        }
    }
}

/// Whether this CPU has AVX-512 (F, DQ, VL, BW) and AVX2.
fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        has!("avx512f") && has!("avx512dq") && has!("avx512vl") && has!("avx512bw") && has!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The CPU model name from /proc/cpuinfo (or the architecture where that is unavailable).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// The AVX-512 paths for a test that compares them with the portable ones: where the CPU lacks
/// them the test says so on the terminal (past the test harness's capture) that it ran the
/// portable paths only, and fails when `FBS_REQUIRE_AVX512` is set (so a run on hardware with
/// AVX-512 proves they ran).
#[cfg(test)]
pub(crate) fn avx512_for_test(test: &str) -> Option<Avx512> {
    use std::io::Write;
    let avx = Avx512::detect();
    if avx.is_none() {
        let required = std::env::var_os("FBS_REQUIRE_AVX512").is_some();
        let _ = writeln!(
            std::io::stderr(),
            "NOTE {test}: this CPU has no AVX-512: its AVX-512 paths were NOT run, only the \
             portable ones{}",
            if required {
                " (FBS_REQUIRE_AVX512 is set: failing)"
            } else {
                ""
            }
        );
        assert!(
            !required,
            "{test}: FBS_REQUIRE_AVX512 is set, but this CPU lacks AVX-512"
        );
    }
    avx
}
