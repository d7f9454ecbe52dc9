//! A small PGN reader and writer: tag pairs and SAN movetext, enough for
//! game records and the regression games (comments, variations, NAGs and
//! move numbers are skipped; the result token ends a game).

use shakmaty::{san::San, CastlingMode, Chess, Move, Position};

/// One game of a PGN file.
#[derive(Debug, Clone, PartialEq)]
pub struct Game {
    /// Its place in the file, from 1 (skipped games count).
    pub number: usize,
    pub tags: Vec<(String, String)>,
    /// The moves, validated against the rules from the start (or `FEN` tag).
    pub moves: Vec<Move>,
    pub start: Chess,
    /// The result token of the movetext ("1-0", "0-1", "1/2-1/2", "*").
    pub result: String,
}

impl Game {
    /// The game numbered `n` (from 1) of a lenient read, or why there is none.
    ///
    /// # Errors
    /// The game was skipped (its error), or the text has fewer games.
    pub fn numbered(read: &Parsed, n: usize) -> Result<&Game, String> {
        if let Some(g) = read.games.iter().find(|g| g.number == n) {
            return Ok(g);
        }
        if let Some(e) = read.skipped.iter().find(|e| e.game == n) {
            return Err(format!("game {n} cannot be read: {e}"));
        }
        Err(format!(
            "no game {n}: the text has {} games",
            read.games.len() + read.skipped.len()
        ))
    }

    pub fn tag(&self, name: &str) -> Option<&str> {
        self.tags
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }

    /// The position after all moves.
    pub fn final_position(&self) -> Chess {
        let mut p = self.start.clone();
        for m in &self.moves {
            p.play_unchecked(*m);
        }
        p
    }
}

/// A PGN that could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("game {game}, line {line}: {message}")]
pub struct PgnError {
    pub game: usize,
    pub line: usize,
    pub message: String,
}

/// Parses every game of a PGN text; the first game that cannot be read is
/// the error.
///
/// # Errors
/// A malformed tag, an unreadable or illegal move, an unclosed comment or
/// variation (with the game number and line).
pub fn parse(text: &str) -> Result<Vec<Game>, PgnError> {
    let read = parse_lenient(text);
    match read.skipped.into_iter().next() {
        Some(e) => Err(e),
        None => Ok(read.games),
    }
}

/// What a lenient read found: the games it could read, and why it skipped
/// the others.
#[derive(Debug, Clone, Default)]
pub struct Parsed {
    pub games: Vec<Game>,
    pub skipped: Vec<PgnError>,
}

/// The most games one text may hold (a large database is a few thousand).
pub const MAX_GAMES: usize = 100_000;

/// Parses every game it can: a game with an error is skipped (and said
/// why), and reading goes on at the next game. A game ends at its result
/// token (a following game may have no tags) or at the next tag section;
/// an `[Event` line ends an unclosed comment or variation, which is that
/// game's error.
pub fn parse_lenient(text: &str) -> Parsed {
    let mut out = Parsed::default();
    let mut g = Chunk::default();
    let mut ordinal = 1usize;
    let flush = |g: &mut Chunk, out: &mut Parsed, ordinal: &mut usize| {
        let chunk = std::mem::take(g);
        if chunk.is_empty() {
            return;
        }
        let n = *ordinal;
        *ordinal += 1;
        if out.games.len() + out.skipped.len() >= MAX_GAMES {
            if out
                .skipped
                .last()
                .is_none_or(|e| !e.message.contains("more than"))
            {
                out.skipped.push(PgnError {
                    game: n,
                    line: chunk.first_line,
                    message: format!("more than {MAX_GAMES} games: the rest is not read"),
                });
            }
            return;
        }
        let r = match chunk.error {
            Some((line, message)) => Err(PgnError {
                game: n,
                line,
                message,
            }),
            None => build(n, chunk.tags, chunk.tokens),
        };
        match r {
            Ok(game) => out.games.push(game),
            Err(e) => out.skipped.push(e),
        }
    };
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        if line.starts_with("[Event ") && (g.comment_from.is_some() || !g.variations.is_empty()) {
            let (what, at) = match g.comment_from {
                Some(at) => ("comment {", at),
                None => ("variation (", g.variations[0]),
            };
            g.fail(
                line_no,
                format!("unclosed {what} from line {at}: the game is skipped"),
            );
            g.comment_from = None;
            g.variations.clear();
        }
        if g.comment_from.is_none() && line.starts_with('[') {
            if !g.tokens.is_empty() || g.ended {
                flush(&mut g, &mut out, &mut ordinal);
            }
            g.touch(line_no);
            let inner = line.trim_start_matches('[').trim_end_matches(']');
            match inner.split_once(' ') {
                Some((key, rest)) => {
                    let value = rest.trim().trim_matches('"').replace("\\\"", "\"");
                    g.tags.push((key.to_string(), value));
                }
                None => g.fail(line_no, format!("malformed tag {line:?}")),
            }
            continue;
        }
        if line.starts_with('%') {
            continue;
        }
        let mut word = String::new();
        for ch in line.chars() {
            if g.comment_from.is_some() {
                if ch == '}' {
                    g.comment_from = None;
                }
                continue;
            }
            match ch {
                '{' => {
                    g.word(&mut word, line_no, &mut out, &mut ordinal, &flush);
                    g.comment_from = Some(line_no);
                }
                ';' => break,
                '(' => {
                    g.word(&mut word, line_no, &mut out, &mut ordinal, &flush);
                    g.variations.push(line_no);
                }
                ')' => {
                    g.word(&mut word, line_no, &mut out, &mut ordinal, &flush);
                    g.variations.pop();
                }
                c if c.is_whitespace() => {
                    g.word(&mut word, line_no, &mut out, &mut ordinal, &flush)
                }
                c => word.push(c),
            }
        }
        g.word(&mut word, line_no, &mut out, &mut ordinal, &flush);
    }
    if let Some(at) = g.comment_from {
        g.fail(
            at,
            format!("unclosed comment {{ from line {at} at the end of the text"),
        );
    } else if let Some(at) = g.variations.first() {
        let at = *at;
        g.fail(
            at,
            format!("unclosed variation ( from line {at} at the end of the text"),
        );
    }
    flush(&mut g, &mut out, &mut ordinal);
    out
}

