//! The Robix script language (see `docs/robix-script.md` in the shared docs):
//! a lexer, a parser to commands, and an interpreter that runs the host side
//! (macros, `wait`/`pause`, error reporting) and hands every native command to
//! a [`ServoDriver`](crate::robot::driver::ServoDriver) as text — exactly what
//! the hardware controller receives.
//!
//! ```
//! use marineblue::robot::{driver::RecordingDriver, robix::{Dialect, Interpreter}};
//! let mut driver = RecordingDriver::default();
//! let mut robix = Interpreter::new(Dialect::Lpt);
//! robix.run("macro open\n move 5 to -1400\nend\nmaxspd all 50; open; move 1,2 to 300, 3 by -20", &mut driver).unwrap();
//! assert_eq!(driver.commands[1], "move 5 to -1400");
//! ```

pub mod interp;
pub mod lexer;
pub mod parser;

pub use interp::{Interpreter, ServoState};
pub use parser::{Command, Dialect};

/// A script error: code, message, where, and the offending token.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("error {code} at line {line}, column {column} ({token:?}): {message}")]
pub struct RobixError {
    pub code: u16,
    pub message: String,
    pub line: usize,
    pub column: usize,
    pub token: String,
}

/// The controller's message for an error code.
pub fn message(code: u16) -> &'static str {
    match code {
        100 => "Token too long.",
        101 => "Number is invalid.",
        102 => "Number is out of range.",
        103 => "End of command expected.",
        104 => "Command not recognized.",
        105 => "Duplicate digout number.",
        106 => "Duplicate servo number.",
        107 => "Move type required: to, by.",
        108 => "Requires 'to', not 'by'.",
        109 => "Invalid option.",
        110 => "State expected: on, off.",
        111 => "Servo property is read-only.",
        130 => "Cannot perform task at this time.",
        131 => "Move not allowed for this type of servo.",
        500 => "Invalid servo list.",
        501 => "Invalid servo ID.",
        502 => "Misplaced 'end' keyword.",
        503 => "Not allowed in macro definitions.",
        504 => "Cannot call the same macro in its own definition.",
        505 => "Please use 'wait'. 'wait' replaces 'pause'.",
        510 => "The controller port failed.",
        511 => "Macro repeats exceeded the run's command budget.",
        512 => "The run exceeded its time budget (wait or wall clock).",
        513 => "Macro calls are nested too deeply.",
        _ => "Unknown error.",
    }
}

impl RobixError {
    pub fn at(code: u16, line: usize, column: usize, token: &str) -> RobixError {
        RobixError {
            code,
            message: message(code).to_string(),
            line,
            column,
            token: token.to_string(),
        }
    }
}
