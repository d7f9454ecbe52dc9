//! The person at a real board, spoken to through the page (`marineblue gui
//! --opponent gui`): what the loop tells them ("your move", "redo your
//! move", reminders) appears on the page as it is said, and the one
//! question — which piece a pawn becomes — gets four buttons. The answer
//! comes straight from the HTTP handler to the waiting loop (the worker
//! thread is busy in the ply), through a channel.

use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::Serialize;
use shakmaty::{Role, Square};

use super::workbench::Live;
use crate::game::seams::Opponent;

/// What the page shows the person.
#[derive(Debug, Clone, Default, Serialize)]
pub struct DeskView {
    /// The last things said, oldest first.
    pub said: Vec<String>,
    /// The question waiting for an answer (the promotion piece).
    pub question: Option<String>,
}

/// The most messages kept for the page.
const KEEP: usize = 20;

/// The person, through the page.
pub struct GuiPerson {
    live: Arc<Mutex<Live>>,
    answers: mpsc::Receiver<Role>,
}

impl GuiPerson {
    /// A person whose answers arrive through `live`'s answer channel.
    pub fn new(live: Arc<Mutex<Live>>) -> GuiPerson {
        let (tx, rx) = mpsc::channel();
        super::workbench::lock(&live).answer = Some(tx);
        GuiPerson { live, answers: rx }
    }

    fn say(&self, text: String) {
        let mut live = super::workbench::lock(&self.live);
        live.desk.said.push(text);
        let n = live.desk.said.len();
        if n > KEEP {
            live.desk.said.drain(..n - KEEP);
        }
    }
}

impl Opponent for GuiPerson {
    fn your_turn(&mut self, robot_played: Option<&str>) {
        self.say(match robot_played {
            Some(m) => format!("I played {m}. Your move."),
            None => "Your move.".into(),
        });
    }
    fn redo_your_move(&mut self, why: &str) {
        self.say(format!(
            "Redo your move: {why}. Put the pieces back as they were and move again."
        ));
    }
    fn restore_board(&mut self, board: &str, wrong: &[String]) {
        self.say(format!(
            "I could not put the board right: please set it up as {board} ({}), then take your hand off the board.",
            wrong.join("; ")
        ));
    }
    fn remind(&mut self, waited_s: f64) {
        self.say(format!(
            "Still waiting for your move ({waited_s:.0} s). Take your hand off the board when you are done."
        ));
    }
    fn promotion(&mut self, square: Square, timeout_s: f64) -> Option<Role> {
        // An answer left over from an earlier question does not count.
        while self.answers.try_recv().is_ok() {}
        let q = format!("Your pawn reached {square}: which piece? (a queen in {timeout_s:.0} s)");
        self.say(q.clone());
        super::workbench::lock(&self.live).desk.question = Some(q);
        let answer = self
            .answers
            .recv_timeout(Duration::from_secs_f64(timeout_s.max(0.0)))
            .ok();
        super::workbench::lock(&self.live).desk.question = None;
        answer
    }
    fn move_seen(&mut self, san: &str) {
        self.say(format!("I saw {san}."));
    }
}
