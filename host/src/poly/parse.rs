//! Reads polynomial expressions such as `x1 + (x1^2 - 1)*x2` over named indeterminates.
//!
//! Grammar: sums and differences of products of powers; `+ - * ^`, parentheses, unary minus,
//! decimal numbers (with an optional exponent, `1.5e-3`). `^` takes a non-negative integer
//! and binds tighter than unary minus (`-x^2` is −(x²)). It is the front door for user
//! input, so it must never panic: every failure is a [`ParseError`] with the 1-based column
//! of the offending character, and degrees are bounded by [`MAX_PARSE_DEGREE`].

use super::{Monomial, Poly};

/// Largest total degree an expression may reach (also bounds intermediate results, so a
/// hostile input such as `(x+y)^12^12` is refused instead of exhausting memory).
pub const MAX_PARSE_DEGREE: u32 = 12;

/// What went wrong, and where (1-based character column within the expression).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("column {column}: {message}")]
pub struct ParseError {
    /// 1-based character column in the expression.
    pub column: usize,
    /// What was expected or found.
    pub message: String,
}

/// Parses `text` as a polynomial in the indeterminates `names` (x_i is `names[i]`).
pub fn parse_poly(text: &str, names: &[String]) -> Result<Poly, ParseError> {
    let chars: Vec<char> = text.chars().collect();
    let mut p = Parser {
        chars: &chars,
        pos: 0,
        names,
    };
    p.skip_ws();
    if p.pos >= chars.len() {
        return Err(p.error("empty expression"));
    }
    let out = p.expr()?;
    p.skip_ws();
    if p.pos < chars.len() {
        return Err(p.error(&format!("unexpected '{}'", chars[p.pos])));
    }
    Ok(out.with_nvars(names.len()))
}

struct Parser<'a> {
    chars: &'a [char],
    pos: usize,
    names: &'a [String],
}

