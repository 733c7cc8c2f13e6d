//! The arithmetic of rig files: expressions over a rig's settings, the
//! particle model and earlier derived quantities (`0.5 * diameter_mm * 1e-3`,
//! `if(container == 'large', large_depth_mm, small_depth_mm)`).
//!
//! Hand-written rather than taken from a crate: the expression crates we
//! looked at (evalexpr) treat `1/2` as integer division, which silently
//! turns a rig's `1/2 * g` into 0; a rig author writes physics, where every
//! number is real. Parsing happens when the rig file is loaded, so a typo is
//! an error naming the file and field before any simulation starts.
//!
//! Grammar, loosest binding first: `||`, `&&`, comparisons (`== != < <= >
//! >=`), `+ -`, `* /`, unary `-` and `!`, `^` (right-associative). Atoms:
//! numbers (`1.5e-3`), strings in single quotes (compared with `==`/`!=`,
//! for choice settings), names, function calls and parentheses. Functions:
//! `min`, `max` (two or more arguments), `abs`, `sqrt`, `sin`, `cos`, `tan`,
//! `asin`, `acos`, `atan` (radians), `atan2(y, x)`, `rad(deg)`, `deg(rad)`,
//! `ceil`, `floor`, `round`, `if(condition, then, else)`. The name `pi` is π.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A value an expression computes.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A real number.
    Num(f64),
    /// Text (a choice setting).
    Str(String),
    /// A truth value (comparisons, boolean settings).
    Bool(bool),
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Num(x) => write!(f, "{x}"),
            Value::Str(s) => write!(f, "'{s}'"),
            Value::Bool(b) => write!(f, "{b}"),
        }
    }
}

/// The names an expression may read, with their values.
pub type Scope = BTreeMap<String, Value>;

#[derive(Debug, Clone, PartialEq)]
enum Node {
    Num(f64),
    Str(String),
    Name(String),
    Neg(Box<Node>),
    Not(Box<Node>),
    Bin(Op, Box<Node>, Box<Node>),
    Call(String, Vec<Node>),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Op {
    Or,
    And,
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
    Add,
    Sub,
    Mul,
    Div,
    Pow,
}

impl Op {
    fn symbol(self) -> &'static str {
        match self {
            Op::Or => "||",
            Op::And => "&&",
            Op::Eq => "==",
            Op::Ne => "!=",
            Op::Lt => "<",
            Op::Le => "<=",
            Op::Gt => ">",
            Op::Ge => ">=",
            Op::Add => "+",
            Op::Sub => "-",
            Op::Mul => "*",
            Op::Div => "/",
            Op::Pow => "^",
        }
    }
}

/// A parsed expression. It serialises as its canonical, fully
/// parenthesised form, so that a cache key covers what the expression
/// computes, not how it was spaced.
#[derive(Debug, Clone, PartialEq)]
pub struct Expr {
    node: Node,
}

const FUNCTIONS: &[(&str, usize)] = &[
    ("abs", 1),
    ("sqrt", 1),
    ("sin", 1),
    ("cos", 1),
    ("tan", 1),
    ("asin", 1),
    ("acos", 1),
    ("atan", 1),
    ("atan2", 2),
    ("rad", 1),
    ("deg", 1),
    ("ceil", 1),
    ("floor", 1),
    ("round", 1),
    ("if", 3),
    // min and max take two or more (checked apart).
    ("min", 0),
    ("max", 0),
];

impl Expr {
    /// A constant.
    pub fn constant(x: f64) -> Expr {
        Expr { node: Node::Num(x) }
    }

    /// Parses `text`; the error says where and what was expected.
    pub fn parse(text: &str) -> Result<Expr, String> {
        let tokens = lex(text)?;
        let mut p = Parser {
            tokens: &tokens,
            pos: 0,
            text,
        };
        let node = p.or()?;
        if p.pos < tokens.len() {
            return Err(format!(
                "`{text}`: unexpected `{}` at character {}",
                tokens[p.pos].1, tokens[p.pos].0
            ));
        }
        Ok(Expr { node })
    }

