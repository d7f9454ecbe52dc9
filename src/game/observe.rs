//! Observing the board: frames taken and read (timed), stable readings,
//! and the opponent's ply — "your turn", then watching until a stable legal
//! change shows their move ("redo your move", reminders and the promotion
//! question on the way).

use std::path::PathBuf;
use std::time::Instant;

use shakmaty::{CastlingMode, Move, Position, Role};

use super::{seams, Game, PlyRecord, WallBreakdown};
use crate::robot::telemetry::SetPoints;
use crate::vision::board::Occupancy;
use crate::vision::position::{self, Debounce, Inference};
use crate::vision::{Reading, Vision, VisionError};

/// An illegal reading must stand this long before the loop says "redo your
/// move" (castling's two touches, a piece put down and picked up again).
pub const ILLEGAL_PATIENCE_S: f64 = 3.0;
/// After this long with no change the opponent is reminded, seconds
/// (the default of `GameConfig::patience_s`, `--patience`).
pub const PATIENCE_S: f64 = 60.0;
/// How long the opponent has to say which piece a pawn becomes, seconds.
pub const PROMOTION_TIMEOUT_S: f64 = 30.0;

/// Frames between vision readings while waiting for the board to settle, seconds of sim time.
pub(super) const READ_INTERVAL_S: f64 = 0.2;
/// Longest the loop waits for a stable, unoccluded reading, seconds of sim time.
const READ_TIMEOUT_S: f64 = 20.0;

/// A frame the game took, as the game read it.
pub struct Seen<'a> {
    pub frame: &'a image::RgbImage,
    pub reading: Result<&'a Reading, &'a VisionError>,
    /// The classification map of the frame.
    pub classes: &'a crate::vision::classify::ClassMap,
    /// Controller telemetry at that moment: the set-point last sent to each
    /// of servos 1–5, units.
    pub commanded_units: [f64; 5],
}

/// Sees every frame a game takes (and reads).
pub type FrameObserver = Box<dyn FnMut(&Seen<'_>) + Send>;

/// What a frame is taken for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Look {
    /// A reading the game acts on: a full frame.
    Verify,
    /// Watching for a change: a frame the table may make more cheaply.
    Watch,
}

pub(crate) struct Loop {
    pub(super) timing: WallBreakdown,
    /// A small copy of the last verified frame of every ply.
    pub(super) thumbnails: Vec<image::RgbImage>,
    pub(super) table: Box<dyn seams::Table>,
    /// What the host has told the controller (the safety mask and the GUI use it).
    pub(super) set_points: SetPoints,
    pub(super) vision: Vision,
    /// The frame's corners in the last frame vision read whole (the safety
    /// look reads the squares there when a frame's own corners are covered).
    pub(super) last_corners: Option<crate::vision::board::ImageCorners>,
    pub(super) debounce: Debounce,
    pub(super) frame: image::RgbImage,
    pub(super) frames_saved: usize,
    pub(super) save_frames: bool,
    pub(super) out: PathBuf,
    /// Sees every frame taken (the GUI's live view).
    pub(super) observer: Option<FrameObserver>,
}

impl Loop {
    /// Takes a frame into `self.frame` and reads it (both timed); the
    /// observer sees the frame with that reading.
    pub(super) fn look(&mut self) -> Result<Result<Reading, VisionError>, String> {
        self.look_for(Look::Verify)
    }

    /// [`Loop::look`] for watching: the frame may be a cheaper one
    /// ([`seams::FrameSource::watch`]); nothing is verified by it alone.
    pub(super) fn watch(&mut self) -> Result<Result<Reading, VisionError>, String> {
        self.look_for(Look::Watch)
    }