impl Parser<'_> {
    fn error(&self, message: &str) -> ParseError {
        ParseError {
            column: self.pos + 1,
            message: message.into(),
        }
    }

    fn error_at(&self, pos: usize, message: &str) -> ParseError {
        ParseError {
            column: pos + 1,
            message: message.into(),
        }
    }

    fn skip_ws(&mut self) {
        while self.chars.get(self.pos).is_some_and(|c| c.is_whitespace()) {
            self.pos += 1;
        }
    }

    fn peek(&mut self) -> Option<char> {
        self.skip_ws();
        self.chars.get(self.pos).copied()
    }

    fn nvars(&self) -> usize {
        self.names.len()
    }

    fn expr(&mut self) -> Result<Poly, ParseError> {
        let mut acc = self.term()?;
        while let Some(c) = self.peek() {
            if c != '+' && c != '-' {
                break;
            }
            self.pos += 1;
            let rhs = self.term()?;
            if c == '+' {
                acc += &rhs;
            } else {
                acc -= &rhs;
            }
        }
        Ok(acc)
    }

    fn term(&mut self) -> Result<Poly, ParseError> {
        let start = self.pos;
        let mut acc = self.unary()?;
        while self.peek() == Some('*') {
            self.pos += 1;
            let rhs = self.unary()?;
            acc = self.bounded_mul(&acc, &rhs, start)?;
        }
        if self.peek() == Some('/') {
            return Err(self.error("division is not supported (write 0.5*x, not x/2)"));
        }
        Ok(acc)
    }

    fn bounded_mul(&self, a: &Poly, b: &Poly, start: usize) -> Result<Poly, ParseError> {
        if a.degree() + b.degree() > MAX_PARSE_DEGREE {
            return Err(self.error_at(
                start,
                &format!("degree exceeds the limit of {MAX_PARSE_DEGREE}"),
            ));
        }
        a.checked_mul(b)
            .ok_or_else(|| self.error_at(start, "exponent overflow"))
    }

    fn unary(&mut self) -> Result<Poly, ParseError> {
        match self.peek() {
            Some('-') => {
                self.pos += 1;
                Ok(-self.unary()?)
            }
            Some('+') => {
                self.pos += 1;
                self.unary()
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<Poly, ParseError> {
        let start = self.pos;
        let base = self.atom()?;
        if self.peek() != Some('^') {
            return Ok(base);
        }
        self.pos += 1;
        self.skip_ws();
        let exp_pos = self.pos;
        let mut digits = String::new();
        while let Some(c) = self.chars.get(self.pos).copied() {
            if !c.is_ascii_digit() {
                break;
            }
            digits.push(c);
            self.pos += 1;
        }
        if digits.is_empty() {
            return Err(self.error_at(
                exp_pos,
                "expected a non-negative integer exponent after '^'",
            ));
        }
        let e: u32 = digits
            .parse()
            .map_err(|_| self.error_at(exp_pos, "exponent too large"))?;
        if base.degree().saturating_mul(e) > MAX_PARSE_DEGREE {
            return Err(self.error_at(
                start,
                &format!("degree exceeds the limit of {MAX_PARSE_DEGREE}"),
            ));
        }
        if self.peek() == Some('^') {
            return Err(self.error("chained '^' is ambiguous: add parentheses"));
        }
        base.checked_pow(e)
            .ok_or_else(|| self.error_at(start, "exponent overflow"))
    }

    fn atom(&mut self) -> Result<Poly, ParseError> {
        let Some(c) = self.peek() else {
            return Err(self.error("unexpected end of expression"));
        };
        if c == '(' {
            let open = self.pos;
            self.pos += 1;
            let inner = self.expr()?;
            if self.peek() != Some(')') {
                return match self.chars.get(self.pos) {
                    Some(found) => Err(self.error(&format!("expected ')' but found '{found}'"))),
                    None => Err(self.error_at(open, "unclosed '('")),
                };
            }
            self.pos += 1;
            return Ok(inner);
        }
        if c.is_ascii_digit() || c == '.' {
            return self.number();
        }
        if c.is_alphabetic() || c == '_' {
            let start = self.pos;
            let mut name = String::new();
            while let Some(c) = self.chars.get(self.pos).copied() {
                if !(c.is_alphanumeric() || c == '_') {
                    break;
                }
                name.push(c);
                self.pos += 1;
            }
            return match self.names.iter().position(|n| *n == name) {
                Some(i) => match Monomial::var(i) {
                    Some(m) => Ok(Poly::monomial(self.nvars(), m, 1.0)),
                    None => Err(self.error_at(start, "too many variables")),
                },
                None => Err(self.error_at(
                    start,
                    &format!(
                        "unknown variable '{name}' (variables: {})",
                        self.names.join(", ")
                    ),
                )),
            };
        }
        Err(self.error(&format!("unexpected '{c}'")))
    }

    fn number(&mut self) -> Result<Poly, ParseError> {
        let start = self.pos;
        let mut s = String::new();
        let digits = |p: &mut Self, s: &mut String| {
            while let Some(c) = p.chars.get(p.pos).copied() {
                if !c.is_ascii_digit() {
                    break;
                }
                s.push(c);
                p.pos += 1;
            }
        };
        digits(self, &mut s);
        if self.chars.get(self.pos) == Some(&'.') {
            s.push('.');
            self.pos += 1;
            digits(self, &mut s);
        }
        if s == "." {
            return Err(self.error_at(start, "expected a number"));
        }
        if matches!(self.chars.get(self.pos), Some('e' | 'E')) {
            let save = self.pos;
            let mut exp = String::from("e");
            self.pos += 1;
            if let Some(&sign @ ('+' | '-')) = self.chars.get(self.pos) {
                exp.push(sign);
                self.pos += 1;
            }
            let before = exp.len();
            digits(self, &mut exp);
            if exp.len() == before {
                return Err(self.error_at(save, "expected digits in the number's exponent"));
            }
            s.push_str(&exp);
        }
        let v: f64 = s
            .parse()
            .map_err(|_| self.error_at(start, &format!("bad number '{s}'")))?;
        if !v.is_finite() {
            return Err(self.error_at(start, "number out of range"));
        }
        if self
            .chars
            .get(self.pos)
            .is_some_and(|c| c.is_alphabetic() || *c == '_')
        {
            return Err(self.error("expected an operator between a number and a name (write 2*x)"));
        }
        Ok(Poly::constant(self.nvars(), v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        vec!["x1".into(), "x2".into()]
    }

    #[test]
    fn parses_van_der_pol() {
        let p = parse_poly("x1 + (x1^2 - 1)*x2", &names()).unwrap();
        let x1 = Poly::var(2, 0);
        let x2 = Poly::var(2, 1);
        let expected = &(&x1 + &(&x1.pow(2) * &x2)) - &x2;
        assert_eq!(p, expected);
    }

    #[test]
    fn unary_minus_binds_looser_than_power() {
        let p = parse_poly("-x1^2", &names()).unwrap();
        assert_eq!(p, -Poly::var(2, 0).pow(2));
        let q = parse_poly("0.1*x1 - 2*x2 - x1*x1 - 0.1*x1^3", &names()).unwrap();
        assert!((q.eval(&[1.0, 1.0]) - (0.1 - 2.0 - 1.0 - 0.1)).abs() < 1e-15);
        assert_eq!(
            parse_poly("1.5e-3", &names())
                .unwrap()
                .coeff(&Monomial::ONE),
            1.5e-3
        );
    }

    #[test]
    fn errors_name_the_column() {
        let e = parse_poly("x1 + * x2", &names()).unwrap_err();
        assert_eq!(e.column, 6);
        let e = parse_poly("x1 + y", &names()).unwrap_err();
        assert_eq!(e.column, 6);
        assert!(e.message.contains("unknown variable 'y'"));
        let e = parse_poly("(x1 + x2", &names()).unwrap_err();
        assert_eq!(e.column, 1);
        let e = parse_poly("x1^", &names()).unwrap_err();
        assert_eq!(e.column, 4);
        let e = parse_poly("2x1", &names()).unwrap_err();
        assert_eq!(e.column, 2);
        assert!(parse_poly("", &names()).is_err());
        assert!(parse_poly("x1/2", &names()).is_err());
        assert!(parse_poly("(x1+x2)^13", &names()).is_err());
        assert!(parse_poly("(x1+x2)^6*(x1+x2)^7", &names()).is_err());
        assert!(parse_poly("1e999", &names()).is_err());
        assert!(parse_poly("x1^99999999999999999999", &names()).is_err());
    }
}
