//! Robix commands: parsing token lines into commands, and printing commands
//! back as canonical native-command text (`print(parse(x)) == x` for
//! canonical text).

use std::fmt;

use super::lexer::{Kind, Token};
use super::RobixError;

/// Which controller's language.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dialect {
    /// RCS-6 on the parallel port (MarineBlue's): `pause`, `aux`, `forget`, 6 servos.
    #[default]
    Lpt,
    /// Usbor: `wait`, `digout`, 32 servos.
    Usb,
}

impl Dialect {
    pub fn max_servo(self) -> u8 {
        match self {
            Dialect::Lpt => 6,
            Dialect::Usb => 32,
        }
    }
}

/// A set of servos: `all` or an explicit list (1-based, in order written).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Servos {
    All,
    List(Vec<u8>),
}

impl fmt::Display for Servos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Servos::All => write!(f, "all"),
            Servos::List(v) => {
                let s: Vec<String> = v.iter().map(|n| n.to_string()).collect();
                write!(f, "{}", s.join(","))
            }
        }
    }
}

/// A target position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pos {
    Units(i32),
    Minpos,
    Maxpos,
    Initpos,
}

/// `to` or `by`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MoveOp {
    To(Pos),
    By(i32),
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Group {
    pub servos: Servos,
    pub op: MoveOp,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    Maxspd,
    Accel,
    Decel,
    Accdec,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    Minpos,
    Maxpos,
    Initpos,
    P0pos,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Power {
    On,
    Off,
    Percent(u8),
}

/// One command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Command {
    Move {
        jump: bool,
        groups: Vec<Group>,
    },
    Param {
        param: Param,
        servos: Servos,
        value: i32,
    },
    Limit {
        limit: Limit,
        servos: Servos,
        value: Option<i32>,
    },
    Invert {
        servos: Servos,
        on: bool,
    },
    Power {
        servos: Servos,
        power: Power,
    },
    /// `wait n` / `pause n`: host side.
    Wait {
        tenths: i32,
    },
    /// `digout` (usb) or `aux` (lpt).
    Output {
        aux: bool,
        outputs: Vec<u8>,
        on: bool,
    },
    Restart,
    Forget,
    /// `macro name` … `end`: host side.
    MacroDef {
        name: String,
        body: Vec<Stmt>,
    },
    /// A macro call with its repeat count (≤ 0: forever).
    Call {
        name: String,
        repeat: i32,
    },
}

impl Command {
    /// Whether this command goes to the controller (rather than being host-side).
    pub fn is_native(&self) -> bool {
        !matches!(
            self,
            Command::Wait { .. } | Command::MacroDef { .. } | Command::Call { .. }
        )
    }
}

impl fmt::Display for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Command::Move { jump, groups } => {
                write!(f, "{}", if *jump { "jump " } else { "move " })?;
                for (i, g) in groups.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    match g.op {
                        MoveOp::To(Pos::Units(u)) => write!(f, "{} to {u}", g.servos)?,
                        MoveOp::To(Pos::Minpos) => write!(f, "{} to minpos", g.servos)?,
                        MoveOp::To(Pos::Maxpos) => write!(f, "{} to maxpos", g.servos)?,
                        MoveOp::To(Pos::Initpos) => write!(f, "{} to initpos", g.servos)?,
                        MoveOp::By(d) => write!(f, "{} by {d}", g.servos)?,
                    }
                }
                Ok(())
            }
            Command::Param {
                param,
                servos,
                value,
            } => {
                let k = match param {
                    Param::Maxspd => "maxspd",
                    Param::Accel => "accel",
                    Param::Decel => "decel",
                    Param::Accdec => "accdec",
                };
                write!(f, "{k} {servos} {value}")
            }
            Command::Limit {
                limit,
                servos,
                value,
            } => {
                let k = match limit {
                    Limit::Minpos => "minpos",
                    Limit::Maxpos => "maxpos",
                    Limit::Initpos => "initpos",
                    Limit::P0pos => "p0pos",
                };
                match value {
                    Some(v) => write!(f, "{k} {servos} {v}"),
                    None => write!(f, "{k} {servos} default"),
                }
            }
            Command::Invert { servos, on } => {
                write!(f, "invert {servos} {}", if *on { "on" } else { "off" })
            }
            Command::Power { servos, power } => match power {
                Power::On => write!(f, "power {servos} on"),
                Power::Off => write!(f, "power {servos} off"),
                Power::Percent(p) => write!(f, "power {servos} {p}"),
            },
            Command::Wait { tenths } => write!(f, "wait {tenths}"),
            Command::Output { aux, outputs, on } => {
                let s: Vec<String> = outputs.iter().map(|n| n.to_string()).collect();
                write!(
                    f,
                    "{} {} {}",
                    if *aux { "aux" } else { "digout" },
                    s.join(","),
                    if *on { "on" } else { "off" }
                )
            }
            Command::Restart => write!(f, "restart"),
            Command::Forget => write!(f, "forget"),
            Command::MacroDef { name, .. } => write!(f, "macro {name}"),
            Command::Call { name, repeat } => write!(f, "{name} {repeat}"),
        }
    }
}

