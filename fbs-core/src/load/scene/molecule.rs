//! The `[molecule]` table (docs/scene-format.md): a structure file's atoms as objects of the
//! scene, one per chain ([`crate::molecule`]).

use std::ops::Range;

use toml_edit::Value;

use super::{list, Ctx, Tab, MAX_OBJECTS, MAX_PERTURBATIONS, R};
use crate::model::Object;
use crate::molecule::{ColorBy, Options};

/// A read `[molecule]` table: the objects of its structure, and where the table is.
pub(super) struct MoleculeAt {
    objects: Vec<Object>,
    span: Option<Range<usize>>,
    path: String,
}

const KEYS: &[&str] = &[
    "path",
    "waters",
    "hydrogens",
    "hetero",
    "chains",
    "color",
    "blend",
    "threshold",
];

impl<'a> Ctx<'a> {
    fn flag(&self, t: &Tab<'a>, k: &str, default: bool) -> R<bool> {
        match t.get(k) {
            None => Ok(default),
            Some(n) => match n.value() {
                Some(Value::Boolean(b)) => Ok(*b.value()),
                _ => Err(self.wrong_type(n, &t.child(k), "true or false")),
            },
        }
    }

    /// The `[molecule]` table, its structure read (the path relative to the scene file).
    pub(super) fn molecule(&self, root: &Tab<'a>) -> R<Option<MoleculeAt>> {
        let Some(t) = self.sub(root, "molecule")? else {
            return Ok(None);
        };
        self.check_keys(&t, KEYS)?;
        let d = Options::default();
        let pn = t.get("path").ok_or_else(|| {
            self.missing(
                &t,
                "path",
                "a [molecule] table needs the structure file's path",
            )
            .with_hint(
                "path = \"1hpv.pdb\" (relative to the scene file; .pdb, .ent, .cif or .mmcif)",
            )
        })?;
        let rel = self.string(pn, &t.child("path"))?;
        let Some(format) = crate::molecule::Format::of_path(rel) else {
            return Err(self
                .err(
                    pn.span(),
                    &t.child("path"),
                    format!("`{rel}` is not a structure file"),
                )
                .with_hint("a .pdb, .ent, .cif or .mmcif file"));
        };
        let chains = match t.get("chains") {
            None => None,
            Some(n) => {
                let path = t.child("chains");
                let items = n.array().filter(|_| n.value().is_some()).ok_or_else(|| {
                    self.wrong_type(n, &path, "an array of chain ids, like [\"A\", \"B\"]")
                })?;
                let mut ids = Vec::with_capacity(items.len());
                for (i, it) in items.iter().enumerate() {
                    ids.push(self.string(*it, &format!("{path}[{i}]"))?.to_string());
                }
                Some(ids)
            }
        };
        let color = match t.get("color") {
            None => d.color,
            Some(n) => {
                let s = self.string(n, &t.child("color"))?;
                ColorBy::from_name(s).ok_or_else(|| {
                    self.err(
                        n.span(),
                        &t.child("color"),
                        format!("unknown colouring `{s}`"),
                    )
                    .with_hint(format!("one of {}", list(ColorBy::NAMES)))
                })?
            }
        };
        let num = |k: &str, default: f64| -> R<f64> {
            match t.get(k) {
                None => Ok(default),
                Some(n) => self.num_lit(n, &t.child(k)),
            }
        };
        let opts = Options {
            waters: self.flag(&t, "waters", d.waters)?,
            hydrogens: self.flag(&t, "hydrogens", d.hydrogens)?,
            hetero: self.flag(&t, "hetero", d.hetero)?,
            chains,
            color,
            blend: num("blend", d.blend)?,
            threshold: num("threshold", d.threshold)?,
        };
        let at = |k: &str, e: crate::load::SceneError| {
            let span = t.get(k).and_then(|n| n.span()).or(t.span.clone());
            let mut e2 = self.err(span, &t.child(k), e.message.clone());
            e2.hint = e.hint;
            e2
        };
        if !(opts.blend > 1.0 && opts.blend.is_finite()) {
            return Err(at(
                "blend",
                crate::load::SceneError::new(format!(
                    "the blend factor must be greater than 1, found {}",
                    opts.blend
                ))
                .with_hint("1.5 is the usual"),
            ));
        }
        if !(opts.threshold > 0.0 && opts.threshold.is_finite()) {
            return Err(at(
                "threshold",
                crate::load::SceneError::new(format!(
                    "the threshold must be positive, found {}",
                    opts.threshold
                ))
                .with_hint("0.05 is the default"),
            ));
        }
        let file = std::path::Path::new(self.file)
            .parent()
            .unwrap_or(std::path::Path::new(""))
            .join(rel);
        // Errors in the structure itself name the structure file and its line.
        let (text, shown, _) = crate::load::read_named_text(&file, "structure file")?;
        let structure = crate::molecule::read(&text, &shown, format)?;
        let scene = structure.scene("molecule", &opts).map_err(|e| {
            let mut e2 = self.err(t.span.clone(), &t.path, e.message.clone());
            e2.hint = e.hint.clone();
            e2
        })?;
        Ok(Some(MoleculeAt {
            objects: scene.objects,
            span: t.span.clone(),
            path: t.path.clone(),
        }))
    }

    /// Append a molecule's objects to the scene's (they are never morph sources).
    pub(super) fn add_molecule(
        &mut self,
        m: MoleculeAt,
        objects: &mut Vec<Object>,
        sources: &mut Vec<bool>,
    ) -> R<()> {
        let atoms: usize = m.objects.iter().map(|o| o.form.perturbations.len()).sum();
        if self.perturbations + atoms > MAX_PERTURBATIONS {
            return Err(self.err(
                m.span,
                &m.path,
                format!(
                    "too many perturbations: {} in the objects and {atoms} atoms (at most {MAX_PERTURBATIONS} per scene)",
                    self.perturbations
                ),
            ));
        }
        if objects.len() + m.objects.len() > MAX_OBJECTS {
            return Err(self.err(
                m.span,
                &m.path,
                format!(
                    "too many objects: {} and {} chains (at most {MAX_OBJECTS})",
                    objects.len(),
                    m.objects.len()
                ),
            ));
        }
        self.perturbations += atoms;
        for o in m.objects {
            if let Some(name) = &o.name {
                if objects.iter().any(|p| p.name.as_ref() == Some(name)) {
                    return Err(self
                        .err(
                            m.span.clone(),
                            &m.path,
                            format!("duplicate object name `{name}`"),
                        )
                        .with_hint(
                            "the molecule's chains are named chain_ID; rename the [[object]]",
                        ));
                }
            }
            objects.push(o);
            sources.push(false);
        }
        Ok(())
    }
}