    /// Every name the expression reads (functions and `pi` excluded).
    pub fn names(&self) -> Vec<String> {
        let mut out = Vec::new();
        collect_names(&self.node, &mut out);
        out.sort();
        out.dedup();
        out
    }

    /// Evaluates against `scope`.
    pub fn eval(&self, scope: &Scope) -> Result<Value, String> {
        eval(&self.node, scope)
    }

    /// Evaluates to a finite number, or says why not.
    pub fn number(&self, scope: &Scope) -> Result<f64, String> {
        match self.eval(scope)? {
            Value::Num(x) if x.is_finite() => Ok(x),
            Value::Num(x) => Err(format!("`{self}` is {x}, not a finite number")),
            other => Err(format!("`{self}` is {other}, not a number")),
        }
    }
}

impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_node(&self.node, f)
    }
}

fn write_node(n: &Node, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    match n {
        Node::Num(x) => write!(f, "{x:?}"),
        Node::Str(s) => write!(f, "'{s}'"),
        Node::Name(s) => write!(f, "{s}"),
        Node::Neg(a) => {
            write!(f, "(-")?;
            write_node(a, f)?;
            write!(f, ")")
        }
        Node::Not(a) => {
            write!(f, "(!")?;
            write_node(a, f)?;
            write!(f, ")")
        }
        Node::Bin(op, a, b) => {
            write!(f, "(")?;
            write_node(a, f)?;
            write!(f, " {} ", op.symbol())?;
            write_node(b, f)?;
            write!(f, ")")
        }
        Node::Call(name, args) => {
            write!(f, "{name}(")?;
            for (i, a) in args.iter().enumerate() {
                if i > 0 {
                    write!(f, ", ")?;
                }
                write_node(a, f)?;
            }
            write!(f, ")")
        }
    }
}

fn collect_names(n: &Node, out: &mut Vec<String>) {
    match n {
        Node::Name(s) if s != "pi" => out.push(s.clone()),
        Node::Neg(a) | Node::Not(a) => collect_names(a, out),
        Node::Bin(_, a, b) => {
            collect_names(a, out);
            collect_names(b, out);
        }
        Node::Call(_, args) => args.iter().for_each(|a| collect_names(a, out)),
        _ => {}
    }
}

impl Serialize for Expr {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.node {
            Node::Num(x) => s.serialize_f64(x),
            _ => s.serialize_str(&self.to_string()),
        }
    }
}

impl<'de> Deserialize<'de> for Expr {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Expr, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Num(f64),
            Text(String),
        }
        match Raw::deserialize(d)? {
            Raw::Num(x) => Ok(Expr::constant(x)),
            Raw::Text(t) => Expr::parse(&t).map_err(serde::de::Error::custom),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Str(String),
    Name(String),
    Sym(&'static str),
}

impl fmt::Display for Tok {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Tok::Num(x) => write!(f, "{x}"),
            Tok::Str(s) => write!(f, "'{s}'"),
            Tok::Name(s) => write!(f, "{s}"),
            Tok::Sym(s) => write!(f, "{s}"),
        }
    }
}

fn lex(text: &str) -> Result<Vec<(usize, Tok)>, String> {
    const SYMBOLS: &[&str] = &[
        "||", "&&", "==", "!=", "<=", ">=", "<", ">", "+", "-", "*", "/", "^", "(", ")", ",", "!",
    ];
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i] as char;
        if c.is_ascii_whitespace() {
            i += 1;
        } else if c.is_ascii_digit() || (c == '.' && b.get(i + 1).is_some_and(u8::is_ascii_digit)) {
            let start = i;
            while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                i += 1;
            }
            if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
                let mut j = i + 1;
                if j < b.len() && (b[j] == b'+' || b[j] == b'-') {
                    j += 1;
                }
                if j < b.len() && b[j].is_ascii_digit() {
                    i = j;
                    while i < b.len() && b[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let s = &text[start..i];
            let x = s
                .parse::<f64>()
                .map_err(|_| format!("`{text}`: `{s}` at character {start} is not a number"))?;
            out.push((start, Tok::Num(x)));
        } else if c.is_ascii_alphabetic() || c == '_' {
            let start = i;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
            out.push((start, Tok::Name(text[start..i].to_string())));
        } else if c == '\'' {
            let start = i;
            let end = text[i + 1..].find('\'').ok_or_else(|| {
                format!("`{text}`: the string opened at character {start} is not closed with '")
            })?;
            out.push((start, Tok::Str(text[i + 1..i + 1 + end].to_string())));
            i += end + 2;
        } else if let Some(sym) = SYMBOLS.iter().find(|s| text[i..].starts_with(**s)) {
            out.push((i, Tok::Sym(sym)));
            i += sym.len();
        } else {
            return Err(format!(
                "`{text}`: `{c}` at character {i} is not part of an expression (numbers, names, 'text', + - * / ^, comparisons, && || !, functions)"
            ));
        }
    }
    Ok(out)
}

