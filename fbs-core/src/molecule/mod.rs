//! Molecules: PDB and mmCIF structures as function-based surfaces.
//!
//! Each atom i is one sphere-shaped perturbation `f_i max(Q_i, 0)³`,
//! `Q_i = (b r_i)² - |X - m_i|²` (m_i its centre, r_i its van der Waals radius, b the blend
//! factor), on the constant base `-c`. The form factor is chosen so that an atom alone crosses
//! zero exactly at its van der Waals radius: `f_i = c / ((b² - 1) r_i²)³`; neighbours closer
//! than `b (r_i + r_j)` blend smoothly. Every chain is one object and the scene is their union.
//! Coordinates are framed into the view: the box holding every atom's support is centred at
//! the origin and scaled uniformly so that its longest side spans [`FILL`] of [-1, 1].
//!
//! [`read`] parses the file (with `pdbtbx`), [`Structure::scene`] builds the scene; docs in
//! `docs/molecules.md`.

#![allow(clippy::result_large_err)] // SceneError, as the loader's: its fields are the contract

mod tables;

use std::io::BufReader;

pub use tables::{cpk_color, linear, spectrum, vdw_radius, BONDI, DEFAULT_RADIUS};

use crate::load::SceneError;
use crate::model::{FreeForm, Object, Perturbation, Scene};
use crate::quadric::Quadric;
use glam::DVec3;

/// The fraction of [-1, 1] that the structure's longest side spans.
pub const FILL: f64 = 0.9;

/// The file formats of structures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// PDB (`.pdb`, `.ent`).
    Pdb,
    /// mmCIF / PDBx (`.cif`, `.mmcif`).
    Mmcif,
}

impl Format {
    /// The format of a path by its extension (case-insensitive), `None` if it is not a
    /// structure file.
    pub fn of_path(path: &str) -> Option<Format> {
        let ext = std::path::Path::new(path)
            .extension()?
            .to_str()?
            .to_ascii_lowercase();
        match ext.as_str() {
            "pdb" | "ent" | "pdb1" => Some(Format::Pdb),
            "cif" | "mmcif" => Some(Format::Mmcif),
            _ => None,
        }
    }
}

/// How atoms are coloured.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ColorBy {
    /// CPK colours by element (per atom).
    #[default]
    Element,
    /// One colour per chain (one per object: no per-term colours).
    Chain,
    /// A spectrum along each chain's residues, blue at the first to red at the last.
    Residue,
}

impl ColorBy {
    /// The names the scene format and the command line use.
    pub const NAMES: &'static [&'static str] = &["element", "chain", "residue"];

    /// By name.
    pub fn from_name(s: &str) -> Option<ColorBy> {
        match s {
            "element" => Some(ColorBy::Element),
            "chain" => Some(ColorBy::Chain),
            "residue" => Some(ColorBy::Residue),
            _ => None,
        }
    }

    /// The name.
    pub fn name(self) -> &'static str {
        match self {
            ColorBy::Element => "element",
            ColorBy::Chain => "chain",
            ColorBy::Residue => "residue",
        }
    }
}

/// Which atoms become terms, and the surface's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// Include waters (HOH, WAT, DOD, ...). Default false.
    pub waters: bool,
    /// Include hydrogens (and deuteriums). Default true.
    pub hydrogens: bool,
    /// Include hetero groups other than waters (ligands, ions). Default true.
    pub hetero: bool,
    /// Only these chains (by id); `None`: every chain.
    pub chains: Option<Vec<String>>,
    /// The colouring.
    pub color: ColorBy,
    /// The blend factor b: an atom's support reaches b times its van der Waals radius (> 1).
    pub blend: f64,
    /// The threshold c (> 0): the base is `-c`. The surface does not depend on it (every form
    /// factor scales with it); it sets the function's magnitude.
    pub threshold: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            waters: false,
            hydrogens: true,
            hetero: true,
            chains: None,
            color: ColorBy::Element,
            blend: 1.5,
            threshold: 0.05,
        }
    }
}

