//! The expression parser: text → nodes of a [`Graph`], with the column of every error.
//!
//! Grammar (usual precedence; `^` binds tighter than unary minus and is right-associative,
//! so `-q^2` is −(q²) and `2^3^2` is 2⁹):
//! ```text
//! sum     := product (("+" | "-") product)*
//! product := unary (("*" | "/") unary)*
//! unary   := ("-" | "+") unary | power
//! power   := atom (("^" | "**") unary)?
//! atom    := number | name | function "(" sum ")" | "(" sum ")"
//! ```

use super::graph::{Func, Graph, NodeId};
use std::collections::HashMap;

/// An expression that cannot be compiled: what is wrong and where (1-based column).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("column {column}: {message}")]
pub struct ExprError {
    /// 1-based column (in characters) of the offending token; 0 for the whole expression.
    pub column: usize,
    /// What is wrong.
    pub message: String,
}

/// What a name in an expression may stand for.
#[derive(Debug, Clone, Copy)]
pub enum Symbol {
    /// The i-th variable.
    Var(usize),
    /// A named constant.
    Const(f64),
}

/// The names an expression may use: variables and parameters.
pub trait Scope {
    /// What `name` stands for.
    fn lookup(&self, name: &str) -> Option<Symbol>;
    /// The names, listed in the message for an unknown one.
    fn describe(&self) -> String;
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Op(&'static str),
    LParen,
    RParen,
    End,
}

struct Lexer {
    toks: Vec<(Tok, usize)>,
}

fn lex(text: &str) -> Result<Lexer, ExprError> {
    let chars: Vec<char> = text.chars().collect();
    let mut toks = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let col = i + 1;
        if c.is_whitespace() {
            i += 1;
            continue;
        }
        if c.is_ascii_digit() || (c == '.' && chars.get(i + 1).is_some_and(|d| d.is_ascii_digit()))
        {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                i += 1;
            }
            if i < chars.len() && (chars[i] == 'e' || chars[i] == 'E') {
                let mut j = i + 1;
                if j < chars.len() && (chars[j] == '+' || chars[j] == '-') {
                    j += 1;
                }
                if j < chars.len() && chars[j].is_ascii_digit() {
                    i = j;
                    while i < chars.len() && chars[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let s: String = chars[start..i].iter().collect();
            let v: f64 = s.parse().map_err(|_| ExprError {
                column: col,
                message: format!("`{s}` is not a number"),
            })?;
            if !v.is_finite() {
                return Err(ExprError {
                    column: col,
                    message: format!("`{s}` is not a finite number"),
                });
            }
            toks.push((Tok::Num(v), col));
            continue;
        }
        if c.is_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            toks.push((Tok::Name(chars[start..i].iter().collect()), col));
            continue;
        }
        let tok = match c {
            '(' => Tok::LParen,
            ')' => Tok::RParen,
            '+' => Tok::Op("+"),
            '-' => Tok::Op("-"),
            '/' => Tok::Op("/"),
            '^' => Tok::Op("^"),
            '*' if chars.get(i + 1) == Some(&'*') => {
                i += 1;
                Tok::Op("^")
            }
            '*' => Tok::Op("*"),
            other => {
                return Err(ExprError {
                    column: col,
                    message: format!("unexpected character `{other}`"),
                })
            }
        };
        toks.push((tok, col));
        i += 1;
    }
    toks.push((Tok::End, chars.len() + 1));
    Ok(Lexer { toks })
}

/// Parses `text` into `graph`; returns the root node and, for every node the text
/// created, the column it starts at (to point at a singularity).
pub fn parse(
    text: &str,
    scope: &dyn Scope,
    graph: &mut Graph,
) -> Result<(NodeId, HashMap<NodeId, usize>), ExprError> {
    let lexer = lex(text)?;
    if lexer.toks.len() == 1 {
        return Err(ExprError {
            column: 0,
            message: "is empty".into(),
        });
    }
    let mut p = Parser {
        toks: lexer.toks,
        pos: 0,
        scope,
        graph,
        columns: HashMap::new(),
        depth: 0,
    };
    let root = p.sum()?;
    let (tok, col) = p.peek();
    if *tok != Tok::End {
        let message = match tok {
            Tok::RParen => "unmatched `)`".to_string(),
            _ => format!("expected an operator, found {}", describe(tok)),
        };
        return Err(ExprError {
            column: col,
            message,
        });
    }
    Ok((root, p.columns))
}

fn describe(t: &Tok) -> String {
    match t {
        Tok::Num(v) => format!("the number {v}"),
        Tok::Name(n) => format!("`{n}`"),
        Tok::Op(o) => format!("`{o}`"),
        Tok::LParen => "`(`".into(),
        Tok::RParen => "`)`".into(),
        Tok::End => "the end of the expression".into(),
    }
}

struct Parser<'a> {
    toks: Vec<(Tok, usize)>,
    pos: usize,
    scope: &'a dyn Scope,
    graph: &'a mut Graph,
    columns: HashMap<NodeId, usize>,
    depth: usize,
}

