//! The host side of the controller: scans macro definitions (first
//! definition wins, calls may precede definitions, recursion refused), runs
//! the script top to bottom, expands calls with their repeat counts, runs
//! `wait`/`pause`, and hands each native command to the driver as text. It
//! mirrors each servo's limits and target so `by` and strict-limit checks
//! work; execution stops at the first error (motion already issued finishes
//! on the controller).

use std::collections::BTreeMap;

use super::lexer;
use super::parser::{self, Command, Dialect, Limit, MoveOp, Pos, Servos, Stmt};
use super::RobixError;
use crate::robot::driver::ServoDriver;

/// The host's mirror of one servo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoState {
    pub minpos: i32,
    pub maxpos: i32,
    pub initpos: i32,
    pub p0pos: i32,
    pub inverted: bool,
    /// Last target sent, units relative to p0pos.
    pub target: i32,
    /// The last target was clamped to a limit.
    pub pinned: bool,
}

impl Default for ServoState {
    fn default() -> Self {
        ServoState {
            minpos: -1400,
            maxpos: 1400,
            initpos: 0,
            p0pos: 3000,
            inverted: false,
            target: 0,
            pinned: false,
        }
    }
}

/// The deepest chain of macro calls a script may make (a macro calling a
/// macro calling …); deeper is error 513 before anything runs.
pub const MAX_MACRO_DEPTH: usize = 64;

/// The interpreter.
#[derive(Debug, Clone)]
pub struct Interpreter {
    pub dialect: Dialect,
    /// Refuse targets beyond the limits (error 102) instead of clamping.
    pub strict_limits: bool,
    /// Statements one run may execute, every macro iteration and `wait`
    /// counted (guards macros repeated forever, empty ones included): 511.
    pub command_budget: u64,
    /// Seconds of `wait` one run may ask for in all: 512.
    pub wait_budget_s: f64,
    /// Wall-clock time one run may take (a script that keeps a real or a
    /// simulated arm busy forever): 512.
    pub wall_budget: std::time::Duration,
    servos: Vec<ServoState>,
    issued: u64,
    waited_s: f64,
    started: Option<std::time::Instant>,
}

impl Interpreter {
    pub fn new(dialect: Dialect) -> Interpreter {
        Interpreter {
            dialect,
            strict_limits: false,
            command_budget: 10_000_000,
            wait_budget_s: 600.0,
            wall_budget: std::time::Duration::from_secs(600),
            servos: vec![ServoState::default(); dialect.max_servo() as usize],
            issued: 0,
            waited_s: 0.0,
            started: None,
        }
    }

    /// Counts one executed statement against the budgets.
    fn spend(&mut self, s: &Stmt, token: &str) -> Result<(), RobixError> {
        self.issued += 1;
        if self.issued > self.command_budget {
            return Err(RobixError::at(511, s.line, s.column, token));
        }
        if self.issued % 1024 == 0 && self.started.is_some_and(|t| t.elapsed() > self.wall_budget) {
            return Err(RobixError::at(512, s.line, s.column, token));
        }
        Ok(())
    }

    /// The host's view of servo `n` (1-based).
    pub fn servo(&self, n: u8) -> Option<&ServoState> {
        self.servos.get((n as usize).wrapping_sub(1))
    }

    /// Sets the host's view of where the servos stand (e.g. at connection).
    pub fn set_targets(&mut self, units: &[i32]) {
        for (s, u) in self.servos.iter_mut().zip(units) {
            s.target = *u;
        }
    }

    /// Parses and runs a script.
    ///
    /// # Errors
    /// The first script error (parse, macro or runtime), or the driver's.
    pub fn run(&mut self, script: &str, driver: &mut dyn ServoDriver) -> Result<(), RobixError> {
        let stmts = self.check(script)?;
        let macros = collect_macros(&stmts);
        self.issued = 0;
        self.waited_s = 0.0;
        self.started = Some(std::time::Instant::now());
        for s in &stmts {
            self.exec(s, &macros, driver)?;
        }
        Ok(())
    }

    /// Parses a script and checks its macros without running it.
    ///
    /// # Errors
    /// Any error found before execution.
    pub fn check(&self, script: &str) -> Result<Vec<Stmt>, RobixError> {
        let toks = lexer::tokenize(script)?;
        let stmts = parser::parse(&toks, self.dialect)?;
        let macros = collect_macros(&stmts);
        // Calls to unknown macros, recursion (direct or indirect), nesting.
        check_calls(&macros)?;
        for s in &stmts {
            if let Command::Call { name, .. } = &s.command {
                if !macros.contains_key(name) {
                    return Err(RobixError::at(104, s.line, s.column, name));
                }
            }
        }
        Ok(stmts)
    }

    fn exec(
        &mut self,
        s: &Stmt,
        macros: &BTreeMap<String, Vec<Stmt>>,
        driver: &mut dyn ServoDriver,
    ) -> Result<(), RobixError> {
        match &s.command {
            Command::MacroDef { .. } => Ok(()),
            Command::Call { name, repeat } => {
                let body = macros
                    .get(name)
                    .ok_or_else(|| RobixError::at(104, s.line, s.column, name))?;
                let mut k: i64 = 0;
                loop {
                    if *repeat > 0 && k >= *repeat as i64 {
                        break;
                    }
                    // Every iteration counts, so an empty body repeated
                    // forever ends too.
                    self.spend(s, name)?;
                    for b in body {
                        self.exec(b, macros, driver)?;
                    }
                    k += 1;
                }
                Ok(())
            }
            Command::Wait { tenths } => {
                let port = |e: crate::robot::driver::DriverError| RobixError {
                    code: 510,
                    message: e.to_string(),
                    line: s.line,
                    column: s.column,
                    token: "wait".into(),
                };
                self.spend(s, "wait")?;
                self.waited_s += *tenths as f64 * 0.1;
                if self.waited_s > self.wait_budget_s {
                    return Err(RobixError::at(512, s.line, s.column, "wait"));
                }
                driver.wait_motion().map_err(port)?;
                driver.pause(*tenths as f64 * 0.1).map_err(port)
            }
            cmd => {
                self.apply(cmd, s)?;
                let text = cmd.to_string();
                self.spend(s, &text)?;
                driver.send(&text).map_err(|e| RobixError {
                    code: 510,
                    message: e.to_string(),
                    line: s.line,
                    column: s.column,
                    token: text.clone(),
                })
            }
        }
    }