/// One atom of a structure.
#[derive(Clone, Debug, PartialEq)]
pub struct Atom {
    /// Position, ångström.
    pub pos: DVec3,
    /// Element symbol (upper case; empty when the file gives none).
    pub element: String,
    /// Residue name (`ALA`, `HOH`, ...).
    pub residue: String,
    /// Index of the residue within its chain (from 0).
    pub residue_index: usize,
    /// From a HETATM record.
    pub hetero: bool,
}

/// One chain.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    /// The chain id.
    pub id: String,
    /// Its atoms (first model, first alternate location of each residue).
    pub atoms: Vec<Atom>,
    /// Number of residues.
    pub residues: usize,
}

/// A structure read from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct Structure {
    /// The chains, in file order.
    pub chains: Vec<Chain>,
}

/// One atom's term in scene units: `Q = radius² - |X - center|²`, form factor, colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Term {
    /// The atom's centre (scene units).
    pub center: DVec3,
    /// The support radius, the blend factor times the van der Waals radius (scene units).
    pub radius: f64,
    /// The form factor `c / ((b² - 1) r²)³`.
    pub form_factor: f64,
    /// Its colour (linear RGB).
    pub color: DVec3,
}

/// One chain's object: its name, colour, whether the terms carry their own colours, the
/// terms.
#[derive(Clone, Debug, PartialEq)]
pub struct ChainTerms {
    /// `chain_ID`.
    pub name: String,
    /// The object's colour.
    pub color: DVec3,
    /// Whether the terms' colours are per-term colours (else the object has one colour).
    pub term_colors: bool,
    /// The atoms' terms.
    pub terms: Vec<Term>,
}

/// Residue names of waters.
const WATERS: &[&str] = &["HOH", "WAT", "H2O", "DOD", "D2O", "TIP", "TIP3", "SOL"];

impl Atom {
    /// Whether the atom belongs to a water.
    pub fn is_water(&self) -> bool {
        WATERS.contains(&self.residue.as_str())
    }

    /// Whether the atom is a hydrogen (or deuterium).
    pub fn is_hydrogen(&self) -> bool {
        self.element == "H" || self.element == "D"
    }
}

/// Read a structure from the text of a PDB or mmCIF file (of a PDB file only the coordinate
/// records). `file` names it in errors; an error gives the line where the parser locates it.
pub fn read(text: &str, file: &str, format: Format) -> Result<Structure, SceneError> {
    let mut opts = pdbtbx::ReadOptions::new();
    opts.set_format(match format {
        Format::Pdb => pdbtbx::Format::Pdb,
        Format::Mmcif => pdbtbx::Format::Mmcif,
    })
    .set_level(pdbtbx::StrictnessLevel::Loose)
    .set_only_first_model(true)
    // Only the coordinate records (ATOM, HETATM, MODEL, TER, END): a surface needs nothing
    // else, and the other records of real files often break pdbtbx's stricter checks.
    .set_only_atomic_coords(true);
    let fixed;
    let text = match format {
        Format::Pdb => {
            fixed = tidy_pdb(text);
            fixed.as_str()
        }
        Format::Mmcif => text,
    };
    let pdb = match opts.read_raw(BufReader::new(text.as_bytes())) {
        Ok((pdb, _warnings)) => pdb,
        Err(errors) => return Err(structure_error(&errors, file)),
    };
    let mut chains = Vec::new();
    for chain in pdb.chains() {
        let mut atoms = Vec::new();
        let mut residues = 0;
        for (k, residue) in chain.residues().enumerate() {
            residues = k + 1;
            // The first alternate location only.
            let Some(conf) = residue.conformers().next() else {
                continue;
            };
            for a in conf.atoms() {
                let (x, y, z) = a.pos();
                let element = a
                    .element()
                    .map(|e| e.symbol().to_ascii_uppercase())
                    .unwrap_or_default();
                atoms.push(Atom {
                    pos: DVec3::new(x, y, z),
                    element,
                    residue: conf.name().trim().to_ascii_uppercase(),
                    residue_index: k,
                    hetero: a.hetero(),
                });
            }
        }
        let id = chain.id();
        chains.push(Chain {
            id: if id == BLANK_CHAIN { "" } else { id }.to_string(),
            atoms,
            residues,
        });
    }
    Ok(Structure { chains })
}

