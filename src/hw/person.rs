//! The person at a real board, spoken to on the terminal (`--opponent
//! person`): the loop's messages go to standard error, the one question
//! (which piece a pawn becomes) is answered on standard input. With no
//! terminal (standard input closed or not answering) the question times
//! out to a queen, as the design says.

use std::io::{BufRead, Write};
use std::sync::mpsc;
use std::time::Duration;

use shakmaty::{Role, Square};

use crate::game::seams::Opponent;

/// A person at the terminal.
pub struct TerminalPerson {
    answers: mpsc::Receiver<String>,
    out: Box<dyn Write + Send>,
}

impl TerminalPerson {
    /// Reads answers from standard input (on its own thread, so a question
    /// can time out) and speaks on standard error.
    pub fn new() -> TerminalPerson {
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let stdin = std::io::stdin();
            for line in stdin.lock().lines().map_while(Result::ok) {
                // At most one short answer line per question.
                let l: String = line.chars().take(32).collect();
                if tx.send(l).is_err() {
                    return;
                }
            }
        });
        TerminalPerson {
            answers: rx,
            out: Box::new(std::io::stderr()),
        }
    }

    fn say(&mut self, text: &str) {
        let _ = writeln!(self.out, "[to the person] {text}");
    }
}

impl Default for TerminalPerson {
    fn default() -> Self {
        TerminalPerson::new()
    }
}

impl Opponent for TerminalPerson {
    fn your_turn(&mut self, robot_played: Option<&str>) {
        match robot_played {
            Some(m) => self.say(&format!("I played {m}. Your move.")),
            None => self.say("Your move."),
        }
    }
    fn redo_your_move(&mut self, why: &str) {
        self.say(&format!(
            "Redo your move: {why}. Put the pieces back as they were and move again."
        ));
    }
    fn remind(&mut self, waited_s: f64) {
        self.say(&format!(
            "Still waiting for your move ({waited_s:.0} s). Take your hand off the board when you are done."
        ));
    }
    fn promotion(&mut self, square: Square, timeout_s: f64) -> Option<Role> {
        self.say(&format!(
            "Your pawn reached {square}: which piece? q, r, b or n (a queen in {timeout_s:.0} s)"
        ));
        while let Ok(a) = self
            .answers
            .recv_timeout(Duration::from_secs_f64(timeout_s.max(0.0)))
        {
            match a.trim().to_ascii_lowercase().as_str() {
                "q" | "queen" => return Some(Role::Queen),
                "r" | "rook" => return Some(Role::Rook),
                "b" | "bishop" => return Some(Role::Bishop),
                "n" | "knight" => return Some(Role::Knight),
                other => self.say(&format!("{other:?}: answer q, r, b or n")),
            }
        }
        None
    }
    fn move_seen(&mut self, san: &str) {
        self.say(&format!("I saw {san}."));
    }
}
