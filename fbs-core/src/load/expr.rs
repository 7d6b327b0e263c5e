//! Polynomial expressions in x, y, z, expanded exactly into a [`Quadric`].
//!
//! Grammar (whitespace anywhere between tokens):
//!
//! ```text
//! sum     := product (('+' | '-') product)*
//! product := unary (('*' | '/') unary)*      the right side of '/' must be a constant
//! unary   := ('-' | '+') unary | power
//! power   := atom ('^' INTEGER)?             a non-negative integer literal, at most 64
//! atom    := NUMBER | 'x' | 'y' | 'z' | '(' sum ')'
//! NUMBER  := 2 | 0.5 | .5 | 5. | 1e-3 | 2.5E+4
//! ```
//!
//! `-x^2` is `-(x^2)`; `^` does not chain (`(x^2)^2` does). The expression is expanded into a
//! sparse polynomial (a map from monomials to coefficients); intermediate products above degree
//! [`MAX_INTERMEDIATE_DEGREE`] are rejected as soon as they appear, so that
//! `(x+y+z)^1000000` fails at once. Terms that cancel (`x^3 - x^3`, or up to rounding:
//! `(x + 0.1)^3 - x^3 - 0.3 x^2`) vanish; the result must then have degree at most 2, and the
//! first term of higher degree is named in the error (`x^2*y`).
//!
//! Cancellation is decided in floating point with a rounding-error bound: each coefficient
//! carries the sum of the magnitudes of its contributions, and a coefficient smaller than
//! `1000 ε` times that sum is taken as exactly zero.

use std::collections::BTreeMap;

use crate::quadric::{coef, Quadric};

/// An error in an expression: a byte offset into it and what went wrong (and what was expected).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message} (at offset {offset})")]
pub struct ExprError {
    /// Byte offset into the expression where the problem is.
    pub offset: usize,
    /// What went wrong, and what would be valid.
    pub message: String,
}

impl ExprError {
    pub(crate) fn new(offset: usize, message: impl Into<String>) -> Self {
        ExprError {
            offset,
            message: message.into(),
        }
    }
}

/// Longest expression string accepted, in characters.
pub const MAX_EXPR_LEN: usize = 10_000;
/// Deepest nesting of parentheses and unary signs accepted.
pub const MAX_NESTING: usize = 256;
/// Largest exponent accepted after `^`.
pub const MAX_EXPONENT: u64 = 64;
/// Highest degree an intermediate result may reach (the final one must be at most 2).
pub const MAX_INTERMEDIATE_DEGREE: u32 = 12;

/// Exponents of x, y and z.
type Mono = [u8; 3];

/// A coefficient with the sum of the magnitudes of its contributions (for cancellation).
#[derive(Clone, Copy, Debug)]
struct Coef {
    v: f64,
    mag: f64,
}

/// A sparse polynomial.
#[derive(Clone, Debug, Default)]
struct Poly(BTreeMap<Mono, Coef>);

const CANCEL: f64 = 1000.0 * f64::EPSILON;

fn deg(m: &Mono) -> u32 {
    m.iter().map(|&e| e as u32).sum()
}

/// `x^2*y`, `x*y*z`, `1` for the constant monomial.
fn mono_name(m: &Mono) -> String {
    let mut parts = Vec::new();
    for (i, v) in ["x", "y", "z"].iter().enumerate() {
        match m[i] {
            0 => {}
            1 => parts.push(v.to_string()),
            e => parts.push(format!("{v}^{e}")),
        }
    }
    if parts.is_empty() {
        "1".into()
    } else {
        parts.join("*")
    }
}

impl Poly {
    fn constant(v: f64) -> Poly {
        let mut p = Poly::default();
        p.insert([0; 3], Coef { v, mag: v.abs() });
        p
    }

    fn var(i: usize) -> Poly {
        let mut m = [0; 3];
        m[i] = 1;
        let mut p = Poly::default();
        p.insert(m, Coef { v: 1.0, mag: 1.0 });
        p
    }