struct Parser<'a> {
    tokens: &'a [(usize, Tok)],
    pos: usize,
    text: &'a str,
}

impl Parser<'_> {
    fn peek_sym(&self) -> Option<&'static str> {
        match self.tokens.get(self.pos) {
            Some((_, Tok::Sym(s))) => Some(s),
            _ => None,
        }
    }

    fn expect(&mut self, sym: &str) -> Result<(), String> {
        if self.peek_sym() == Some(sym) {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.unexpected(&format!("`{sym}`")))
        }
    }

    fn unexpected(&self, wanted: &str) -> String {
        match self.tokens.get(self.pos) {
            Some((at, t)) => format!(
                "`{}`: expected {wanted} at character {at}, found `{t}`",
                self.text
            ),
            None => format!("`{}`: expected {wanted}, found the end", self.text),
        }
    }

    fn binary(
        &mut self,
        ops: &[(&'static str, Op)],
        next: fn(&mut Self) -> Result<Node, String>,
        chain: bool,
    ) -> Result<Node, String> {
        let mut left = next(self)?;
        while let Some(op) = self
            .peek_sym()
            .and_then(|s| ops.iter().find(|(sym, _)| *sym == s).map(|(_, o)| *o))
        {
            self.pos += 1;
            let right = next(self)?;
            left = Node::Bin(op, Box::new(left), Box::new(right));
            if !chain {
                break;
            }
        }
        Ok(left)
    }

    fn or(&mut self) -> Result<Node, String> {
        self.binary(&[("||", Op::Or)], Self::and, true)
    }

    fn and(&mut self) -> Result<Node, String> {
        self.binary(&[("&&", Op::And)], Self::cmp, true)
    }

    fn cmp(&mut self) -> Result<Node, String> {
        // Comparisons do not chain: `a < b < c` is an error, not (a<b)<c.
        let n = self.binary(
            &[
                ("==", Op::Eq),
                ("!=", Op::Ne),
                ("<=", Op::Le),
                (">=", Op::Ge),
                ("<", Op::Lt),
                (">", Op::Gt),
            ],
            Self::add,
            false,
        )?;
        if matches!(self.peek_sym(), Some("==" | "!=" | "<" | "<=" | ">" | ">=")) {
            return Err(self.unexpected("no second comparison (write `a < b && b < c`)"));
        }
        Ok(n)
    }

    fn add(&mut self) -> Result<Node, String> {
        self.binary(&[("+", Op::Add), ("-", Op::Sub)], Self::mul, true)
    }

    fn mul(&mut self) -> Result<Node, String> {
        self.binary(&[("*", Op::Mul), ("/", Op::Div)], Self::unary, true)
    }

    fn unary(&mut self) -> Result<Node, String> {
        match self.peek_sym() {
            Some("-") => {
                self.pos += 1;
                Ok(Node::Neg(Box::new(self.unary()?)))
            }
            Some("!") => {
                self.pos += 1;
                Ok(Node::Not(Box::new(self.unary()?)))
            }
            _ => self.pow(),
        }
    }

    fn pow(&mut self) -> Result<Node, String> {
        let base = self.atom()?;
        if self.peek_sym() == Some("^") {
            self.pos += 1;
            let exp = self.unary()?;
            return Ok(Node::Bin(Op::Pow, Box::new(base), Box::new(exp)));
        }
        Ok(base)
    }

    fn atom(&mut self) -> Result<Node, String> {
        let Some((at, tok)) = self.tokens.get(self.pos) else {
            return Err(self.unexpected("a number, a name or `(`"));
        };
        self.pos += 1;
        match tok {
            Tok::Num(x) => Ok(Node::Num(*x)),
            Tok::Str(s) => Ok(Node::Str(s.clone())),
            Tok::Sym("(") => {
                let n = self.or()?;
                self.expect(")")?;
                Ok(n)
            }
            Tok::Name(name) if self.peek_sym() == Some("(") => {
                self.pos += 1;
                let mut args = Vec::new();
                if self.peek_sym() != Some(")") {
                    loop {
                        args.push(self.or()?);
                        if self.peek_sym() == Some(",") {
                            self.pos += 1;
                        } else {
                            break;
                        }
                    }
                }
                self.expect(")")?;
                let Some(&(_, arity)) = FUNCTIONS.iter().find(|(f, _)| f == name) else {
                    let known: Vec<&str> = FUNCTIONS.iter().map(|(f, _)| *f).collect();
                    return Err(format!(
                        "`{}`: `{name}` at character {at} is not a function; known: {}",
                        self.text,
                        known.join(", ")
                    ));
                };
                let ok = if arity == 0 {
                    args.len() >= 2
                } else {
                    args.len() == arity
                };
                if !ok {
                    let wanted = if arity == 0 {
                        "two or more".to_string()
                    } else {
                        arity.to_string()
                    };
                    return Err(format!(
                        "`{}`: `{name}` takes {wanted} arguments, given {}",
                        self.text,
                        args.len()
                    ));
                }
                Ok(Node::Call(name.clone(), args))
            }
            Tok::Name(name) => Ok(Node::Name(name.clone())),
            Tok::Sym(_) => {
                self.pos -= 1;
                Err(self.unexpected("a number, a name or `(`"))
            }
        }
    }
}

fn num(v: Value, what: &dyn fmt::Display) -> Result<f64, String> {
    match v {
        Value::Num(x) => Ok(x),
        other => Err(format!("`{what}` is {other}, where a number is needed")),
    }
}

fn truth(v: Value, what: &dyn fmt::Display) -> Result<bool, String> {
    match v {
        Value::Bool(b) => Ok(b),
        other => Err(format!(
            "`{what}` is {other}, where a condition (true or false) is needed"
        )),
    }
}

struct Shown<'a>(&'a Node);