/// The chain id that stands for a blank one while pdbtbx reads the file.
const BLANK_CHAIN: &str = "~";

/// Two things of old or hand-made PDB files that pdbtbx misreads, mended in the coordinate
/// records (line by line, so errors keep their lines and columns):
/// - a blank chain id (column 22): pdbtbx puts such atoms (often the waters) into residues
///   of other chains with the same number; they get a chain of their own ([`BLANK_CHAIN`]);
/// - columns 73–80 that are not an element symbol and a charge (older files keep a segment
///   id and a line number there; newer ones may leave the element blank): they are blanked,
///   and the element is taken from the atom name's columns 13–14, where the format puts it.
fn tidy_pdb(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.split_inclusive('\n') {
        let coords = line.starts_with("ATOM  ") || line.starts_with("HETATM");
        if !coords || !line.is_ascii() {
            out.push_str(line);
            continue;
        }
        let body = line.trim_end_matches(['\n', '\r']);
        let mut b = body.as_bytes().to_vec();
        if b.len() > 21 && b[21] == b' ' {
            b[21] = BLANK_CHAIN.as_bytes()[0];
        }
        if b.len() > 16 {
            let field = |b: &[u8], r: std::ops::Range<usize>| {
                std::str::from_utf8(&b[r.start.min(b.len())..r.end.min(b.len())])
                    .unwrap_or("")
                    .trim()
                    .to_string()
            };
            let element = field(&b, 76..78);
            let charge = field(&b, 78..80);
            let element_ok =
                !element.is_empty() && pdbtbx::Element::from_symbol(&element).is_some();
            let cb = charge.as_bytes();
            let charge_ok = charge.is_empty()
                || (cb.len() == 2 && cb[0].is_ascii_digit() && matches!(cb[1], b'+' | b'-'));
            if !(element_ok && charge_ok) {
                // The element from the atom name's first two columns (13-14), where the PDB
                // format right-justifies it (" CA " is a carbon, "CA  " calcium; a digit
                // there, as in "1HG1", stands before a one-letter element).
                let name = &b[12..14];
                let sym: String = if name[0].is_ascii_digit() || name[0] == b' ' {
                    (name[1] as char).to_string()
                } else {
                    format!(
                        "{}{}",
                        name[0] as char,
                        (name[1] as char).to_ascii_lowercase()
                    )
                };
                b.resize(b.len().max(80), b' ');
                b[72..80].fill(b' ');
                let sym = sym.trim().to_ascii_uppercase();
                if pdbtbx::Element::from_symbol(&sym).is_some() {
                    let sb = sym.as_bytes();
                    b[78 - sb.len()..78].copy_from_slice(sb);
                }
            }
        }
        out.push_str(std::str::from_utf8(&b).expect("ASCII"));
        out.push_str(&line[body.len()..]);
    }
    out
}

/// The first error that stops the parser, located at its line.
fn structure_error(errors: &[pdbtbx::PDBError], file: &str) -> SceneError {
    let e = errors
        .iter()
        .find(|e| e.fails(pdbtbx::StrictnessLevel::Loose))
        .or(errors.first());
    let Some(e) = e else {
        return SceneError::new("the structure file could not be read").with_file(file);
    };
    let mut err = SceneError::new(format!(
        "{}: {}",
        e.short_description(),
        e.long_description()
    ))
    .with_file(file);
    if let Some((line, column)) = context_line(e.context()) {
        err = err.at(line, column);
    }
    err
}