    /// Insert, dropping terms that are zero or cancelled.
    fn insert(&mut self, m: Mono, c: Coef) {
        if c.v == 0.0 || c.v.abs() <= CANCEL * c.mag {
            self.0.remove(&m);
        } else {
            self.0.insert(m, c);
        }
    }

    fn degree(&self) -> u32 {
        self.0.keys().map(deg).max().unwrap_or(0)
    }

    /// The constant value, if the polynomial has no other term.
    fn as_constant(&self) -> Option<f64> {
        if self.0.keys().all(|m| *m == [0; 3]) {
            Some(self.0.get(&[0; 3]).map_or(0.0, |c| c.v))
        } else {
            None
        }
    }

    fn is_finite(&self) -> bool {
        self.0
            .values()
            .all(|c| c.v.is_finite() && c.mag.is_finite())
    }

    fn add(mut self, o: &Poly, sign: f64) -> Poly {
        for (m, c) in &o.0 {
            let e = self.0.get(m).copied().unwrap_or(Coef { v: 0.0, mag: 0.0 });
            self.insert(
                *m,
                Coef {
                    v: e.v + sign * c.v,
                    mag: e.mag + c.mag,
                },
            );
        }
        self
    }

    fn mul(&self, o: &Poly) -> Poly {
        let mut acc: BTreeMap<Mono, Coef> = BTreeMap::new();
        for (ma, ca) in &self.0 {
            for (mb, cb) in &o.0 {
                let m = [ma[0] + mb[0], ma[1] + mb[1], ma[2] + mb[2]];
                let e = acc.entry(m).or_insert(Coef { v: 0.0, mag: 0.0 });
                e.v += ca.v * cb.v;
                e.mag += ca.mag * cb.mag;
            }
        }
        let mut p = Poly::default();
        for (m, c) in acc {
            p.insert(m, c);
        }
        p
    }

    fn scale(mut self, k: f64) -> Poly {
        for c in self.0.values_mut() {
            c.v *= k;
            c.mag *= k.abs();
        }
        self.0.retain(|_, c| c.v != 0.0);
        self
    }

    fn coefficient(&self, m: Mono) -> f64 {
        self.0.get(&m).map_or(0.0, |c| c.v)
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Tok {
    Num(f64, bool),
    Var(usize),
    Plus,
    Minus,
    Star,
    Slash,
    Caret,
    LParen,
    RParen,
    End,
}

struct Parser<'a> {
    src: &'a str,
    pos: usize,
    /// The current token, its start and end.
    tok: Tok,
    start: usize,
    end: usize,
    depth: usize,
}

fn describe(src: &str, start: usize, end: usize, tok: Tok) -> String {
    match tok {
        Tok::End => "the end of the expression".into(),
        _ => format!("`{}`", &src[start..end]),
    }
}

impl<'a> Parser<'a> {
    fn new(src: &'a str) -> Result<Self, ExprError> {
        let mut p = Parser {
            src,
            pos: 0,
            tok: Tok::End,
            start: 0,
            end: 0,
            depth: 0,
        };
        p.bump()?;
        Ok(p)
    }

    fn found(&self) -> String {
        describe(self.src, self.start, self.end, self.tok)
    }