/// A command with where it was written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stmt {
    pub command: Command,
    pub line: usize,
    pub column: usize,
}

struct Cursor<'a> {
    toks: &'a [Token],
    i: usize,
    dialect: Dialect,
}

impl<'a> Cursor<'a> {
    fn peek(&self) -> &'a Token {
        &self.toks[self.i.min(self.toks.len() - 1)]
    }
    fn next(&mut self) -> &'a Token {
        let t = self.peek();
        if self.i < self.toks.len() {
            self.i += 1;
        }
        t
    }
    fn err(&self, code: u16, t: &Token) -> RobixError {
        RobixError::at(code, t.line, t.column, &t.text)
    }
    fn word(&self) -> Option<&'a str> {
        match &self.peek().kind {
            Kind::Word(w) => Some(w.as_str()),
            _ => None,
        }
    }
    fn int(&mut self, code_if_missing: u16) -> Result<i64, RobixError> {
        let t = self.next();
        match t.kind {
            Kind::Int(n) => Ok(n),
            _ => Err(self.err(code_if_missing, t)),
        }
    }
    fn end(&mut self) -> Result<(), RobixError> {
        let t = self.next();
        if t.kind == Kind::End {
            Ok(())
        } else {
            Err(self.err(103, t))
        }
    }
    fn servo_number(&mut self) -> Result<u8, RobixError> {
        let t = self.next();
        match t.kind {
            Kind::Int(n) if n >= 1 && n <= self.dialect.max_servo() as i64 => Ok(n as u8),
            Kind::Int(_) => Err(self.err(501, t)),
            _ => Err(self.err(500, t)),
        }
    }
    /// `all` or n[,n…] (stops before a comma not followed by a number).
    fn servos(&mut self, seen: &mut Vec<u8>) -> Result<Servos, RobixError> {
        if self.word() == Some("all") {
            let t = self.next();
            if !seen.is_empty() {
                return Err(self.err(106, t));
            }
            seen.extend(1..=self.dialect.max_servo());
            return Ok(Servos::All);
        }
        let mut v = Vec::new();
        loop {
            let t = self.peek();
            let n = self.servo_number()?;
            if seen.contains(&n) {
                return Err(self.err(106, t));
            }
            seen.push(n);
            v.push(n);
            let comma_then_int = self.peek().kind == Kind::Comma
                && matches!(
                    self.toks.get(self.i + 1).map(|t| &t.kind),
                    Some(Kind::Int(_))
                );
            if !comma_then_int {
                break;
            }
            self.next();
        }
        Ok(Servos::List(v))
    }
}

fn in_range(c: &Cursor, t: &Token, v: i64, lo: i64, hi: i64) -> Result<i32, RobixError> {
    if v < lo || v > hi {
        Err(c.err(102, t))
    } else {
        Ok(v as i32)
    }
}

