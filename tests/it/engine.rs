//! Engines: the built-in search, exact UCI and CECP exchanges against mocks,
//! and short games against the real Stockfish and GNU Chess.

use std::collections::VecDeque;
use std::time::Duration;

use marineblue::engine::builtin::Builtin;
use marineblue::engine::cecp::CecpEngine;
use marineblue::engine::uci::{Transport, UciEngine};
use marineblue::engine::{Engine, EngineError, EngineSpec, Limits, Score};

use crate::support::program;
use rand::{Rng, SeedableRng};
use shakmaty::{fen::Fen, CastlingMode, Chess, Position};

fn pos(fen: &str) -> Chess {
    fen.parse::<Fen>()
        .unwrap()
        .into_position(CastlingMode::Standard)
        .unwrap()
}

fn best(fen: &str, depth: u32) -> (String, Score) {
    let mut e = Builtin::new(Limits::default());
    let r = e
        .best_move(
            &pos(fen),
            &[],
            &Limits {
                depth: Some(depth),
                ..Limits::default()
            },
        )
        .unwrap();
    (
        r.mv.to_uci(CastlingMode::Standard).to_string(),
        r.info.score,
    )
}

#[test]
fn mates_in_one_and_two_are_found() {
    assert_eq!(best("6k1/5ppp/8/8/8/8/5PPP/3R2K1 w - - 0 1", 3).0, "d1d8");
    let (m, s) = best(
        "r1bqkb1r/pppp1ppp/2n2n2/4p2Q/2B1P3/8/PPPP1PPP/RNB1K1NR w KQkq - 4 4",
        3,
    );
    assert_eq!(m, "h5f7");
    assert_eq!(s, Score::Mate(1));
    // Mate in two: 1. Qd8+ Kxd8?? no — a classic: 1. Rh8+ Kxh8 2. Qh7#? Use a known one.
    let (m2, s2) = best(
        "2bqkbn1/2pppp2/np2N3/r3P1p1/p2N2B1/5Q2/PPPPKPP1/RNB2r2 w - - 0 1",
        5,
    );
    assert!(matches!(s2, Score::Mate(n) if n <= 2), "{m2} {s2:?}");
}

#[test]
fn stalemate_and_repetition_are_draws() {
    let mut e = Builtin::new(Limits::default());
    // Black to move, stalemated: no move, an error not a panic.
    assert!(matches!(
        e.best_move(
            &pos("7k/5Q2/6K1/8/8/8/8/8 b - - 0 1"),
            &[],
            &Limits::default()
        ),
        Err(EngineError::NoMove)
    ));
    // Black, a queen down, can repeat the position a third time: it takes the draw.
    let start = pos("rnb1kbnr/pppppppp/8/8/8/8/PPPPPPPP/RNBQKBNR w KQkq - 0 1");
    let line: Vec<_> = ["g1f3", "g8f6", "f3g1", "f6g8", "g1f3", "g8f6", "f3g1"]
        .iter()
        .scan(start.clone(), |p, u| {
            let m = shakmaty::uci::UciMove::from_ascii(u.as_bytes())
                .unwrap()
                .to_move(p)
                .unwrap();
            p.play_unchecked(m);
            Some(m)
        })
        .collect();
    let r = e
        .best_move(
            &start,
            &line,
            &Limits {
                depth: Some(4),
                ..Limits::default()
            },
        )
        .unwrap();
    assert_eq!(
        r.mv.to_uci(CastlingMode::Standard).to_string(),
        "f6g8",
        "the repeating move draws"
    );
    assert_eq!(r.info.score, Score::Cp(0));
}

#[test]
fn the_builtin_never_returns_an_illegal_move() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let mut e = Builtin::new(Limits::default());
    for _ in 0..60 {
        let mut p = Chess::default();
        for _ in 0..rng.random_range(0..80) {
            let ms = p.legal_moves();
            if ms.is_empty() {
                break;
            }
            p.play_unchecked(ms[rng.random_range(0..ms.len())]);
        }
        match e.best_move(
            &p,
            &[],
            &Limits {
                nodes: Some(3000),
                ..Limits::default()
            },
        ) {
            Ok(r) => assert!(p.is_legal(r.mv)),
            Err(EngineError::NoMove) => assert!(p.legal_moves().is_empty()),
            Err(other) => panic!("{other}"),
        }
    }
}

#[test]
fn fixed_depth_is_deterministic() {
    let a = best(
        "r1bqkbnr/pppp1ppp/2n5/4p3/4P3/5N2/PPPP1PPP/RNBQKB1R w KQkq - 2 3",
        5,
    );
    let b = best(
        "r1bqkbnr/pppp1ppp/2n5/4p3/4P3/5N2/PPPP1PPP/RNBQKB1R w KQkq - 2 3",
        5,
    );
    assert_eq!(a, b);
}

