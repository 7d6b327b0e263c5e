//! Which vector instructions a tile's column enclosures of spheres and ellipsoids take
//! ([`ColWidth`]): the widest this CPU runs within the caster's packet width, so
//! `--packets avx2` runs on a CPU with AVX-512 what a CPU with AVX2 alone runs, and
//! `--packets off` the portable forms (the same bits at every width).

use crate::features::{Avx2, Avx512};
use crate::packet::Packets;

/// The column enclosures' vector width: AVX-512 (eight f64 lanes), AVX2 (four), or portable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ColWidth {
    Portable,
    Avx2(Avx2),
    Avx512(Avx512),
}

impl ColWidth {
    /// The widest this CPU runs that `packets` allows (AVX-512 with AVX-512 packets, AVX2 with
    /// AVX2 packets or wider, portable with none).
    pub(crate) fn for_packets(packets: Packets) -> ColWidth {
        if packets >= Packets::Avx512 {
            if let Some(a) = Avx512::detect() {
                return ColWidth::Avx512(a);
            }
        }
        if packets >= Packets::Avx2 {
            if let Some(a) = Avx2::detect() {
                return ColWidth::Avx2(a);
            }
        }
        ColWidth::Portable
    }

    /// The AVX-512 proof of this width (the paths that have only AVX-512 and portable forms).
    pub(crate) fn avx512(self) -> Option<Avx512> {
        match self {
            ColWidth::Avx512(a) => Some(a),
            _ => None,
        }
    }

    /// Whether this width reads the terms from columns (every width but the portable one).
    pub(crate) fn columns(self) -> bool {
        self != ColWidth::Portable
    }
}

/// The widths a test that compares them runs, narrowest first (always the portable one), told
/// on the terminal (past the test harness's capture); where the CPU lacks AVX-512 it says so,
/// and fails when `FBS_REQUIRE_AVX512` is set (so a run on hardware with AVX-512 proves that
/// every width ran).
#[cfg(test)]
pub(crate) fn widths_for_test(test: &str) -> Vec<ColWidth> {
    use std::io::Write;
    let mut run = vec![ColWidth::Portable];
    run.extend(Avx2::detect().map(ColWidth::Avx2));
    let avx512 = crate::features::avx512_for_test(test);
    run.extend(avx512.map(ColWidth::Avx512));
    let names: Vec<&str> = run
        .iter()
        .map(|w| match w {
            ColWidth::Portable => "portable",
            ColWidth::Avx2(_) => "AVX2 (4 f64 lanes)",
            ColWidth::Avx512(_) => "AVX-512 (8 f64 lanes)",
        })
        .collect();
    let _ = writeln!(
        std::io::stderr(),
        "NOTE {test}: column widths run: {}",
        names.join(", ")
    );
    run
}
