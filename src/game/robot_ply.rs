//! The robot's ply: the engine's reply (restart, then the built-in engine,
//! when it fails), played by the arm through the safety guard, verified.

use std::time::Instant;

use shakmaty::{CastlingMode, Move, Position};

use super::verify::placed_square;
use super::{safety, Game, PlyRecord};
use crate::engine::{Engine, Limits};
use crate::vision::board::Occupancy;

impl Game {
    /// The robot's ply: choose, play with the arm, verify with the camera and
    /// correct. `None` on a fault that ends the game.
    pub(super) fn robot_ply(&mut self, ply: usize) -> Option<PlyRecord> {
        // The robot's search counts as engine time, failover included.
        let t_engine = Instant::now();
        let reply = match self.robot_engine.as_mut() {
            Some(e) => match e.best_move(&self.start, &self.moves, &Limits::default()) {
                Ok(r) => Some(r.mv),
                Err(first) => self.engine_failover(ply, first),
            },
            None => Some(self.script[self.moves.len()]),
        };
        if self.robot_engine.is_some() {
            self.lp.timing.engine_s += t_engine.elapsed().as_secs_f64();
        }
        let reply = reply?;
        // Where the pieces stand within their squares, seen in the last
        // frame (the board as the human left it): the grasps aim there.
        let seen = self.lp.locate_pieces(self.pos.board());
        self.arm.aim_at_seen(self.pos.board(), seen);
        let cal = self.arm.commands.calibration.clone();
        let square_mm = self.cfg.scene.board.square_mm;
        let (played, paused_s, pauses, false_pauses) = {
            let mut d = safety::GuardedDriver::new(&mut self.lp, &cal, square_mm);
            let r = self.arm.play(self.pos.board(), &reply, &mut d);
            (r, d.paused_s, d.pauses, d.false_pauses)
        };
        self.safety_pauses += pauses;
        self.false_safety_pauses += false_pauses;
        if paused_s > 0.0 {
            let twin = if false_pauses == 0 {
                ""
            } else if false_pauses == pauses {
                " (the twin saw nothing there: a false alarm)"
            } else {
                " (the twin saw nothing there at some of these pauses: false alarms)"
            };
            self.fault(
                ply,
                "safety",
                format!("something was over the board: the arm waited {paused_s:.1} s{twin}"),
                true,
            );
        }
        if let Err(e) = played {
            self.fault(ply, "robot", e.to_string(), false);
            return None;
        }
        self.lp.table.settle();
        let after = {
            let mut p = self.pos.clone();
            p.play_unchecked(reply);
            p
        };
        let expected = Occupancy::from_board(after.board());
        // What the move captured went to the graveyard slot last filled
        // with the other colour.
        let victim = reply
            .is_capture()
            .then(|| {
                let robot = self.pos.turn();
                self.arm
                    .graves
                    .pieces
                    .iter()
                    .rev()
                    .find(|(p, _)| p.color != robot)
                    .copied()
            })
            .flatten();
        let placed = super::verify::placed_square(&reply, self.pos.turn());
        let retries = self.verify(ply, &after, &expected, victim, placed);
        // Twin only, for the report: how far from its square's centre the piece stands.
        let placement = self.lp.table.extras().and_then(|x| {
            placed_square(&reply, self.pos.turn())
                .and_then(|sq| x.placement_error_mm(sq))
                .or_else(|| x.placement_error_mm(reply.to()))
        });
        if let Some(e) = placement {
            self.placement_errors.push(e);
        }
        let stand_in = self.arm.graves.last_stand_in;
        if let Some(role) = reply.promotion() {
            // Twin only: its truth learns what the promoted piece stands for.
            if let Some(x) = self.lp.table.extras_mut() {
                x.promoted_on(reply.to(), role);
            }
        }
        let san = shakmaty::san::San::from_move(&self.pos, reply).to_string();
        self.pos = after;
        self.moves.push(reply);
        Some(PlyRecord {
            ply,
            by: "robot".into(),
            uci: reply.to_uci(CastlingMode::Standard).to_string(),
            san,
            detected_uci: None,
            placement_error_mm: placement,
            retries,
            sim_seconds: 0.0,
            wall_ms: 0,
            stand_in: stand_in.map(|s| s.to_string()),
        })
    }

    /// An engine that crashed, hung or answered nonsense: restart it once,
    /// then fall back to the built-in engine. `None` when nothing answers.
    fn engine_failover(&mut self, ply: usize, first: crate::engine::EngineError) -> Option<Move> {
        let (start, moves) = (&self.start, &self.moves);
        let retry = self.cfg.robot_engine.open().and_then(|mut e| {
            e.new_game()?;
            let r = e.best_move(start, moves, &Limits::default())?;
            Ok((e, r.mv))
        });
        let (engine, m, how) = match retry {
            Ok((e, m)) => (e, m, "restarted it".to_string()),
            Err(second) => {
                let mut b: Box<dyn Engine> =
                    Box::new(crate::engine::builtin::Builtin::new(Limits::default()));
                match b.best_move(start, moves, &Limits::default()) {
                    Ok(r) => (
                        b,
                        r.mv,
                        format!(
                            "the restart failed too ({second}); fell back to the built-in engine"
                        ),
                    ),
                    Err(e) => {
                        self.fault(ply, "engine", format!("{first}; {second}; {e}"), false);
                        return None;
                    }
                }
            }
        };
        self.fault(ply, "engine", format!("{first}: {how}"), true);
        self.robot_engine = Some(engine);
        Some(m)
    }
}