/// The 1-based line and column of a parser error's context.
fn context_line(c: &pdbtbx::Context) -> Option<(usize, usize)> {
    use pdbtbx::Context as C;
    match c {
        C::FullLine { linenumber, .. } => Some((*linenumber, 1)),
        C::Line {
            linenumber, offset, ..
        } => Some((*linenumber, offset + 1)),
        C::Range {
            start_linenumber,
            offset,
            ..
        } => Some((*start_linenumber, offset + 1)),
        C::RangeHighlights {
            start_linenumber,
            highlights,
            ..
        } => Some(
            highlights
                .first()
                .map_or((*start_linenumber, 1), |&(l, col, _)| {
                    (start_linenumber + l, col + 1)
                }),
        ),
        C::Multiple { contexts } => contexts.iter().find_map(|(_, c)| context_line(c)),
        C::None | C::Show { .. } => None,
    }
}

impl Structure {
    /// The selected atoms of each selected chain (chains left empty are dropped).
    pub fn select(&self, o: &Options) -> Vec<(&Chain, Vec<&Atom>)> {
        self.chains
            .iter()
            .filter(|c| o.chains.as_ref().is_none_or(|ids| ids.contains(&c.id)))
            .map(|c| {
                let atoms = c
                    .atoms
                    .iter()
                    .filter(|a| {
                        if a.is_water() {
                            o.waters
                        } else if a.is_hydrogen() {
                            o.hydrogens
                        } else {
                            !a.hetero || o.hetero
                        }
                    })
                    .collect::<Vec<_>>();
                (c, atoms)
            })
            .filter(|(_, a)| !a.is_empty())
            .collect()
    }

    /// The scene of the selected atoms: one object per chain (named `chain_ID`), the union of
    /// them, framed into [-1, 1]³ ([`FILL`]). Errors: nothing selected, bad parameters, more
    /// atoms or chains than a scene holds.
    pub fn scene(&self, name: &str, o: &Options) -> Result<Scene, SceneError> {
        let objects = self
            .terms(o)?
            .into_iter()
            .map(|c| {
                let mut form = FreeForm::new(Quadric::constant(-o.threshold));
                form.perturbations = c
                    .terms
                    .iter()
                    .map(|t| Perturbation {
                        quadric: Quadric::sphere(t.center, t.radius),
                        form_factor: t.form_factor,
                    })
                    .collect();
                if c.term_colors {
                    form.colors = Some(c.terms.iter().map(|t| t.color).collect());
                }
                Object {
                    name: Some(c.name),
                    color: c.color,
                    form,
                }
            })
            .collect();
        Ok(Scene::new(name, objects))
    }

