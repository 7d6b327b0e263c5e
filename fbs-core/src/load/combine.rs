//! `combine` expressions: set operations over named objects.
//!
//! ```text
//! combine := inter (('|' | '-') inter)*     union and difference: one level, left to right
//! inter   := atom ('&' atom)*               intersection binds tighter
//! atom    := NAME | '(' combine ')'
//! NAME    := one or more letters, digits or `_`
//! ```
//!
//! So `a | b & c - d` is `(a | (b & c)) - d`. Parentheses nest at most [`MAX_NESTING`] deep and
//! the resulting tree is at most [`MAX_CSG_DEPTH`] deep.

use super::expr::ExprError;
use crate::model::Csg;

/// Deepest nesting of parentheses accepted.
pub const MAX_NESTING: usize = 256;
/// Deepest set-operation tree accepted (an object alone is depth 1).
pub const MAX_CSG_DEPTH: usize = 256;

/// Whether a string can be used as an object name in `combine`.
pub fn is_valid_name(s: &str) -> bool {
    !s.is_empty() && s.chars().all(is_name_char)
}

fn is_name_char(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

struct Parser<'a> {
    src: &'a str,
    pos: usize,
    names: &'a [Option<String>],
    depth: usize,
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Tok<'a> {
    Name(&'a str),
    Or,
    And,
    Minus,
    LParen,
    RParen,
    End,
}

impl<'a> Parser<'a> {
    /// Peek at the next token: (token, start, end).
    fn peek(&self) -> Result<(Tok<'a>, usize, usize), ExprError> {
        let rest = &self.src[self.pos..];
        let trimmed = rest.trim_start();
        let s = self.pos + (rest.len() - trimmed.len());
        let Some(c) = trimmed.chars().next() else {
            return Ok((Tok::End, s, s));
        };
        let t = match c {
            '|' => Tok::Or,
            '&' => Tok::And,
            '-' => Tok::Minus,
            '(' => Tok::LParen,
            ')' => Tok::RParen,
            c if is_name_char(c) => {
                let len: usize = trimmed.chars().take_while(|c| is_name_char(*c)).map(char::len_utf8).sum();
                return Ok((Tok::Name(&trimmed[..len]), s, s + len));
            }
            c => {
                return Err(ExprError::new(
                    s,
                    format!("unexpected character `{c}`: expected an object name, `|` (union), `&` (intersection), `-` (difference) or a parenthesis"),
                ))
            }
        };
        Ok((t, s, s + c.len_utf8()))
    }

    fn found(&self, t: Tok, s: usize, e: usize) -> String {
        match t {
            Tok::End => "the end".into(),
            _ => format!("`{}`", &self.src[s..e]),
        }
    }

    fn valid_names(&self) -> String {
        let v: Vec<&str> = self.names.iter().flatten().map(String::as_str).collect();
        if v.is_empty() {
            "no object has a `name`".into()
        } else {
            format!("valid names: {}", v.join(", "))
        }
    }

    fn union(&mut self) -> Result<Csg, ExprError> {
        let mut acc = self.inter()?;
        loop {
            let (t, _, e) = self.peek()?;
            let diff = match t {
                Tok::Or => false,
                Tok::Minus => true,
                _ => return Ok(acc),
            };
            self.pos = e;
            let rhs = self.inter()?;
            acc = if diff {
                Csg::Difference(Box::new(acc), Box::new(rhs))
            } else {
                Csg::Union(Box::new(acc), Box::new(rhs))
            };
            self.check_depth(&acc, e)?;
        }
    }

    fn inter(&mut self) -> Result<Csg, ExprError> {
        let mut acc = self.atom()?;
        loop {
            let (t, _, e) = self.peek()?;
            if t != Tok::And {
                return Ok(acc);
            }
            self.pos = e;
            let rhs = self.atom()?;
            acc = Csg::Intersection(Box::new(acc), Box::new(rhs));
            self.check_depth(&acc, e)?;
        }
    }

    fn check_depth(&self, c: &Csg, at: usize) -> Result<(), ExprError> {
        if c.depth() > MAX_CSG_DEPTH {
            return Err(ExprError::new(
                at,
                format!("the set-operation tree is too deep (more than {MAX_CSG_DEPTH} levels)"),
            ));
        }
        Ok(())
    }

    fn atom(&mut self) -> Result<Csg, ExprError> {
        let (t, s, e) = self.peek()?;
        match t {
            Tok::Name(n) => {
                self.pos = e;
                match self.names.iter().position(|m| m.as_deref() == Some(n)) {
                    Some(i) => Ok(Csg::Object(i)),
                    None => Err(ExprError::new(
                        s,
                        format!("unknown object `{n}`; {}", self.valid_names()),
                    )),
                }
            }
            Tok::LParen => {
                self.depth += 1;
                if self.depth > MAX_NESTING {
                    return Err(ExprError::new(
                        s,
                        format!("parentheses nest too deeply (more than {MAX_NESTING} levels)"),
                    ));
                }
                self.pos = e;
                let v = self.union()?;
                let (t2, s2, e2) = self.peek()?;
                if t2 != Tok::RParen {
                    return Err(ExprError::new(
                        s2,
                        format!(
                            "expected `)` to close the `(` at offset {s}, or an operator (| & -), found {}",
                            self.found(t2, s2, e2)
                        ),
                    ));
                }
                self.pos = e2;
                self.depth -= 1;
                Ok(v)
            }
            _ => Err(ExprError::new(
                s,
                format!(
                    "expected an object name or `(`, found {}; {}",
                    self.found(t, s, e),
                    self.valid_names()
                ),
            )),
        }
    }
}

/// Parse a `combine` expression over the objects' names (`names[i]` is object i's name).
/// Errors carry a byte offset into `expr`.
pub fn parse_combine(expr: &str, names: &[Option<String>]) -> Result<Csg, ExprError> {
    let n = expr.chars().count();
    if n > super::expr::MAX_EXPR_LEN {
        return Err(ExprError::new(
            0,
            format!(
                "the combine expression is too long: {n} characters (at most {})",
                super::expr::MAX_EXPR_LEN
            ),
        ));
    }
    let mut p = Parser {
        src: expr,
        pos: 0,
        names,
        depth: 0,
    };
    let c = p.union()?;
    let (t, s, e) = p.peek()?;
    match t {
        Tok::End => Ok(c),
        Tok::RParen => Err(ExprError::new(s, "unmatched `)`")),
        _ => Err(ExprError::new(
            s,
            format!(
                "expected `|` (union), `&` (intersection), `-` (difference) or the end, found {}",
                p.found(t, s, e)
            ),
        )),
    }
}
