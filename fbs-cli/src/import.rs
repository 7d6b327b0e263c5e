//! `fbs import`: a structure file (PDB, mmCIF) written as the equivalent scene file, every
//! atom an explicit perturbation, for editing.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Args;
use fbs_core::molecule::{self, ColorBy, Options};

use crate::CliError;

/// The selection and surface options of a structure (docs/molecules.md).
#[derive(Args, Debug, Clone)]
pub struct MoleculeArgs {
    /// Include waters.
    #[arg(long)]
    pub waters: bool,
    /// Leave out hydrogens.
    #[arg(long)]
    pub no_hydrogens: bool,
    /// Leave out hetero groups (ligands, ions; waters have their own switch).
    #[arg(long)]
    pub no_hetero: bool,
    /// Only these chains, by id (comma-separated: A,B).
    #[arg(long, value_delimiter = ',')]
    pub chains: Option<Vec<String>>,
    /// Colouring: element (CPK), chain or residue (a spectrum along each chain).
    #[arg(long, default_value = "element")]
    pub color: String,
    /// Blend factor: an atom's support reaches this many van der Waals radii (> 1).
    #[arg(long, default_value_t = 1.5)]
    pub blend: f64,
    /// Threshold c of the base -c (> 0).
    #[arg(long, default_value_t = 0.05)]
    pub threshold: f64,
}

impl MoleculeArgs {
    /// The options these flags give.
    pub fn options(&self) -> Result<Options, CliError> {
        let color = ColorBy::from_name(&self.color).ok_or_else(|| {
            CliError::input(format!(
                "--color: unknown colouring `{}` (one of {})",
                self.color,
                ColorBy::NAMES.join(", ")
            ))
        })?;
        Ok(Options {
            waters: self.waters,
            hydrogens: !self.no_hydrogens,
            hetero: !self.no_hetero,
            chains: self.chains.clone(),
            color,
            blend: self.blend,
            threshold: self.threshold,
        })
    }
}

#[derive(Args, Debug)]
pub struct ImportArgs {
    /// Structure file: .pdb, .ent, .cif or .mmcif.
    pub file: PathBuf,
    /// The scene file to write.
    #[arg(short, long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub molecule: MoleculeArgs,
}

pub fn import(a: ImportArgs) -> Result<(), CliError> {
    let shown = a.file.display().to_string();
    let Some(format) = molecule::Format::of_path(&shown) else {
        return Err(CliError::input(format!(
            "{shown}: not a structure file (.pdb, .ent, .cif or .mmcif)"
        )));
    };
    let opts = a.molecule.options()?;
    let text = crate::textfile::read_bounded(
        &a.file,
        fbs_core::load::MAX_FILE_BYTES as u64,
        "structure file",
    )?;
    let structure = molecule::read(&text, &shown, format).map_err(CliError::input)?;
    let chains = structure
        .terms(&opts)
        .map_err(|e| CliError::input(e.with_file(shown.clone())))?;
    let toml = scene_text(&shown, &opts, &chains);
    fbs_core::output::write_atomic(&a.output, toml.as_bytes())
        .map_err(|e| CliError::failure(format!("{}: {e}", a.output.display())))?;
    let atoms: usize = chains.iter().map(|c| c.terms.len()).sum();
    eprintln!(
        "wrote {}: {atoms} atoms in {} chain object{}",
        a.output.display(),
        chains.len(),
        if chains.len() == 1 { "" } else { "s" }
    );
    Ok(())
}

/// Numbers as Rust prints them: the shortest text that parses back to the same f64, so the
/// scene file gives the same scene bit for bit.
fn v3(v: glam::DVec3) -> String {
    format!("[{:?}, {:?}, {:?}]", v[0], v[1], v[2])
}

fn scene_text(source: &str, o: &Options, chains: &[molecule::ChainTerms]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# {source} as a scene: one object per chain on the base -c (c = {:?}), one\n\
         # perturbation per atom (support {:?} x its van der Waals radius), colours by {}.\n\
         # Written by `fbs import`; see docs/molecules.md.",
        o.threshold,
        o.blend,
        o.color.name()
    );
    for c in chains {
        let _ = writeln!(s, "\n[[object]]\nname = \"{}\"", c.name);
        let _ = writeln!(s, "color = {}", v3(c.color));
        let _ = writeln!(s, "base = \"{:?}\"", -o.threshold);
        for t in &c.terms {
            let _ = writeln!(
                s,
                "\n[[object.perturbation]]\nquadric = {{ sphere = {{ center = {}, radius = {:?} }} }}\nform_factor = {:?}",
                v3(t.center),
                t.radius,
                t.form_factor
            );
            if c.term_colors {
                let _ = writeln!(s, "color = {}", v3(t.color));
            }
        }
    }
    s
}