#[test]
fn engine_specs_parse_or_say_why_not() {
    assert_eq!(
        "builtin:depth=3".parse::<EngineSpec>().unwrap(),
        EngineSpec::Builtin(Limits {
            depth: Some(3),
            ..Limits::default()
        })
    );
    match "uci:/usr/games/stockfish:Skill Level=3:movetime=100"
        .parse::<EngineSpec>()
        .unwrap()
    {
        EngineSpec::Uci {
            options, limits, ..
        } => {
            assert_eq!(options, [("Skill Level".to_string(), "3".to_string())]);
            assert_eq!(limits.movetime_ms, Some(100));
        }
        other => panic!("{other:?}"),
    }
    for bad in [
        "",
        "stockfish",
        "uci:",
        "builtin:depth=x",
        "builtin:speed=3",
        "cecp:/x:Hash=3",
        "builtin:depth=100000",
        "builtin:depth=0",
        "builtin:movetime=99999999999",
        "uci:/x:Hash=16\ngo infinite",
        "uci:/x:Hash=16\rx",
        "uci:/x:Clear Hash value=1",
        "uci:/x: =1",
    ] {
        assert!(
            bad.parse::<EngineSpec>().is_err(),
            "{bad:?} should be refused"
        );
    }
}

/// A transport that expects exact lines and answers with scripted ones.
struct Mock {
    script: VecDeque<(&'static str, Vec<&'static str>)>,
    pending: VecDeque<String>,
}

impl Transport for Mock {
    fn send(&mut self, line: &str) -> Result<(), EngineError> {
        let (want, replies) = self
            .script
            .pop_front()
            .unwrap_or_else(|| panic!("unexpected line {line:?}"));
        assert_eq!(line, want, "the exact exchange");
        self.pending.extend(replies.into_iter().map(String::from));
        Ok(())
    }
    fn recv(&mut self, _t: Duration, waiting_for: &str) -> Result<String, EngineError> {
        self.pending.pop_front().ok_or(EngineError::Timeout {
            name: "mock".into(),
            waiting_for: waiting_for.into(),
            seconds: 0.0,
        })
    }
    fn name(&self) -> String {
        "mock".into()
    }
}

#[test]
fn uci_exchange_is_exact() {
    let mock = Mock {
        script: VecDeque::from(vec![
            (
                "uci",
                vec!["id name Mockfish", "option name Hash type spin", "uciok"],
            ),
            ("setoption name Hash value 16", vec![]),
            ("isready", vec!["readyok"]),
            ("ucinewgame", vec![]),
            ("isready", vec!["readyok"]),
            ("position startpos moves e2e4", vec![]),
            (
                "go movetime 50",
                vec![
                    "info depth 3 score cp 20 nodes 100 time 5",
                    "bestmove e7e5 ponder g1f3",
                ],
            ),
            ("position startpos moves e2e4 e7e5", vec![]),
            ("go depth 2", vec!["bestmove e1e8"]),
        ]),
        pending: VecDeque::new(),
    };
    let mut e =
        UciEngine::handshake(mock, &[("Hash".into(), "16".into())], Limits::default()).unwrap();
    assert_eq!(e.name(), "Mockfish");
    e.new_game().unwrap();
    let start = Chess::default();
    let e4 = shakmaty::uci::UciMove::from_ascii(b"e2e4")
        .unwrap()
        .to_move(&start)
        .unwrap();
    let r = e
        .best_move(
            &start,
            &[e4],
            &Limits {
                movetime_ms: Some(50),
                ..Limits::default()
            },
        )
        .unwrap();
    assert_eq!(r.mv.to_uci(CastlingMode::Standard).to_string(), "e7e5");
    assert_eq!((r.info.depth, r.info.score), (3, Score::Cp(20)));
    let mut p = start.clone();
    p.play_unchecked(e4);
    let e5 = r.mv;
    let err = e
        .best_move(
            &start,
            &[e4, e5],
            &Limits {
                depth: Some(2),
                ..Limits::default()
            },
        )
        .unwrap_err();
    assert!(matches!(err, EngineError::IllegalMove { .. }), "{err}");
}

#[test]
fn cecp_exchange_is_exact() {
    let mock = Mock {
        script: VecDeque::from(vec![
            ("xboard", vec![]),
            (
                "protover 2",
                vec![
                    "feature setboard=1 usermove=1 myname=\"Mock Chess\"",
                    "feature done=1",
                ],
            ),
            ("accepted setboard", vec![]),
            ("accepted usermove", vec![]),
            ("accepted myname", vec![]),
            ("new", vec![]),
            ("force", vec![]),
            ("usermove e2e4", vec![]),
            ("sd 3", vec![]),
            ("depth 3", vec![]),
            ("level 40 5 0", vec![]),
            ("time 3000", vec![]),
            ("otim 3000", vec![]),
            ("go", vec!["1. ... e7e5", "move e7e5"]),
            ("force", vec![]),
        ]),
        pending: VecDeque::new(),
    };
    let mut e = CecpEngine::handshake(mock, Limits::default()).unwrap();
    assert_eq!(e.name(), "Mock Chess");
    let start = Chess::default();
    let e4 = shakmaty::uci::UciMove::from_ascii(b"e2e4")
        .unwrap()
        .to_move(&start)
        .unwrap();
    let r = e
        .best_move(
            &start,
            &[e4],
            &Limits {
                depth: Some(3),
                ..Limits::default()
            },
        )
        .unwrap();
    assert_eq!(r.mv.to_uci(CastlingMode::Standard).to_string(), "e7e5");
}