/// One game being read.
#[derive(Default)]
struct Chunk {
    tags: Vec<(String, String)>,
    tokens: Vec<(usize, String)>,
    first_line: usize,
    /// The result token was read: more movetext starts another game.
    ended: bool,
    comment_from: Option<usize>,
    /// Lines where the open variations started.
    variations: Vec<usize>,
    error: Option<(usize, String)>,
}

impl Chunk {
    fn is_empty(&self) -> bool {
        self.tags.is_empty() && self.tokens.is_empty() && self.error.is_none()
    }

    fn touch(&mut self, line: usize) {
        if self.first_line == 0 {
            self.first_line = line;
        }
    }

    fn fail(&mut self, line: usize, message: String) {
        self.touch(line);
        self.error.get_or_insert((line, message));
    }

    /// Ends the word being read: a token of the main line (variations are
    /// skipped); movetext after a result token starts the next game.
    fn word(
        &mut self,
        word: &mut String,
        line: usize,
        out: &mut Parsed,
        ordinal: &mut usize,
        flush: &dyn Fn(&mut Chunk, &mut Parsed, &mut usize),
    ) {
        if word.is_empty() {
            return;
        }
        let w = std::mem::take(word);
        if !self.variations.is_empty() {
            return;
        }
        if self.ended {
            flush(self, out, ordinal);
        }
        self.touch(line);
        if RESULTS.contains(&w.as_str()) {
            self.ended = true;
        }
        self.tokens.push((line, w));
    }
}

const RESULTS: [&str; 4] = ["1-0", "0-1", "1/2-1/2", "*"];

fn build(
    n: usize,
    tags: Vec<(String, String)>,
    tokens: Vec<(usize, String)>,
) -> Result<Game, PgnError> {
    let start: Chess = match tags.iter().find(|(k, _)| k == "FEN") {
        Some((_, fen)) => fen
            .parse::<shakmaty::fen::Fen>()
            .map_err(|e| PgnError {
                game: n,
                line: 0,
                message: format!("FEN tag: {e}"),
            })?
            .into_position(CastlingMode::Standard)
            .map_err(|e| PgnError {
                game: n,
                line: 0,
                message: format!("FEN tag: {e}"),
            })?,
        None => Chess::default(),
    };
    let mut pos = start.clone();
    let mut moves = Vec::new();
    let mut result = String::from("*");
    for (line, tok) in tokens {
        if RESULTS.contains(&tok.as_str()) {
            result = tok;
            break;
        }
        if tok.starts_with('$') {
            continue;
        }
        // Strip a move number ("12." / "12...") glued to the move.
        let t = tok
            .trim_start_matches(|c: char| c.is_ascii_digit())
            .trim_start_matches('.');
        if t.is_empty() {
            continue;
        }
        let t = t.trim_end_matches(['!', '?']);
        let san: San = t.parse().map_err(|_| PgnError {
            game: n,
            line,
            message: format!("{tok:?} is not a move"),
        })?;
        let m = san.to_move(&pos).map_err(|e| PgnError {
            game: n,
            line,
            message: format!("{tok:?} is not legal after {} moves: {e}", moves.len()),
        })?;
        pos.play_unchecked(m);
        moves.push(m);
    }
    Ok(Game {
        number: n,
        tags,
        moves,
        start,
        result,
    })
}

/// The `SetUp` and `FEN` tags of a game that does not start from the
/// standard position (none when it does).
pub fn start_tags(start: &Chess) -> Vec<(String, String)> {
    if *start == Chess::default() {
        return Vec::new();
    }
    vec![
        ("SetUp".to_string(), "1".to_string()),
        (
            "FEN".to_string(),
            shakmaty::fen::Fen::from_position(start, shakmaty::EnPassantMode::Legal).to_string(),
        ),
    ]
}

