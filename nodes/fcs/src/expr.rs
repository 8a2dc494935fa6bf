//! Parameter expressions: a numeric field of a block may be a number or a string such
//! as `"wn_rad_s"`, `"-rate_max"` or `"2 * zeta * wn_rad_s"`, evaluated in the
//! parameters of the enclosing subsystem. Grammar: `+ - * / ^`, parentheses, unary
//! minus, numbers and parameter names.

use std::collections::BTreeMap;

/// The parameters in scope: name -> value.
pub type Scope = BTreeMap<String, f64>;

/// Evaluates `text` in `scope`; the error says what was wrong.
pub fn eval(text: &str, scope: &Scope) -> Result<f64, String> {
    let toks = lex(text)?;
    let mut p = Parser {
        toks: &toks,
        pos: 0,
        scope,
    };
    let v = p.sum()?;
    if p.pos != toks.len() {
        return Err(format!(
            "unexpected '{}' in expression '{text}'",
            toks[p.pos]
        ));
    }
    Ok(v)
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Op(char),
}

impl std::fmt::Display for Tok {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Tok::Num(v) => write!(f, "{v}"),
            Tok::Name(n) => write!(f, "{n}"),
            Tok::Op(c) => write!(f, "{c}"),
        }
    }
}

fn lex(text: &str) -> Result<Vec<Tok>, String> {
    let c: Vec<char> = text.chars().collect();
    let mut i = 0;
    let mut out = Vec::new();
    while i < c.len() {
        let ch = c[i];
        if ch.is_whitespace() {
            i += 1;
        } else if "+-*/^()".contains(ch) {
            out.push(Tok::Op(ch));
            i += 1;
        } else if ch.is_ascii_digit() || ch == '.' {
            let s = i;
            while i < c.len()
                && (c[i].is_ascii_digit()
                    || c[i] == '.'
                    || c[i] == 'e'
                    || c[i] == 'E'
                    || ((c[i] == '-' || c[i] == '+') && (c[i - 1] == 'e' || c[i - 1] == 'E')))
            {
                i += 1;
            }
            let t: String = c[s..i].iter().collect();
            let v = t
                .parse::<f64>()
                .map_err(|_| format!("'{t}' is not a number"))?;
            out.push(Tok::Num(v));
        } else if ch.is_alphabetic() || ch == '_' {
            let s = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            out.push(Tok::Name(c[s..i].iter().collect()));
        } else {
            return Err(format!(
                "unexpected character '{ch}' in expression '{text}'"
            ));
        }
    }
    Ok(out)
}

struct Parser<'a> {
    toks: &'a [Tok],
    pos: usize,
    scope: &'a Scope,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos)
    }
    fn sum(&mut self) -> Result<f64, String> {
        let mut v = self.product()?;
        while let Some(Tok::Op(c @ ('+' | '-'))) = self.peek().cloned() {
            self.pos += 1;
            let r = self.product()?;
            v = if c == '+' { v + r } else { v - r };
        }
        Ok(v)
    }
    fn product(&mut self) -> Result<f64, String> {
        let mut v = self.power()?;
        while let Some(Tok::Op(c @ ('*' | '/'))) = self.peek().cloned() {
            self.pos += 1;
            let r = self.power()?;
            v = if c == '*' { v * r } else { v / r };
        }
        Ok(v)
    }
    fn power(&mut self) -> Result<f64, String> {
        let b = self.unary()?;
        if let Some(Tok::Op('^')) = self.peek() {
            self.pos += 1;
            let e = self.power()?;
            return Ok(b.powf(e));
        }
        Ok(b)
    }
    fn unary(&mut self) -> Result<f64, String> {
        match self.peek().cloned() {
            Some(Tok::Op('-')) => {
                // -a^b is -(a^b), as in mathematics.
                self.pos += 1;
                Ok(-self.power()?)
            }
            Some(Tok::Op('+')) => {
                self.pos += 1;
                self.unary()
            }
            Some(Tok::Op('(')) => {
                self.pos += 1;
                let v = self.sum()?;
                if self.peek() != Some(&Tok::Op(')')) {
                    return Err("missing ')'".into());
                }
                self.pos += 1;
                Ok(v)
            }
            Some(Tok::Num(v)) => {
                self.pos += 1;
                Ok(v)
            }
            Some(Tok::Name(n)) => {
                self.pos += 1;
                self.scope.get(&n).copied().ok_or_else(|| {
                    let known: Vec<_> = self.scope.keys().cloned().collect();
                    format!(
                        "unknown parameter '{n}' (parameters here: {})",
                        if known.is_empty() {
                            "none".to_string()
                        } else {
                            known.join(", ")
                        }
                    )
                })
            }
            Some(t) => Err(format!("unexpected '{t}'")),
            None => Err("expression ends too early".into()),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn evaluates_with_precedence() {
        let mut s = Scope::new();
        s.insert("wn".into(), 3.0);
        s.insert("zeta".into(), 0.5);
        // 2*0.5*3 = 3; 3^2 = 9; -(3) + 1e-3
        assert_eq!(eval("2 * zeta * wn", &s), Ok(3.0));
        assert_eq!(eval("wn^2", &s), Ok(9.0));
        assert_eq!(eval("-wn + 1e-3", &s), Ok(-2.999));
        assert_eq!(eval("(1 + 2) * 2 ^ 2", &s), Ok(12.0));
        assert_eq!(eval("-wn^2", &s), Ok(-9.0));
        assert_eq!(eval("2^-1", &s), Ok(0.5));
        assert!(eval("wm", &s)
            .unwrap_err()
            .contains("unknown parameter 'wm'"));
        assert!(eval("2 *", &s).is_err());
    }
}