    /// The terms of [`Self::scene`], chain by chain, in scene units (what `fbs import`
    /// writes).
    pub fn terms(&self, o: &Options) -> Result<Vec<ChainTerms>, SceneError> {
        if !(o.blend > 1.0 && o.blend.is_finite()) {
            return Err(SceneError::new(format!(
                "the blend factor must be greater than 1, found {}",
                o.blend
            )));
        }
        if !(o.threshold > 0.0 && o.threshold.is_finite()) {
            return Err(SceneError::new(format!(
                "the threshold must be positive, found {}",
                o.threshold
            )));
        }
        let chains = self.select(o);
        if chains.is_empty() {
            let ids: Vec<&str> = self.chains.iter().map(|c| c.id.as_str()).collect();
            return Err(
                SceneError::new("no atoms selected").with_hint(if ids.is_empty() {
                    "the file has no atoms".to_string()
                } else {
                    format!("the file's chains: {}", ids.join(", "))
                }),
            );
        }
        let atoms: usize = chains.iter().map(|(_, a)| a.len()).sum();
        let max = crate::load::MAX_PERTURBATIONS;
        if atoms > max {
            return Err(SceneError::new(format!(
                "too many atoms: {atoms} selected (a scene holds at most {max} perturbations)"
            ))
            .with_hint("select chains, or leave out waters, hydrogens or hetero groups"));
        }
        if chains.len() > crate::load::MAX_OBJECTS {
            return Err(SceneError::new(format!(
                "too many chains: {} (a scene holds at most {} objects)",
                chains.len(),
                crate::load::MAX_OBJECTS
            )));
        }
        // The box of every atom's support.
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for a in chains.iter().flat_map(|(_, a)| a.iter()) {
            let r = o.blend * vdw_radius(&a.element);
            for j in 0..3 {
                lo[j] = lo[j].min(a.pos[j] - r);
                hi[j] = hi[j].max(a.pos[j] + r);
            }
        }
        let centre = [0, 1, 2].map(|j| 0.5 * (lo[j] + hi[j]));
        let side = (0..3).map(|j| hi[j] - lo[j]).fold(0.0, f64::max);
        let s = 2.0 * FILL / side;
        let mut out: Vec<ChainTerms> = Vec::with_capacity(chains.len());
        for (k, (chain, atoms)) in chains.iter().enumerate() {
            let terms = atoms
                .iter()
                .map(|a| {
                    let r = vdw_radius(&a.element) * s;
                    let k3 = (o.blend * o.blend - 1.0) * r * r;
                    Term {
                        center: DVec3::from_array([0, 1, 2].map(|j| (a.pos[j] - centre[j]) * s)),
                        radius: o.blend * r,
                        form_factor: o.threshold / (k3 * k3 * k3),
                        color: match o.color {
                            ColorBy::Element => DVec3::from_array(linear(cpk_color(&a.element))),
                            ColorBy::Residue => {
                                let n = chain.residues.max(2) - 1;
                                DVec3::from_array(spectrum(a.residue_index as f64 / n as f64))
                            }
                            ColorBy::Chain => DVec3::from_array(linear(
                                tables::CHAIN_COLORS[k % tables::CHAIN_COLORS.len()],
                            )),
                        },
                    }
                })
                .collect();
            let (color, term_colors) = match o.color {
                ColorBy::Chain => (
                    linear(tables::CHAIN_COLORS[k % tables::CHAIN_COLORS.len()]),
                    false,
                ),
                _ => (linear(cpk_color("C")), true),
            };
            let taken: Vec<&str> = out.iter().map(|c| c.name.as_str()).collect();
            out.push(ChainTerms {
                name: unique_name(&chain.id, k, &taken),
                color: DVec3::from_array(color),
                term_colors,
                terms,
            });
        }
        Ok(out)
    }

    /// Number of atoms in the file (every chain, before selection).
    pub fn atom_count(&self) -> usize {
        self.chains.iter().map(|c| c.atoms.len()).sum()
    }
}

/// `chain_ID` when the id is made of letters and digits and not yet taken, else `chain_K`
/// (K the chain's position) with a suffix if needed.
fn unique_name(id: &str, k: usize, taken: &[&str]) -> String {
    let plain = format!("chain_{id}");
    if !id.is_empty() && crate::load::is_valid_name(&plain) && !taken.contains(&plain.as_str()) {
        return plain;
    }
    let mut n = format!("chain_{k}");
    while taken.contains(&n.as_str()) {
        n.push('_');
    }
    n
}