    fn look_for(&mut self, look: Look) -> Result<Result<Reading, VisionError>, String> {
        let t = Instant::now();
        match look {
            Look::Verify => self.table.capture(&mut self.frame)?,
            Look::Watch => self.table.watch(&mut self.frame)?,
        }
        self.timing.render_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let reading = self.vision.analyse(&self.frame);
        self.timing.vision_s += t.elapsed().as_secs_f64();
        if let Ok(r) = &reading {
            self.last_corners = Some(r.corners);
        }
        if let Some(see) = self.observer.as_mut() {
            see(&Seen {
                frame: &self.frame,
                reading: reading.as_ref(),
                classes: self.vision.class_map(&self.frame),
                commanded_units: self.set_points.targets(),
            });
        }
        Ok(reading)
    }

    /// Stores the last frame under `OUT/frames/` when asked to (`--frames`).
    pub(super) fn save_frame(&mut self) {
        if self.save_frames {
            let p = self
                .out
                .join(format!("frames/{:05}.png", self.frames_saved));
            let _ = self.frame.save(p);
            self.frames_saved += 1;
        }
    }

    /// Where the pieces of `board` stand within their squares in the last
    /// frame taken (offsets from the squares' centres, board frame, mm);
    /// nothing where that frame shows no board or something over it.
    pub(super) fn locate_pieces(
        &mut self,
        board: &shakmaty::Board,
    ) -> Vec<(shakmaty::Square, [f64; 2])> {
        let t = Instant::now();
        let clear = matches!(self.vision.analyse(&self.frame), Ok(r) if !r.occluded);
        let spots = if clear {
            self.vision
                .locate_pieces(&self.frame, board)
                .unwrap_or_default()
        } else {
            Vec::new()
        };
        self.timing.vision_s += t.elapsed().as_secs_f64();
        spots.into_iter().map(|s| (s.square, s.offset_mm)).collect()
    }

    /// Takes a full frame and tells whether it reads `o`, unoccluded: a
    /// reading watched to stability is acted on only when a full frame
    /// shows it too (and the last frame, which pieces are located in, is
    /// that full frame).
    pub(super) fn confirms(&mut self, o: &Occupancy) -> Result<bool, String> {
        let reading = self.look()?;
        self.save_frame();
        Ok(matches!(reading, Ok(r) if !r.occluded && r.occupancy == *o))
    }

    /// Watches until `debounce` accepts an unoccluded reading that a full
    /// frame confirms.
    pub(super) fn stable_reading(&mut self) -> Result<Occupancy, String> {
        self.debounce.reset();
        let t0 = self.table.now_s();
        loop {
            let reading = self.watch()?;
            self.save_frame();
            let reading = match reading {
                Ok(r) if !r.occluded => Some(r.occupancy),
                _ => None,
            };
            if let Some(o) = self.debounce.feed(reading) {
                if self.confirms(&o)? {
                    return Ok(o);
                }
                self.debounce.reset();
            }
            if self.table.now_s() - t0 > READ_TIMEOUT_S {
                return Err("no stable reading of the board".into());
            }
            self.table.wait(READ_INTERVAL_S);
        }
    }
}