/// Parses a whole script into statements (macro bodies nested in their definitions).
///
/// # Errors
/// The first error, with code, line, column and token.
pub fn parse(tokens: &[Token], dialect: Dialect) -> Result<Vec<Stmt>, RobixError> {
    let mut c = Cursor {
        toks: tokens,
        i: 0,
        dialect,
    };
    let mut top = Vec::new();
    let mut current: Option<(String, usize, usize, Vec<Stmt>)> = None;
    while c.i < tokens.len() {
        if c.peek().kind == Kind::End {
            c.next();
            continue;
        }
        let t = c.peek();
        let (line, column) = (t.line, t.column);
        match c.word() {
            Some("macro") => {
                c.next();
                if current.is_some() {
                    return Err(c.err(503, t));
                }
                let nt = c.next();
                let Kind::Word(name) = &nt.kind else {
                    return Err(c.err(104, nt));
                };
                c.end()?;
                current = Some((name.clone(), line, column, Vec::new()));
            }
            Some("end") => {
                c.next();
                c.end()?;
                match current.take() {
                    Some((name, l, col, body)) => top.push(Stmt {
                        command: Command::MacroDef { name, body },
                        line: l,
                        column: col,
                    }),
                    None => return Err(c.err(502, t)),
                }
            }
            _ => {
                let command = parse_command(&mut c)?;
                let s = Stmt {
                    command,
                    line,
                    column,
                };
                match &mut current {
                    Some((_, _, _, body)) => body.push(s),
                    None => top.push(s),
                }
            }
        }
    }
    if let Some((name, l, col, _)) = current {
        return Err(RobixError {
            code: 502,
            message: format!("Macro '{name}' has no 'end'."),
            line: l,
            column: col,
            token: name,
        });
    }
    Ok(top)
}

/// Parses one native command line (what a controller receives).
///
/// # Errors
/// As [`parse`]; host-side commands (wait, macros) are refused with 104.
pub fn parse_native(text: &str, dialect: Dialect) -> Result<Command, RobixError> {
    let toks = super::lexer::tokenize(text)?;
    let mut c = Cursor {
        toks: &toks,
        i: 0,
        dialect,
    };
    while c.peek().kind == Kind::End && c.i + 1 < toks.len() {
        c.next();
    }
    let first = c.peek().clone();
    let cmd = parse_command(&mut c)?;
    if !cmd.is_native() {
        return Err(RobixError::at(104, first.line, first.column, &first.text));
    }
    Ok(cmd)
}

fn on_off(c: &mut Cursor) -> Result<bool, RobixError> {
    let t = c.next();
    match &t.kind {
        Kind::Word(w) if w == "on" => Ok(true),
        Kind::Word(w) if w == "off" => Ok(false),
        _ => Err(c.err(110, t)),
    }
}