/// Writes a game as PGN text (SAN, 80-column movetext).
pub fn write(tags: &[(String, String)], start: &Chess, moves: &[Move], result: &str) -> String {
    let mut out = String::new();
    for (k, v) in tags {
        out.push_str(&format!("[{k} \"{}\"]\n", v.replace('"', "\\\"")));
    }
    out.push('\n');
    let mut pos = start.clone();
    let mut line = String::new();
    let emit = |w: String, out: &mut String, line: &mut String| {
        if !line.is_empty() && line.len() + 1 + w.len() > 79 {
            out.push_str(line);
            out.push('\n');
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(&w);
    };
    for (i, m) in moves.iter().enumerate() {
        let full = pos.fullmoves().get();
        if pos.turn() == shakmaty::Color::White {
            emit(format!("{full}."), &mut out, &mut line);
        } else if i == 0 {
            emit(format!("{full}..."), &mut out, &mut line);
        }
        let san = shakmaty::san::SanPlus::from_move_and_play_unchecked(&mut pos, *m);
        emit(san.to_string(), &mut out, &mut line);
    }
    emit(result.to_string(), &mut out, &mut line);
    out.push_str(&line);
    out.push('\n');
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_tags_moves_comments_and_variations() {
        let text = "[Event \"T\"]\n[Result \"1-0\"]\n\n1. e4 {best} e5 (1... c5 2. Nf3) 2. Qh5 Nc6 3. Bc4 Nf6?? 4. Qxf7# 1-0\n";
        let g = parse(text).unwrap();
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].moves.len(), 7);
        assert_eq!(g[0].tag("Event"), Some("T"));
        assert_eq!(g[0].result, "1-0");
        assert!(g[0].final_position().is_checkmate());
    }

    #[test]
    fn illegal_move_names_game_and_line() {
        let e = parse("[Event \"a\"]\n\n1. e4 e5\n2. Ke3 *\n").unwrap_err();
        assert_eq!((e.game, e.line), (1, 4));
    }

    #[test]
    fn a_second_game_without_tags_is_its_own_game() {
        let g = parse("[Event \"a\"]\n\n1. e4 e5 1-0\n\n1. d4 d5 *\n").unwrap();
        assert_eq!(g.len(), 2);
        assert_eq!(g[1].moves.len(), 2);
        assert_eq!(g[1].result, "*");
    }

    #[test]
    fn an_unclosed_comment_or_variation_skips_only_its_game() {
        let text = "[Event \"a\"]\n\n1. e4 {oops e5\n\n[Event \"b\"]\n\n1. d4 d5 *\n[Event \"c\"]\n\n1. c4 (1. e4 e5\n\n[Event \"d\"]\n\n1. Nf3 *\n";
        let read = parse_lenient(text);
        assert_eq!(read.games.len(), 2);
        assert_eq!(read.games[0].tag("Event"), Some("b"));
        assert_eq!(read.games[1].tag("Event"), Some("d"));
        assert_eq!(read.skipped.len(), 2, "{:?}", read.skipped);
        assert_eq!((read.skipped[0].game, read.skipped[0].line), (1, 5));
        assert!(read.skipped[0]
            .message
            .contains("unclosed comment { from line 3"));
        assert!(read.skipped[1]
            .message
            .contains("unclosed variation ( from line 10"));
        let e = parse(text).unwrap_err();
        assert_eq!(e.game, 1);
        let e = parse("1. e4 { never closed").unwrap_err();
        assert!(e.message.contains("unclosed comment"), "{e}");
    }

    #[test]
    fn a_fen_start_round_trips() {
        let fen = "4k3/P7/8/8/8/8/8/4K3 w - - 0 1";
        let text = format!("[SetUp \"1\"]\n[FEN \"{fen}\"]\n\n1. a8=Q+ *\n");
        let g = &parse(&text).unwrap()[0];
        let again = write(&start_tags(&g.start), &g.start, &g.moves, "*");
        let back = &parse(&again).unwrap()[0];
        assert_eq!(back.start, g.start);
        assert_eq!(back.moves, g.moves);
        assert!(start_tags(&Chess::default()).is_empty());
    }

    #[test]
    fn write_then_parse_round_trips() {
        let g = &parse("1. e4 e5 2. Nf3 Nc6 3. Bb5 a6 4. O-O *").unwrap()[0];
        let text = write(&[("Event".into(), "x".into())], &g.start, &g.moves, "*");
        let back = &parse(&text).unwrap()[0];
        assert_eq!(back.moves, g.moves);
    }
}

#[cfg(test)]
mod regression_file {
    #[test]
    fn the_regression_games_parse_with_their_results() {
        let games = super::parse(include_str!("../tests/data/regression.pgn")).unwrap();
        assert_eq!(games.len(), 11);
        for g in &games {
            assert_eq!(
                Some(g.result.as_str()),
                g.tag("Result"),
                "{:?}",
                g.tag("Site")
            );
        }
    }
}