/// Nesting deeper than this is refused (the parser recurses; a stack overflow would abort).
const MAX_DEPTH: usize = 200;

impl Parser<'_> {
    fn peek(&self) -> (&Tok, usize) {
        let (t, c) = &self.toks[self.pos];
        (t, *c)
    }

    fn next(&mut self) -> (Tok, usize) {
        let t = self.toks[self.pos].clone();
        if self.pos + 1 < self.toks.len() {
            self.pos += 1;
        }
        t
    }

    fn mark(&mut self, id: NodeId, column: usize) -> NodeId {
        self.columns.entry(id).or_insert(column);
        id
    }

    fn sum(&mut self) -> Result<NodeId, ExprError> {
        let (_, col) = self.peek();
        let mut acc = self.product()?;
        loop {
            match self.peek().0 {
                Tok::Op("+") => {
                    self.next();
                    let r = self.product()?;
                    acc = self.graph.add(acc, r);
                }
                Tok::Op("-") => {
                    self.next();
                    let r = self.product()?;
                    acc = self.graph.sub(acc, r);
                }
                _ => return Ok(acc),
            }
            acc = self.mark(acc, col);
        }
    }

    fn product(&mut self) -> Result<NodeId, ExprError> {
        let (_, col) = self.peek();
        let mut acc = self.unary()?;
        loop {
            match self.peek().0 {
                Tok::Op("*") => {
                    self.next();
                    let r = self.unary()?;
                    acc = self.graph.mul(acc, r);
                }
                Tok::Op("/") => {
                    self.next();
                    let r = self.unary()?;
                    acc = self.graph.div(acc, r);
                }
                _ => return Ok(acc),
            }
            acc = self.mark(acc, col);
        }
    }

    fn unary(&mut self) -> Result<NodeId, ExprError> {
        let (_, col) = self.peek();
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(ExprError {
                column: col,
                message: format!("nested more than {MAX_DEPTH} levels deep"),
            });
        }
        let r = self.unary_inner(col);
        self.depth -= 1;
        r
    }

    fn unary_inner(&mut self, col: usize) -> Result<NodeId, ExprError> {
        match self.peek().0 {
            Tok::Op("-") => {
                self.next();
                let a = self.unary()?;
                let n = self.graph.neg(a);
                Ok(self.mark(n, col))
            }
            Tok::Op("+") => {
                self.next();
                self.unary()
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<NodeId, ExprError> {
        let (_, col) = self.peek();
        let base = self.atom()?;
        if self.peek().0 == &Tok::Op("^") {
            self.next();
            let exp = self.unary()?;
            let n = self.graph.pow(base, exp);
            return Ok(self.mark(n, col));
        }
        Ok(base)
    }

    fn atom(&mut self) -> Result<NodeId, ExprError> {
        let (tok, col) = self.next();
        match tok {
            Tok::Num(v) => Ok(self.graph.constant(v)),
            Tok::LParen => {
                let inner = self.sum()?;
                self.expect_close(col)?;
                Ok(inner)
            }
            Tok::Name(name) => {
                if self.peek().0 == &Tok::LParen {
                    let Some(f) = Func::by_name(&name) else {
                        return Err(ExprError {
                            column: col,
                            message: format!(
                                "unknown function `{name}` (functions: {})",
                                function_list()
                            ),
                        });
                    };
                    self.next();
                    let arg = self.sum()?;
                    self.expect_close(col)?;
                    let n = self.graph.call(f, arg);
                    return Ok(self.mark(n, col));
                }
                if Func::by_name(&name).is_some() {
                    return Err(ExprError {
                        column: col,
                        message: format!("`{name}` is a function: write {name}(…)"),
                    });
                }
                match self.scope.lookup(&name) {
                    Some(Symbol::Var(i)) => Ok(self.graph.var(i)),
                    Some(Symbol::Const(v)) => Ok(self.graph.constant(v)),
                    None if name == "pi" => Ok(self.graph.constant(std::f64::consts::PI)),
                    None => Err(ExprError {
                        column: col,
                        message: format!(
                            "unknown name `{name}` ({}; the constant pi)",
                            self.scope.describe()
                        ),
                    }),
                }
            }
            other => Err(ExprError {
                column: col,
                message: format!(
                    "expected a number, a name or `(`, found {}",
                    describe(&other)
                ),
            }),
        }
    }

    fn expect_close(&mut self, open: usize) -> Result<(), ExprError> {
        let (tok, col) = self.next();
        if tok == Tok::RParen {
            return Ok(());
        }
        Err(ExprError {
            column: col,
            message: format!(
                "expected `)` to close the `(` of column {open}, found {}",
                describe(&tok)
            ),
        })
    }
}

fn function_list() -> String {
    Func::ALL
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Qp;
    impl Scope for Qp {
        fn lookup(&self, name: &str) -> Option<Symbol> {
            match name {
                "q" => Some(Symbol::Var(0)),
                "p" => Some(Symbol::Var(1)),
                "k" => Some(Symbol::Const(3.0)),
                _ => None,
            }
        }
        fn describe(&self) -> String {
            "states: q, p; parameters: k".into()
        }
    }

    fn err(text: &str) -> ExprError {
        parse(text, &Qp, &mut Graph::new()).unwrap_err()
    }

    fn value(text: &str) -> f64 {
        let mut g = Graph::new();
        let (root, _) = parse(text, &Qp, &mut g).unwrap();
        g.constant_value(root).expect("a constant expression")
    }

    #[test]
    fn precedence_is_the_usual_one() {
        assert_eq!(value("1 + 2*3"), 7.0);
        assert_eq!(value("-2^2"), -4.0);
        assert_eq!(value("2^3^2"), 512.0);
        assert_eq!(value("2**3"), 8.0);
        assert_eq!(value("(1 + 2)*3 - 4/2"), 7.0);
        assert_eq!(value("k*1.5e1"), 45.0);
        assert_eq!(value("2^-1"), 0.5);
    }

    #[test]
    fn errors_name_the_column() {
        assert_eq!(err("p^2/2 + x").column, 9);
        assert!(err("p^2/2 + x").message.contains("unknown name `x`"));
        assert_eq!(err("cos(q").column, 6);
        assert_eq!(err("q p").column, 3);
        assert_eq!(err("q + ").column, 5);
        assert!(err("foo(q)").message.contains("unknown function"));
        assert!(err("sin + q").message.contains("is a function"));
        assert_eq!(err("q ) ").message, "unmatched `)`");
        assert_eq!(err("q # 2").column, 3);
        assert_eq!(err("  ").message, "is empty");
        assert!(err(&format!("{}q", "(".repeat(100_000)))
            .message
            .contains("nested"));
        assert!(err("1e999").message.contains("not a finite number"));
    }
}
