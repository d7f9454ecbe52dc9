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
    fn restore_board(&mut self, board: &str, wrong: &[String]) {
        self.say(&format!(
            "I could not put the board right: please set it up as {board} ({}), then take your hand off the board.",
            wrong.join("; ")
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

/// The twin's person, told over HTTP (`--opponent http://HOST:PORT/api/person`,
/// the address `twin serve` prints): what the loop would say aloud to a
/// person at a real board goes to the twin's person instead, who hears it
/// as the twin's own person does. A message that does not arrive is said
/// on standard error and the game goes on (a person who did not hear).
pub struct RemotePerson {
    url: super::http::Url,
    out: Box<dyn Write + Send>,
}

/// How long one message to the remote person may take.
const REMOTE_TIMEOUT: Duration = Duration::from_secs(5);

impl RemotePerson {
    /// # Errors
    /// Not an `http://` address.
    pub fn new(url: &str) -> Result<RemotePerson, String> {
        Ok(RemotePerson {
            url: super::http::Url::parse(url).map_err(|e| format!("--opponent {e}"))?,
            out: Box::new(std::io::stderr()),
        })
    }

    fn tell(&mut self, message: serde_json::Value) -> Option<serde_json::Value> {
        match self.url.request(
            Some(&message.to_string()),
            "application/json",
            REMOTE_TIMEOUT,
            64 * 1024,
        ) {
            Ok(body) => serde_json::from_slice(&body).ok(),
            Err(e) => {
                let _ = writeln!(self.out, "[to the person] not heard: {e}");
                None
            }
        }
    }
}

impl Opponent for RemotePerson {
    fn your_turn(&mut self, robot_played: Option<&str>) {
        let r = self.tell(serde_json::json!({ "say": "your-turn", "robot_played": robot_played }));
        if let Some(e) = r.as_ref().and_then(|v| v["error"].as_str()) {
            let _ = writeln!(self.out, "[the person] {e}");
        }
    }
    fn redo_your_move(&mut self, why: &str) {
        self.tell(serde_json::json!({ "say": "redo", "why": why }));
    }
    fn remind(&mut self, waited_s: f64) {
        self.tell(serde_json::json!({ "say": "remind", "waited_s": waited_s }));
    }
    fn restore_board(&mut self, board: &str, wrong: &[String]) {
        self.tell(serde_json::json!({ "say": "restore-board", "board": board, "wrong": wrong }));
    }
    fn promotion(&mut self, square: Square, _timeout_s: f64) -> Option<Role> {
        let r =
            self.tell(serde_json::json!({ "say": "promotion", "square": square.to_string() }))?;
        match r["role"].as_str()? {
            "q" => Some(Role::Queen),
            "r" => Some(Role::Rook),
            "b" => Some(Role::Bishop),
            "n" => Some(Role::Knight),
            _ => None,
        }
    }
    fn move_seen(&mut self, san: &str) {
        self.tell(serde_json::json!({ "say": "move-seen", "san": san }));
    }
}
