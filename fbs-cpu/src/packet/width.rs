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

/// A packet width this CPU runs, AVX2 or AVX-512: made only by [`Simd::new`], which checks the
/// CPU, so the kernels compiled for a width are entered only where its instructions exist
/// (the `unsafe` calls of `dispatch.rs` and `hits.rs` rest on this).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Simd(Kind);

#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    Avx2,
    Avx512,
}

#[cfg(target_arch = "x86_64")]
impl Simd {
    /// The packets of `width` where this CPU runs them (`None` for [`Packets::Off`] and for a
    /// width the CPU lacks).
    pub(crate) fn new(width: Packets) -> Option<Simd> {
        use std::arch::is_x86_feature_detected as has;
        match width {
            Packets::Avx512 if has!("avx512f") && has!("avx2") => Some(Simd(Kind::Avx512)),
            Packets::Avx2 if has!("avx2") => Some(Simd(Kind::Avx2)),
            _ => None,
        }
    }

    /// Which registers.
    pub(crate) fn kind(self) -> Kind {
        self.0
    }

    /// Rays per packet.
    pub(crate) fn lanes(self) -> usize {
        match self.0 {
            Kind::Avx2 => 4,
            Kind::Avx512 => 8,
        }
    }
}