impl fmt::Display for Shown<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_node(self.0, f)
    }
}

fn eval(n: &Node, scope: &Scope) -> Result<Value, String> {
    let number = |n: &Node| num(eval(n, scope)?, &Shown(n));
    Ok(match n {
        Node::Num(x) => Value::Num(*x),
        Node::Str(s) => Value::Str(s.clone()),
        Node::Name(s) if s == "pi" => Value::Num(std::f64::consts::PI),
        Node::Name(s) => scope.get(s).cloned().ok_or_else(|| {
            let known: Vec<&str> = scope.keys().map(String::as_str).collect();
            format!("unknown name `{s}`; known: pi, {}", known.join(", "))
        })?,
        Node::Neg(a) => Value::Num(-number(a)?),
        Node::Not(a) => Value::Bool(!truth(eval(a, scope)?, &Shown(a))?),
        Node::Bin(op, a, b) => match op {
            Op::Or => Value::Bool(
                truth(eval(a, scope)?, &Shown(a))? || truth(eval(b, scope)?, &Shown(b))?,
            ),
            Op::And => Value::Bool(
                truth(eval(a, scope)?, &Shown(a))? && truth(eval(b, scope)?, &Shown(b))?,
            ),
            Op::Eq | Op::Ne => {
                let (x, y) = (eval(a, scope)?, eval(b, scope)?);
                let same = match (&x, &y) {
                    (Value::Num(p), Value::Num(q)) => p == q,
                    (Value::Str(p), Value::Str(q)) => p == q,
                    (Value::Bool(p), Value::Bool(q)) => p == q,
                    _ => {
                        return Err(format!(
                            "`{}` compares {x} with {y}, values of different kinds",
                            Shown(n)
                        ));
                    }
                };
                Value::Bool(same == (*op == Op::Eq))
            }
            Op::Lt | Op::Le | Op::Gt | Op::Ge => {
                let (x, y) = (number(a)?, number(b)?);
                Value::Bool(match op {
                    Op::Lt => x < y,
                    Op::Le => x <= y,
                    Op::Gt => x > y,
                    _ => x >= y,
                })
            }
            Op::Add => Value::Num(number(a)? + number(b)?),
            Op::Sub => Value::Num(number(a)? - number(b)?),
            Op::Mul => Value::Num(number(a)? * number(b)?),
            Op::Div => Value::Num(number(a)? / number(b)?),
            Op::Pow => {
                let (x, y) = (number(a)?, number(b)?);
                // Whole exponents multiply out (as Rust's `powi`), so that
                // `r^3` in a rig file equals `r.powi(3)` in the code it replaces.
                if y.fract() == 0.0 && y.abs() <= 64.0 {
                    Value::Num(x.powi(y as i32))
                } else {
                    Value::Num(x.powf(y))
                }
            }
        },
        Node::Call(f, args) => {
            if f == "if" {
                return if truth(eval(&args[0], scope)?, &Shown(&args[0]))? {
                    eval(&args[1], scope)
                } else {
                    eval(&args[2], scope)
                };
            }
            let xs: Vec<f64> = args.iter().map(number).collect::<Result<_, _>>()?;
            Value::Num(match f.as_str() {
                "min" => xs.iter().copied().fold(f64::INFINITY, f64::min),
                "max" => xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                "abs" => xs[0].abs(),
                "sqrt" => xs[0].sqrt(),
                "sin" => xs[0].sin(),
                "cos" => xs[0].cos(),
                "tan" => xs[0].tan(),
                "asin" => xs[0].asin(),
                "acos" => xs[0].acos(),
                "atan" => xs[0].atan(),
                "atan2" => xs[0].atan2(xs[1]),
                "rad" => xs[0].to_radians(),
                "deg" => xs[0].to_degrees(),
                "ceil" => xs[0].ceil(),
                "floor" => xs[0].floor(),
                "round" => xs[0].round(),
                other => unreachable!("`{other}` was checked at parse time"),
            })
        }
    })
}