    /// Read the next token.
    fn bump(&mut self) -> Result<(), ExprError> {
        let b = self.src.as_bytes();
        while self.pos < b.len() && (b[self.pos] as char).is_ascii_whitespace() {
            self.pos += 1;
        }
        self.start = self.pos;
        if self.pos >= b.len() {
            self.tok = Tok::End;
            self.end = self.pos;
            return Ok(());
        }
        let c = b[self.pos];
        let single = match c {
            b'+' => Some(Tok::Plus),
            b'-' => Some(Tok::Minus),
            b'*' => Some(Tok::Star),
            b'/' => Some(Tok::Slash),
            b'^' => Some(Tok::Caret),
            b'(' => Some(Tok::LParen),
            b')' => Some(Tok::RParen),
            _ => None,
        };
        if let Some(t) = single {
            self.pos += 1;
            self.end = self.pos;
            self.tok = t;
            return Ok(());
        }
        if c.is_ascii_digit() || c == b'.' {
            let s = self.pos;
            let mut i = s;
            let mut int = true;
            while i < b.len() && b[i].is_ascii_digit() {
                i += 1;
            }
            if i < b.len() && b[i] == b'.' {
                int = false;
                i += 1;
                while i < b.len() && b[i].is_ascii_digit() {
                    i += 1;
                }
            }
            let mantissa_digits = b[s..i].iter().any(|d| d.is_ascii_digit());
            if !mantissa_digits {
                return Err(ExprError::new(
                    s,
                    "expected a number: a `.` must be next to digits (`.5`, `0.5`)",
                ));
            }
            if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
                let mut j = i + 1;
                if j < b.len() && (b[j] == b'+' || b[j] == b'-') {
                    j += 1;
                }
                let ds = j;
                while j < b.len() && b[j].is_ascii_digit() {
                    j += 1;
                }
                if j == ds {
                    return Err(ExprError::new(
                        i,
                        "expected the digits of an exponent after `e` (as in `1e-3`)",
                    ));
                }
                int = false;
                i = j;
            }
            let text = &self.src[s..i];
            let v: f64 = text
                .parse()
                .map_err(|_| ExprError::new(s, format!("`{text}` is not a valid number")))?;
            if !v.is_finite() {
                return Err(ExprError::new(
                    s,
                    format!("number `{text}` is out of range"),
                ));
            }
            self.pos = i;
            self.end = i;
            self.tok = Tok::Num(v, int);
            return Ok(());
        }
        let ch = self.src[self.pos..].chars().next().expect("not at end");
        if ch.is_alphabetic() || ch == '_' {
            let s = self.pos;
            let len: usize = self.src[s..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .map(char::len_utf8)
                .sum();
            let word = &self.src[s..s + len];
            let var = match word {
                "x" => Some(0),
                "y" => Some(1),
                "z" => Some(2),
                _ => None,
            };
            return match var {
                Some(v) => {
                    self.pos = s + len;
                    self.end = self.pos;
                    self.tok = Tok::Var(v);
                    Ok(())
                }
                None => {
                    let mut msg = format!("unknown name `{word}`: the variables are x, y and z");
                    if word.len() > 1 && word.chars().all(|c| matches!(c, 'x' | 'y' | 'z')) {
                        let spelled: Vec<String> = word.chars().map(String::from).collect();
                        msg.push_str(&format!(" (write `{}`)", spelled.join("*")));
                    }
                    Err(ExprError::new(s, msg))
                }
            };
        }
        Err(ExprError::new(
            self.pos,
            format!(
                "unexpected character `{ch}`: expected a number, x, y, z, an operator (+ - * / ^) or a parenthesis"
            ),
        ))
    }

    fn enter(&mut self) -> Result<(), ExprError> {
        self.depth += 1;
        if self.depth > MAX_NESTING {
            return Err(ExprError::new(
                self.start,
                format!("the expression nests too deeply (more than {MAX_NESTING} levels)"),
            ));
        }
        Ok(())
    }

    /// `sum`; with `terms`, record each top-level term's start and value.
    fn sum(&mut self, mut terms: Option<&mut Vec<(usize, Poly)>>) -> Result<Poly, ExprError> {
        let s = self.start;
        let first = self.product()?;
        if let Some(t) = terms.as_deref_mut() {
            t.push((s, first.clone()));
        }
        let mut acc = first;
        loop {
            let sign = match self.tok {
                Tok::Plus => 1.0,
                Tok::Minus => -1.0,
                _ => return Ok(acc),
            };
            self.bump()?;
            let s = self.start;
            let rhs = self.product()?;
            if let Some(t) = terms.as_deref_mut() {
                t.push((s, rhs.clone().scale(sign)));
            }
            acc = acc.add(&rhs, sign);
            if !acc.is_finite() {
                return Err(ExprError::new(
                    s,
                    "the value overflows (a coefficient is not finite)",
                ));
            }
        }
    }