fn short_game(mut a: Box<dyn Engine>, mut b: Box<dyn Engine>, plies: usize) {
    let start = Chess::default();
    let mut p = start.clone();
    let mut moves = Vec::new();
    a.new_game().unwrap();
    b.new_game().unwrap();
    for ply in 0..plies {
        if p.is_game_over() {
            break;
        }
        let side = if ply % 2 == 0 { &mut a } else { &mut b };
        let r = side
            .best_move(&start, &moves, &Limits::default())
            .unwrap_or_else(|e| panic!("ply {ply}: {e}"));
        assert!(p.is_legal(r.mv));
        p.play_unchecked(r.mv);
        moves.push(r.mv);
    }
    assert!(moves.len() >= 10);
}

#[test]
fn stockfish_over_uci_plays_the_builtin() {
    if !program("/usr/games/stockfish", "stockfish") {
        return;
    }
    let sf = "uci:/usr/games/stockfish:Skill Level=0:Threads=1:Hash=16:movetime=50"
        .parse::<EngineSpec>()
        .unwrap()
        .open()
        .unwrap();
    let me = "builtin:depth=3"
        .parse::<EngineSpec>()
        .unwrap()
        .open()
        .unwrap();
    short_game(sf, me, 24);
}

#[test]
fn gnuchess_over_cecp_plays_the_builtin() {
    if !program("/usr/games/gnuchess", "gnuchess") {
        return;
    }
    let me = "builtin:depth=3"
        .parse::<EngineSpec>()
        .unwrap()
        .open()
        .unwrap();
    let gnu = "cecp:/usr/games/gnuchess:movetime=100"
        .parse::<EngineSpec>()
        .unwrap()
        .open()
        .unwrap();
    short_game(me, gnu, 24);
}

/// A hostile engine: a shell script in the test's temporary folder.
fn script_engine(name: &str, body: &str) -> std::path::PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("hostile-engines");
    std::fs::create_dir_all(&dir).expect("a folder");
    let p = dir.join(name);
    std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).expect("script written");
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).expect("executable");
    p
}

/// Engines that print without newlines, flood `info` and never answer, or
/// hang: each is a clear error within seconds, with bounded memory.
#[test]
fn hostile_engines_fail_within_seconds() {
    let no_newlines = script_engine(
        "no-newlines",
        "while :; do printf xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx; done",
    );
    let t0 = std::time::Instant::now();
    let e = UciEngine::start(&no_newlines, &[], Limits::default())
        .err()
        .expect("refused");
    assert!(e.to_string().contains("longer than 64 KiB"), "{e}");
    assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());

    let flood = script_engine(
        "info-flood",
        r#"while read -r l; do case "$l" in
  uci) echo "id name Flood"; echo uciok;;
  isready) echo readyok;;
  go*) while :; do echo "info depth 1 score cp 0 nodes 1"; done;;
esac; done"#,
    );
    let mut e = UciEngine::start(&flood, &[], Limits::default()).expect("handshake");
    let t0 = std::time::Instant::now();
    let err = e
        .best_move(
            &Chess::default(),
            &[],
            &Limits {
                movetime_ms: Some(200),
                ..Limits::default()
            },
        )
        .expect_err("no bestmove ever");
    assert!(matches!(err, EngineError::Timeout { .. }), "{err}");
    let took = t0.elapsed();
    assert!(
        took >= Duration::from_millis(2200) && took < Duration::from_secs(6),
        "one deadline for the whole search, then stop and a short grace: {took:?}"
    );

    let mute = script_engine("mute", "while read -r l; do :; done");
    let t0 = std::time::Instant::now();
    let e = UciEngine::start(&mute, &[], Limits::default())
        .err()
        .expect("no uciok");
    assert!(matches!(e, EngineError::Timeout { .. }), "{e}");
    assert!(t0.elapsed() < Duration::from_secs(12), "{:?}", t0.elapsed());
}

/// The built-in engine at the largest depth still answers within the cap.
#[test]
fn the_builtin_search_is_bounded_in_time() {
    let mut e = Builtin::new(Limits::default());
    let t0 = std::time::Instant::now();
    let r = e
        .best_move(
            &Chess::default(),
            &[],
            &Limits {
                depth: Some(64),
                movetime_ms: Some(300),
                ..Limits::default()
            },
        )
        .expect("a move");
    assert!(Chess::default().is_legal(r.mv));
    assert!(t0.elapsed() < Duration::from_secs(3), "{:?}", t0.elapsed());
}
