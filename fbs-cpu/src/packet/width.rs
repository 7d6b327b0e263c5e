//! The packet widths: which vector registers the packets use, and the widest this CPU runs.

/// How the CPU backend uses ray packets ([`crate::CpuCaster::set_packets`]): the cells of
/// one-object scenes under the orthographic camera resolve several rays at a time with vector
/// instructions, with the same results bit for bit as the scalar path.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Packets {
    /// Every pixel takes the scalar path.
    Off,
    /// Four rays per packet (x86-64 AVX2).
    Avx2,
    /// Eight rays per packet (x86-64 AVX-512F).
    Avx512,
}

impl Packets {
    /// Rays per packet (0 when off).
    pub fn lanes(self) -> usize {
        match self {
            Packets::Off => 0,
            Packets::Avx2 => 4,
            Packets::Avx512 => 8,
        }
    }

    /// The widest packets this CPU runs: AVX-512 (8 lanes), AVX2 (4), or none.
    pub fn best() -> Packets {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx2")
            {
                Packets::Avx512
            } else if std::arch::is_x86_feature_detected!("avx2") {
                Packets::Avx2
            } else {
                Packets::Off
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            Packets::Off
        }
    }
}