    fn indices(&self, servos: &Servos) -> Vec<usize> {
        match servos {
            Servos::All => (0..self.servos.len()).collect(),
            Servos::List(v) => v.iter().map(|n| *n as usize - 1).collect(),
        }
    }

    /// Updates the host mirror for a native command (limits, targets).
    fn apply(&mut self, cmd: &Command, s: &Stmt) -> Result<(), RobixError> {
        match cmd {
            Command::Move { groups, .. } => {
                for g in groups {
                    for i in self.indices(&g.servos) {
                        let st = &mut self.servos[i];
                        let want = match g.op {
                            MoveOp::To(Pos::Units(u)) => u,
                            MoveOp::To(Pos::Minpos) => st.minpos,
                            MoveOp::To(Pos::Maxpos) => st.maxpos,
                            MoveOp::To(Pos::Initpos) => st.initpos,
                            MoveOp::By(d) => st.target.saturating_add(d),
                        };
                        let clamped = want.clamp(st.minpos, st.maxpos);
                        if clamped != want && self.strict_limits {
                            return Err(RobixError::at(102, s.line, s.column, &want.to_string()));
                        }
                        st.pinned = clamped != want;
                        st.target = clamped;
                    }
                }
            }
            Command::Limit {
                limit,
                servos,
                value,
            } => {
                for i in self.indices(servos) {
                    let st = &mut self.servos[i];
                    let d = ServoState::default();
                    match limit {
                        Limit::Minpos => st.minpos = value.unwrap_or(d.minpos),
                        Limit::Maxpos => st.maxpos = value.unwrap_or(d.maxpos),
                        Limit::Initpos => st.initpos = value.unwrap_or(d.initpos),
                        Limit::P0pos => st.p0pos = value.unwrap_or(d.p0pos),
                    }
                    if st.p0pos + st.minpos < 800
                        || st.p0pos + st.maxpos > 5400
                        || st.minpos > st.maxpos
                    {
                        return Err(RobixError::at(102, s.line, s.column, &cmd.to_string()));
                    }
                }
            }
            Command::Invert { servos, on } => {
                for i in self.indices(servos) {
                    self.servos[i].inverted = *on;
                }
            }
            Command::Restart => {
                for st in &mut self.servos {
                    st.target = st.initpos;
                }
            }
            _ => {}
        }
        Ok(())
    }
}

fn collect_macros(stmts: &[Stmt]) -> BTreeMap<String, Vec<Stmt>> {
    let mut m = BTreeMap::new();
    for s in stmts {
        if let Command::MacroDef { name, body } = &s.command {
            m.entry(name.clone()).or_insert_with(|| body.clone());
        }
    }
    m
}

/// Checks every macro's calls in one pass over the call graph (each macro
/// visited once, iteratively, so thousands of macros check in linear time
/// and no chain overflows the stack): unknown macros (104), recursion
/// (504), chains deeper than [`MAX_MACRO_DEPTH`] (513).
fn check_calls(macros: &BTreeMap<String, Vec<Stmt>>) -> Result<(), RobixError> {
    #[derive(Clone, Copy)]
    enum Mark {
        Open,
        /// Done: the deepest chain of calls below it, this macro included.
        Depth(usize),
    }
    let mut marks: BTreeMap<&str, Mark> = BTreeMap::new();
    for root in macros.keys() {
        if marks.contains_key(root.as_str()) {
            continue;
        }
        // Frames: (macro, index of the next statement of its body to look at, deepest so far).
        let mut stack: Vec<(&str, usize, usize)> = vec![(root.as_str(), 0, 0)];
        marks.insert(root.as_str(), Mark::Open);
        while let Some(top) = stack.last_mut() {
            let (name, i, deepest) = *top;
            let body = &macros[name];
            let Some(st) = body.get(i) else {
                let depth = deepest + 1;
                marks.insert(name, Mark::Depth(depth));
                stack.pop();
                if let Some(parent) = stack.last_mut() {
                    parent.2 = parent.2.max(depth);
                }
                continue;
            };
            top.1 += 1;
            let Command::Call { name: callee, .. } = &st.command else {
                continue;
            };
            let Some((key, _)) = macros.get_key_value(callee) else {
                return Err(RobixError::at(104, st.line, st.column, callee));
            };
            match marks.get(key.as_str()) {
                Some(Mark::Open) => return Err(RobixError::at(504, st.line, st.column, callee)),
                Some(Mark::Depth(d)) => {
                    let d = *d;
                    if let Some(t) = stack.last_mut() {
                        t.2 = t.2.max(d);
                    }
                }
                None => {
                    if stack.len() >= MAX_MACRO_DEPTH {
                        return Err(RobixError::at(513, st.line, st.column, callee));
                    }
                    marks.insert(key.as_str(), Mark::Open);
                    stack.push((key.as_str(), 0, 0));
                }
            }
            if let Some(Mark::Depth(d)) = marks.get(key.as_str()) {
                if stack.len() + d > MAX_MACRO_DEPTH {
                    return Err(RobixError::at(513, st.line, st.column, callee));
                }
            }
        }
    }
    Ok(())
}