    fn product(&mut self) -> Result<Poly, ExprError> {
        let mut acc = self.unary()?;
        loop {
            let (op, at) = match self.tok {
                Tok::Star => (Tok::Star, self.start),
                Tok::Slash => (Tok::Slash, self.start),
                Tok::Num(..) | Tok::Var(_) | Tok::LParen => {
                    return Err(ExprError::new(
                        self.start,
                        format!(
                            "expected an operator (+ - * / ^), `)` or the end, found {} (multiplication is written `*`, as in `2*x`)",
                            self.found()
                        ),
                    ))
                }
                _ => return Ok(acc),
            };
            self.bump()?;
            if op == Tok::Star && self.tok == Tok::Star {
                return Err(ExprError::new(
                    self.start,
                    "unexpected `*`: powers are written `^`, as in `x^2`",
                ));
            }
            let rs = self.start;
            let rhs = self.unary()?;
            acc = if op == Tok::Star {
                let d = acc.degree() + rhs.degree();
                if d > MAX_INTERMEDIATE_DEGREE {
                    return Err(ExprError::new(
                        at,
                        format!(
                            "degree too high: this product has degree {d} (intermediate results may reach degree {MAX_INTERMEDIATE_DEGREE}, a quadric has degree at most 2)"
                        ),
                    ));
                }
                acc.mul(&rhs)
            } else {
                let k = rhs.as_constant().ok_or_else(|| {
                    ExprError::new(
                        rs,
                        "division is only by a number (or a constant expression), not by x, y or z",
                    )
                })?;
                if k == 0.0 {
                    return Err(ExprError::new(rs, "division by zero"));
                }
                acc.scale(1.0 / k)
            };
            if !acc.is_finite() {
                return Err(ExprError::new(
                    at,
                    "the value overflows (a coefficient is not finite)",
                ));
            }
        }
    }