/// Load a structure file as a scene with the given options (the scene is named after the
/// file stem). The file is read like a scene file (at most
/// [`MAX_FILE_BYTES`](crate::load::MAX_FILE_BYTES), UTF-8).
pub fn load(path: &std::path::Path, o: &Options) -> Result<Scene, SceneError> {
    let (text, file, name) = crate::load::read_named_text(path, "structure file")?;
    let format = Format::of_path(&file).unwrap_or(Format::Pdb);
    read(&text, &file, format)?
        .scene(&name, o)
        .map_err(|e| e.with_file(file))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = "\
ATOM      1  N   ALA A   1       0.000   0.000   0.000  1.00  0.00           N
ATOM      2  CA  ALA A   1       1.458   0.000   0.000  1.00  0.00           C
HETATM    3  O   HOH A 101       5.000   5.000   5.000  1.00  0.00           O
ATOM      4  C   GLY B   1      10.000   0.000   0.000  1.00  0.00           C
END
";

    #[test]
    fn atoms_chains_and_selection() {
        let s = read(TWO, "two.pdb", Format::Pdb).unwrap();
        assert_eq!(s.chains.len(), 2);
        assert_eq!(s.atom_count(), 4);
        let scene = s.scene("two", &Options::default()).unwrap();
        // The water is left out by default.
        assert_eq!(scene.objects.len(), 2);
        assert_eq!(scene.objects[0].form.perturbations.len(), 2);
        assert_eq!(scene.objects[0].name.as_deref(), Some("chain_A"));
        let with_water = Options {
            waters: true,
            ..Options::default()
        };
        assert_eq!(
            s.scene("two", &with_water).unwrap().objects[0]
                .form
                .perturbations
                .len(),
            3
        );
        let only_b = Options {
            chains: Some(vec!["B".into()]),
            ..Options::default()
        };
        assert_eq!(s.scene("two", &only_b).unwrap().objects.len(), 1);
        let none = Options {
            chains: Some(vec!["Z".into()]),
            ..Options::default()
        };
        let e = s.scene("two", &none).unwrap_err();
        assert!(e.to_string().contains("A, B"), "{e}");
    }

    #[test]
    fn an_atom_alone_crosses_zero_at_its_radius() {
        let one =
            "ATOM      1  N   ALA A   1       3.000  -2.000   1.000  1.00  0.00           N\nEND\n";
        let s = read(one, "one.pdb", Format::Pdb).unwrap();
        let scene = s.scene("one", &Options::default()).unwrap();
        let f = &scene.objects[0].form;
        // Framed: the support (1.5 r) spans FILL of [-1, 1], centred at the origin.
        let r = FILL / 1.5;
        assert!(f.eval(DVec3::ZERO) > 0.0);
        assert!(f.eval(DVec3::new(r * (1.0 - 1e-9), 0.0, 0.0)) > 0.0);
        assert!(f.eval(DVec3::new(0.0, r * (1.0 + 1e-9), 0.0)) < 0.0);
        assert_eq!(
            scene.objects[0].form.colors.as_deref(),
            Some(&[DVec3::from_array(linear(0x3050F8))][..])
        );
    }

    #[test]
    fn old_columns_and_blank_chains_are_mended() {
        // Columns 73-80 hold a segment id and a line number; the waters have no chain id and
        // residue numbers that chain A also has.
        let old = "\
ATOM      1  CA  ALA A   1       0.000   0.000   0.000  1.00  0.00      1HPV 186
ATOM      2  N   ALA A   1       1.000   0.000   0.000  1.00  0.00      1HPV 187
HETATM    3 CA   CA  A   2       4.000   0.000   0.000  1.00  0.00      1HPV 188
HETATM    4  O   HOH     1       5.000   5.000   5.000  1.00  0.00           O
END
";
        let s = read(old, "old.pdb", Format::Pdb).unwrap();
        let elements: Vec<&str> = s.chains[0]
            .atoms
            .iter()
            .map(|a| a.element.as_str())
            .collect();
        assert_eq!(elements, ["C", "N", "CA"]);
        assert_eq!(s.chains.len(), 2);
        assert_eq!(s.chains[1].id, "");
        assert!(s.chains[1].atoms[0].is_water());
    }

    #[test]
    fn malformed_lines_are_located() {
        let bad = "\
ATOM      1  N   ALA A   1       0.000   0.000   0.000  1.00  0.00           N
ATOM      2  CA  ALA A   1       1.4x8   0.000   0.000  1.00  0.00           C
END
";
        let e = read(bad, "bad.pdb", Format::Pdb).unwrap_err();
        assert_eq!(e.file.as_deref(), Some("bad.pdb"));
        assert_eq!(e.line, Some(2), "{e}");
    }
}
