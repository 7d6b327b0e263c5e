//! Per-element data: van der Waals radii and CPK colours.

/// Van der Waals radius in ångström of an element symbol (case-insensitive): the table of
/// Bondi (1964), "van der Waals Volumes and Radii", J. Phys. Chem. 68, 441–451;
/// [`DEFAULT_RADIUS`] for elements it does not list.
pub fn vdw_radius(symbol: &str) -> f64 {
    let s = symbol.to_ascii_uppercase();
    BONDI
        .iter()
        .find(|(e, _)| *e == s)
        .map_or(DEFAULT_RADIUS, |&(_, r)| r)
}

/// The radius of elements that Bondi's table does not list (most metals), ångström.
pub const DEFAULT_RADIUS: f64 = 2.0;

/// Bondi (1964), Table I, ångström.
pub const BONDI: &[(&str, f64)] = &[
    ("H", 1.20),
    ("HE", 1.40),
    ("LI", 1.82),
    ("C", 1.70),
    ("N", 1.55),
    ("O", 1.52),
    ("F", 1.47),
    ("NE", 1.54),
    ("NA", 2.27),
    ("MG", 1.73),
    ("SI", 2.10),
    ("P", 1.80),
    ("S", 1.80),
    ("CL", 1.75),
    ("AR", 1.88),
    ("K", 2.75),
    ("NI", 1.63),
    ("CU", 1.40),
    ("ZN", 1.39),
    ("GA", 1.87),
    ("AS", 1.85),
    ("SE", 1.90),
    ("BR", 1.85),
    ("KR", 2.02),
    ("PD", 1.63),
    ("AG", 1.72),
    ("CD", 1.58),
    ("IN", 1.93),
    ("SN", 2.17),
    ("TE", 2.06),
    ("I", 1.98),
    ("XE", 2.16),
    ("PT", 1.72),
    ("AU", 1.66),
    ("HG", 1.55),
    ("TL", 1.96),
    ("PB", 2.02),
    ("U", 1.86),
];

/// The CPK colour of an element (the Jmol table, sRGB `0xRRGGBB`); deep pink (`0xFF1493`) for the
/// rest.
pub fn cpk_color(symbol: &str) -> u32 {
    let s = symbol.to_ascii_uppercase();
    CPK.iter()
        .find(|(e, _)| *e == s)
        .map_or(OTHER_COLOR, |&(_, c)| c)
}

/// The colour of elements without an entry in [`CPK`] (sRGB).
pub const OTHER_COLOR: u32 = 0xFF1493;

/// Jmol's CPK colours (sRGB).
pub const CPK: &[(&str, u32)] = &[
    ("H", 0xFFFFFF),
    ("C", 0x909090),
    ("N", 0x3050F8),
    ("O", 0xFF0D0D),
    ("F", 0x90E050),
    ("NA", 0xAB5CF2),
    ("MG", 0x8AFF00),
    ("SI", 0xF0C8A0),
    ("P", 0xFF8000),
    ("S", 0xFFFF30),
    ("CL", 0x1FF01F),
    ("K", 0x8F40D4),
    ("CA", 0x3DFF00),
    ("MN", 0x9C7AC7),
    ("FE", 0xE06633),
    ("CO", 0xF090A0),
    ("NI", 0x50D050),
    ("CU", 0xC88033),
    ("ZN", 0x7D80B0),
    ("SE", 0xFFA100),
    ("BR", 0xA62929),
    ("CD", 0xFFD98F),
    ("I", 0x940094),
    ("HG", 0xB8B8D0),
];

/// Chain colours (sRGB), used in order and repeated.
pub const CHAIN_COLORS: &[u32] = &[
    0x4E79A7, 0xF28E2B, 0x59A14F, 0xE15759, 0xB07AA1, 0x76B7B2, 0xEDC948, 0xFF9DA7, 0x9C755F,
    0xBAB0AC,
];

/// sRGB `0xRRGGBB` to linear RGB in [0, 1].
pub fn linear(rgb: u32) -> [f64; 3] {
    let c = |s: u32| crate::shade::srgb_to_linear(((rgb >> s) & 0xFF) as f64 / 255.0);
    [c(16), c(8), c(0)]
}

/// The colour of position `u` in [0, 1] along a chain: the hue runs from blue (0) to red (1)
/// at full saturation, linear RGB.
pub fn spectrum(u: f64) -> [f64; 3] {
    let h = (1.0 - u.clamp(0.0, 1.0)) * 240.0 / 60.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        _ => (0.0, x, 1.0),
    };
    let l = crate::shade::srgb_to_linear;
    [l(r), l(g), l(b)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables() {
        assert_eq!(vdw_radius("C"), 1.70);
        assert_eq!(vdw_radius("cl"), 1.75);
        assert_eq!(vdw_radius("FE"), DEFAULT_RADIUS);
        assert_eq!(cpk_color("O"), 0xFF0D0D);
        assert_eq!(cpk_color("XX"), OTHER_COLOR);
        assert_eq!(linear(0xFFFFFF), [1.0; 3]);
        assert_eq!(spectrum(0.0), [0.0, 0.0, 1.0]);
        assert_eq!(spectrum(1.0), [1.0, 0.0, 0.0]);
    }
}