    fn unary(&mut self) -> Result<Poly, ExprError> {
        match self.tok {
            Tok::Minus | Tok::Plus => {
                let neg = self.tok == Tok::Minus;
                self.enter()?;
                self.bump()?;
                let v = self.unary()?;
                self.depth -= 1;
                Ok(if neg { v.scale(-1.0) } else { v })
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<Poly, ExprError> {
        let base = self.atom()?;
        if self.tok != Tok::Caret {
            return Ok(base);
        }
        let at = self.start;
        self.bump()?;
        let n = match self.tok {
            Tok::Num(_, true) => {
                let text = &self.src[self.start..self.end];
                match text.parse::<u64>() {
                    Ok(n) if n <= MAX_EXPONENT => n as u32,
                    _ => {
                        return Err(ExprError::new(
                            self.start,
                            format!("exponent {text} is too large (at most {MAX_EXPONENT})"),
                        ))
                    }
                }
            }
            Tok::Num(_, false) => {
                return Err(ExprError::new(
                    self.start,
                    format!(
                        "the exponent must be a non-negative integer (as in `x^2`), found {}",
                        self.found()
                    ),
                ))
            }
            _ => {
                return Err(ExprError::new(
                    self.start,
                    format!(
                    "expected a non-negative integer exponent after `^` (as in `x^2`), found {}",
                    self.found()
                ),
                ))
            }
        };
        let es = self.start;
        self.bump()?;
        if self.tok == Tok::Caret {
            return Err(ExprError::new(
                self.start,
                "`^` does not chain: use parentheses, as in `(x^2)^2`",
            ));
        }
        let p = if let Some(c) = base.as_constant() {
            Poly::constant(c.powi(n as i32))
        } else {
            let d = base.degree() as u64 * n as u64;
            if d > MAX_INTERMEDIATE_DEGREE as u64 {
                return Err(ExprError::new(
                    at,
                    format!(
                        "degree too high: this power has degree {d} (intermediate results may reach degree {MAX_INTERMEDIATE_DEGREE}, a quadric has degree at most 2)"
                    ),
                ));
            }
            let mut acc = Poly::constant(1.0);
            for _ in 0..n {
                acc = acc.mul(&base);
            }
            acc
        };
        if !p.is_finite() {
            return Err(ExprError::new(
                es,
                "the value overflows (a coefficient is not finite)",
            ));
        }
        Ok(p)
    }

    fn atom(&mut self) -> Result<Poly, ExprError> {
        match self.tok {
            Tok::Num(v, _) => {
                self.bump()?;
                Ok(Poly::constant(v))
            }
            Tok::Var(i) => {
                self.bump()?;
                Ok(Poly::var(i))
            }
            Tok::LParen => {
                let open = self.start;
                self.enter()?;
                self.bump()?;
                let v = self.sum(None)?;
                if self.tok != Tok::RParen {
                    return Err(ExprError::new(
                        self.start,
                        format!(
                            "expected `)` to close the `(` at offset {open}, or an operator (+ - * / ^), found {}",
                            self.found()
                        ),
                    ));
                }
                self.depth -= 1;
                self.bump()?;
                Ok(v)
            }
            _ => Err(ExprError::new(
                self.start,
                format!(
                    "expected a number, x, y, z, `-` or `(`, found {}",
                    self.found()
                ),
            )),
        }
    }
}

/// Parse a polynomial expression in x, y, z and expand it into a quadric (see the module docs
/// for the grammar). Errors carry a byte offset into `expr`.
pub fn parse_quadric_expr(expr: &str) -> Result<Quadric, ExprError> {
    let n = expr.chars().count();
    if n > MAX_EXPR_LEN {
        return Err(ExprError::new(
            0,
            format!("the expression is too long: {n} characters (at most {MAX_EXPR_LEN})"),
        ));
    }
    let mut p = Parser::new(expr)?;
    if p.tok == Tok::End {
        return Err(ExprError::new(0, "the expression is empty: expected a polynomial in x, y, z such as `0.64 - x^2 - y^2 - z^2`"));
    }
    let mut terms = Vec::new();
    let poly = p.sum(Some(&mut terms))?;
    match p.tok {
        Tok::End => {}
        Tok::RParen => return Err(ExprError::new(p.start, "unmatched `)`")),
        _ => {
            return Err(ExprError::new(
                p.start,
                format!(
                    "expected an operator (+ - * / ^) or the end, found {}",
                    p.found()
                ),
            ))
        }
    }
    // The highest term of degree > 2 (x before y before z among equals).
    let bad = poly
        .0
        .iter()
        .filter(|(m, _)| deg(m) > 2)
        .max_by(|(a, _), (b, _)| deg(a).cmp(&deg(b)).then(a.cmp(b)));
    if let Some((m, c)) = bad {
        let at = terms
            .iter()
            .find(|(_, t)| t.0.contains_key(m))
            .map_or(0, |(s, _)| *s);
        return Err(ExprError::new(
            at,
            format!(
                "the expanded expression has degree {}: term `{}` (coefficient {}); a quadric has degree at most 2",
                deg(m),
                mono_name(m),
                c.v
            ),
        ));
    }
    let mut q = Quadric::default();
    let slots: [(Mono, usize); 10] = [
        ([2, 0, 0], coef::XX),
        ([0, 2, 0], coef::YY),
        ([0, 0, 2], coef::ZZ),
        ([1, 1, 0], coef::XY),
        ([1, 0, 1], coef::XZ),
        ([0, 1, 1], coef::YZ),
        ([1, 0, 0], coef::X),
        ([0, 1, 0], coef::Y),
        ([0, 0, 1], coef::Z),
        ([0, 0, 0], coef::C),
    ];
    for (m, i) in slots {
        q.c[i] = poly.coefficient(m);
    }
    Ok(q)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere() {
        let q = parse_quadric_expr("0.64 - x^2 - y^2 - z^2").unwrap();
        assert_eq!(
            q,
            Quadric::new([-1.0, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.64])
        );
    }

    #[test]
    fn rounding_cancels() {
        let q = parse_quadric_expr("(x + 0.1)^3 - x^3 - 0.3*x^2").unwrap();
        assert_eq!(q.degree(), 1);
    }

    #[test]
    fn names() {
        assert_eq!(mono_name(&[2, 1, 0]), "x^2*y");
        assert_eq!(mono_name(&[1, 1, 1]), "x*y*z");
        assert_eq!(mono_name(&[0, 0, 3]), "z^3");
    }
}