impl Game {
    /// The opponent's ply: "your turn", then watch the board until a
    /// stable legal change shows their move. An illegal change that stays
    /// [`ILLEGAL_PATIENCE_S`] gets "redo your move" (the state unchanged;
    /// the loop then accepts the position before or a legal successor);
    /// no change gets a reminder every `patience_s`; a promotion gets
    /// "which piece?". `None` on a fault that ends the game: no move within
    /// the opponent timeout, or no camera.
    pub(super) fn opponent_ply(&mut self, ply: usize) -> Option<PlyRecord> {
        let robot_played = self
            .records
            .last()
            .filter(|r| r.by == "robot")
            .map(|r| r.san.clone());
        if let Some(seen) = self.board_to_restore.take() {
            if !self.restore_board(ply, &seen) {
                return None;
            }
        }
        self.lp.table.your_turn(robot_played.as_deref());
        let t0 = self.lp.table.now_s();
        let mut reminded = t0;
        // The illegal reading being watched, and since when; the one told about.
        let mut illegal: Option<(Occupancy, f64)> = None;
        let mut told: Option<Occupancy> = None;
        let mut redo_fault: Option<usize> = None;
        self.lp.debounce.reset();
        let seen = loop {
            let reading = match self.lp.watch() {
                Ok(r) => r,
                Err(e) => {
                    self.fault(ply, "camera", e, false);
                    return None;
                }
            };
            self.lp.save_frame();
            let now = self.lp.table.now_s();
            let unoccluded = match reading {
                Ok(r) if !r.occluded => Some(r.occupancy),
                _ => None,
            };
            if let Some(o) = self.lp.debounce.feed(unoccluded) {
                match position::infer(&self.pos, &o, Role::Queen) {
                    Inference::Move(m) => match self.lp.confirms(&o) {
                        Ok(true) => break self.with_promotion_piece(m),
                        Ok(false) => self.lp.debounce.reset(),
                        Err(e) => {
                            self.fault(ply, "camera", e, false);
                            return None;
                        }
                    },
                    Inference::NoChange => illegal = None,
                    Inference::Illegal { .. } | Inference::Ambiguous(_) => match illegal {
                        Some((prev, since)) if prev == o => {
                            if now - since >= ILLEGAL_PATIENCE_S && told != Some(o) {
                                told = Some(o);
                                let why = format!(
                                    "the board shows {}, which no legal move from {} gives",
                                    o.field(),
                                    Occupancy::from_board(self.pos.board()).field()
                                );
                                self.lp.table.redo_your_move(&why);
                                self.fault(
                                    ply,
                                    "redo-your-move",
                                    format!("{why}: redo your move; the game state is unchanged"),
                                    false,
                                );
                                redo_fault = Some(self.faults.len() - 1);
                            }
                        }
                        _ => illegal = Some((o, now)),
                    },
                }
            }
            if now - t0 > self.cfg.opponent_timeout_s {
                self.fault(
                    ply,
                    "opponent",
                    format!(
                        "no move seen in {:.0} s: the game is adjourned",
                        self.cfg.opponent_timeout_s
                    ),
                    false,
                );
                return None;
            }
            if now - reminded >= self.cfg.patience_s {
                reminded = now;
                self.lp.table.remind(now - t0);
            }
            self.lp.table.wait(READ_INTERVAL_S);
        };
        if let Some(k) = redo_fault {
            self.faults[k].recovered = true;
        }
        // Twin only, for the report: what the person meant to play.
        let intended = self.lp.table.extras().and_then(|x| x.opponent_intended());
        if intended.is_some_and(|m| m != seen) {
            self.vision_mismatches += 1;
        }
        let san = shakmaty::san::San::from_move(&self.pos, seen).to_string();
        self.lp.table.move_seen(&san);
        self.arm.note_other_move(self.pos.board(), &seen);
        let stand_in = self.arm.graves.last_stand_in.map(|s| s.to_string());
        self.pos.play_unchecked(seen);
        self.moves.push(seen);
        Some(PlyRecord {
            ply,
            by: "human".into(),
            uci: intended
                .unwrap_or(seen)
                .to_uci(CastlingMode::Standard)
                .to_string(),
            san,
            detected_uci: Some(seen.to_uci(CastlingMode::Standard).to_string()),
            placement_error_mm: None,
            retries: 0,
            sim_seconds: 0.0,
            wall_ms: 0,
            stand_in,
        })
    }

    /// A promotion seen on the board: vision sees a pawn's colour, not the
    /// piece, so the opponent is asked (a queen when they do not answer).
    fn with_promotion_piece(&mut self, m: Move) -> Move {
        let Move::Normal {
            role,
            from,
            capture,
            to,
            promotion: Some(_),
        } = m
        else {
            return m;
        };
        let piece = self
            .lp
            .table
            .promotion(to, PROMOTION_TIMEOUT_S)
            .filter(|r| matches!(r, Role::Queen | Role::Rook | Role::Bishop | Role::Knight))
            .unwrap_or(Role::Queen);
        Move::Normal {
            role,
            from,
            capture,
            to,
            promotion: Some(piece),
        }
    }
}