/// Evaluates `derived` (name → expression) in dependency order on top of
/// `scope`, like a spreadsheet: the order in the file does not matter, a
/// name may not shadow one of the scope, and a cycle is an error naming it.
pub fn evaluate_derived(
    derived: &BTreeMap<String, Expr>,
    scope: &mut Scope,
) -> Result<(), (String, String)> {
    for name in derived.keys() {
        if scope.contains_key(name) || name == "pi" {
            return Err((
                name.clone(),
                "this name is already a setting or a particle quantity; choose another".into(),
            ));
        }
    }
    let mut pending: Vec<&String> = derived.keys().collect();
    while !pending.is_empty() {
        let before = pending.len();
        let mut i = 0;
        while i < pending.len() {
            let name = pending[i];
            let expr = &derived[name];
            let ready = expr
                .names()
                .iter()
                .all(|n| scope.contains_key(n) || !derived.contains_key(n));
            if ready {
                let v = expr.eval(scope).map_err(|e| (name.clone(), e))?;
                scope.insert(name.clone(), v);
                pending.remove(i);
            } else {
                i += 1;
            }
        }
        if pending.len() == before {
            let names: Vec<&str> = pending.iter().map(|s| s.as_str()).collect();
            return Err((
                names[0].to_string(),
                format!(
                    "these derived quantities depend on each other in a circle: {}",
                    names.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scope() -> Scope {
        [
            ("d".to_string(), Value::Num(95.0)),
            ("scale".to_string(), Value::Num(1.0)),
            ("container".to_string(), Value::Str("large".into())),
        ]
        .into_iter()
        .collect()
    }

    fn eval_num(text: &str) -> f64 {
        Expr::parse(text).unwrap().number(&scope()).unwrap()
    }

    #[test]
    fn arithmetic_follows_the_usual_precedence_and_real_division() {
        assert_eq!(eval_num("1/2"), 0.5);
        assert_eq!(eval_num("2 + 3 * 4"), 14.0);
        assert_eq!(eval_num("-2^2"), -4.0);
        assert_eq!(eval_num("2^3^2"), 512.0);
        assert_eq!(eval_num("(2 + 3) * 4"), 20.0);
        assert_eq!(eval_num("1.5e-3 * 2"), 3e-3);
        // Left to right, as the Rust the rig files replace: bit-identical.
        assert_eq!(eval_num("0.5 * d * 1e-3 * scale"), 0.5 * 95.0 * 1e-3 * 1.0);
        assert_eq!(eval_num("1.5e-3^3"), 1.5e-3_f64.powi(3));
        assert_eq!(eval_num("max(1, 3, 2)"), 3.0);
        assert_eq!(eval_num("deg(atan(1))"), 45.0);
        assert_eq!(eval_num("if(container == 'large', 140, 8.49)"), 140.0);
        assert_eq!(eval_num("if(d > 100 || scale >= 1 && !(d < 0), 1, 0)"), 1.0);
    }

    #[test]
    fn errors_say_where_and_what() {
        let e = Expr::parse("0.5 * * d").unwrap_err();
        assert!(e.contains("character 6") && e.contains("expected"), "{e}");
        let e = Expr::parse("sqr(2)").unwrap_err();
        assert!(e.contains("not a function") && e.contains("sqrt"), "{e}");
        let e = Expr::parse("min(2)").unwrap_err();
        assert!(e.contains("two or more"), "{e}");
        let e = Expr::parse("1 < d < 3").unwrap_err();
        assert!(e.contains("second comparison"), "{e}");
        let e = Expr::parse("'large").unwrap_err();
        assert!(e.contains("not closed"), "{e}");
        let e = Expr::parse("dd * 2").unwrap().number(&scope()).unwrap_err();
        assert!(
            e.contains("unknown name `dd`") && e.contains("scale"),
            "{e}"
        );
        let e = Expr::parse("container + 1")
            .unwrap()
            .number(&scope())
            .unwrap_err();
        assert!(e.contains("'large'") && e.contains("number"), "{e}");
        let e = Expr::parse("1 / (d - 95)")
            .unwrap()
            .number(&scope())
            .unwrap_err();
        assert!(e.contains("not a finite number"), "{e}");
    }

    #[test]
    fn the_canonical_form_ignores_spacing_and_keeps_meaning() {
        let a = Expr::parse("0.5*d*1e-3").unwrap();
        let b = Expr::parse(" 0.5 * d * 0.001 ").unwrap();
        assert_eq!(a.to_string(), b.to_string());
        assert_eq!(Expr::parse(&a.to_string()).unwrap(), a);
        assert_ne!(
            a.to_string(),
            Expr::parse("0.5*(d*1e-3)").unwrap().to_string()
        );
    }

    #[test]
    fn derived_quantities_resolve_in_dependency_order_and_cycles_are_named() {
        let derived: BTreeMap<String, Expr> =
            [("area", "pi * radius^2"), ("radius", "0.5 * d * 1e-3")]
                .into_iter()
                .map(|(k, v)| (k.to_string(), Expr::parse(v).unwrap()))
                .collect();
        let mut s = scope();
        evaluate_derived(&derived, &mut s).unwrap();
        assert_eq!(
            s["area"],
            Value::Num(std::f64::consts::PI * (0.5 * 95.0 * 1e-3_f64).powi(2))
        );
        let cyc: BTreeMap<String, Expr> = [("a", "b + 1"), ("b", "a * 2")]
            .into_iter()
            .map(|(k, v)| (k.to_string(), Expr::parse(v).unwrap()))
            .collect();
        let (name, e) = evaluate_derived(&cyc, &mut scope()).unwrap_err();
        assert_eq!(name, "a");
        assert!(e.contains("circle") && e.contains("a, b"), "{e}");
        let shadow: BTreeMap<String, Expr> = [("d".to_string(), Expr::constant(1.0))].into();
        assert!(evaluate_derived(&shadow, &mut scope()).is_err());
    }
}