fn parse_command(c: &mut Cursor) -> Result<Command, RobixError> {
    let t = c.next();
    let word = match &t.kind {
        Kind::Word(w) => w.clone(),
        _ => return Err(c.err(104, t)),
    };
    let cmd = match word.as_str() {
        "move" | "jump" => {
            let mut seen = Vec::new();
            let mut groups = Vec::new();
            loop {
                let servos = c.servos(&mut seen)?;
                let op_tok = c.next();
                let op = match &op_tok.kind {
                    Kind::Word(w) if w == "to" => {
                        let pt = c.next();
                        match &pt.kind {
                            Kind::Int(n) => {
                                MoveOp::To(Pos::Units(in_range(c, pt, *n, -2200, 2400)?))
                            }
                            Kind::Word(w) if w == "minpos" => MoveOp::To(Pos::Minpos),
                            Kind::Word(w) if w == "maxpos" => MoveOp::To(Pos::Maxpos),
                            Kind::Word(w) if w == "initpos" => MoveOp::To(Pos::Initpos),
                            _ => return Err(c.err(101, pt)),
                        }
                    }
                    Kind::Word(w) if w == "by" => {
                        let pt = c.next();
                        match &pt.kind {
                            Kind::Int(n) => MoveOp::By(in_range(c, pt, *n, -4600, 4600)?),
                            Kind::Word(w)
                                if ["minpos", "maxpos", "initpos"].contains(&w.as_str()) =>
                            {
                                return Err(c.err(108, pt))
                            }
                            _ => return Err(c.err(101, pt)),
                        }
                    }
                    _ => return Err(c.err(107, op_tok)),
                };
                groups.push(Group { servos, op });
                if c.peek().kind == Kind::Comma {
                    c.next();
                    continue;
                }
                break;
            }
            Command::Move {
                jump: word == "jump",
                groups,
            }
        }
        "maxspd" | "accel" | "decel" | "accdec" => {
            let servos = c.servos(&mut Vec::new())?;
            let vt = c.peek();
            let v = c.int(101)?;
            let value = in_range(c, vt, v, 1, 10000)?;
            let param = match word.as_str() {
                "maxspd" => Param::Maxspd,
                "accel" => Param::Accel,
                "decel" => Param::Decel,
                _ => Param::Accdec,
            };
            Command::Param {
                param,
                servos,
                value,
            }
        }
        "minpos" | "maxpos" | "initpos" | "p0pos" => {
            let servos = c.servos(&mut Vec::new())?;
            let vt = c.next();
            let value = match &vt.kind {
                Kind::Word(w) if w == "default" => None,
                Kind::Int(n) if word == "p0pos" => Some(in_range(c, vt, *n, 800, 5400)?),
                Kind::Int(n) => Some(in_range(c, vt, *n, -2200, 2400)?),
                _ => return Err(c.err(101, vt)),
            };
            let limit = match word.as_str() {
                "minpos" => Limit::Minpos,
                "maxpos" => Limit::Maxpos,
                "initpos" => Limit::Initpos,
                _ => Limit::P0pos,
            };
            Command::Limit {
                limit,
                servos,
                value,
            }
        }
        "invert" => {
            let servos = c.servos(&mut Vec::new())?;
            Command::Invert {
                servos,
                on: on_off(c)?,
            }
        }
        "power" => {
            let servos = c.servos(&mut Vec::new())?;
            let vt = c.next();
            let power = match &vt.kind {
                Kind::Word(w) if w == "on" => Power::On,
                Kind::Word(w) if w == "off" => Power::Off,
                Kind::Int(n) => Power::Percent(in_range(c, vt, *n, 1, 100)? as u8),
                _ => return Err(c.err(110, vt)),
            };
            Command::Power { servos, power }
        }
        "wait" | "pause" => {
            if word == "pause" && c.dialect == Dialect::Usb {
                return Err(c.err(505, t));
            }
            if word == "wait" && c.dialect == Dialect::Lpt {
                return Err(c.err(104, t));
            }
            let vt = c.peek();
            let n = c.int(101)?;
            Command::Wait {
                tenths: in_range(c, vt, n, 0, 100_000)?,
            }
        }
        "digout" | "aux" => {
            let aux = word == "aux";
            if aux != (c.dialect == Dialect::Lpt) {
                return Err(c.err(104, t));
            }
            let mut outputs = Vec::new();
            loop {
                let nt = c.peek();
                let n = c.int(101)?;
                let n = in_range(c, nt, n, 1, 32)? as u8;
                if outputs.contains(&n) {
                    return Err(c.err(105, nt));
                }
                outputs.push(n);
                if c.peek().kind == Kind::Comma {
                    c.next();
                } else {
                    break;
                }
            }
            Command::Output {
                aux,
                outputs,
                on: on_off(c)?,
            }
        }
        "restart" => Command::Restart,
        "forget" => Command::Forget,
        "to" | "by" | "all" | "on" | "off" | "default" | "minpos_" => return Err(c.err(104, t)),
        name => {
            // `name [n]` and nothing else: anything more means no such command.
            let after = c
                .toks
                .get(c.i + usize::from(matches!(c.peek().kind, Kind::Int(_))))
                .map(|t| &t.kind);
            if !matches!(after, Some(Kind::End) | None) {
                return Err(c.err(104, t));
            }
            let repeat = match c.peek().kind {
                Kind::Int(_) => {
                    let vt = c.peek();
                    let n = c.int(101)?;
                    in_range(c, vt, n, i32::MIN as i64, i32::MAX as i64)?
                }
                _ => 1,
            };
            Command::Call {
                name: name.to_string(),
                repeat,
            }
        }
    };
    c.end()?;
    Ok(cmd)
}
