//! A small PGN reader and writer: tag pairs and SAN movetext, enough for
//! game records and the regression games (comments, variations, NAGs and
//! move numbers are skipped; the result token ends a game).

use shakmaty::{san::San, CastlingMode, Chess, Move, Position};

/// One game of a PGN file.
#[derive(Debug, Clone, PartialEq)]
pub struct Game {
    pub tags: Vec<(String, String)>,
    /// The moves, validated against the rules from the start (or `FEN` tag).
    pub moves: Vec<Move>,
    pub start: Chess,
    /// The result token of the movetext ("1-0", "0-1", "1/2-1/2", "*").
    pub result: String,
}

impl Game {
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

/// Parses every game of a PGN text.
///
/// # Errors
/// A malformed tag, an unreadable or illegal move (with the game number and line).
pub fn parse(text: &str) -> Result<Vec<Game>, PgnError> {
    let mut games = Vec::new();
    let mut tags: Vec<(String, String)> = Vec::new();
    let mut tokens: Vec<(usize, String)> = Vec::new();
    let mut in_comment = false;
    let flush = |tags: &mut Vec<(String, String)>,
                 tokens: &mut Vec<(usize, String)>,
                 games: &mut Vec<Game>|
     -> Result<(), PgnError> {
        if tags.is_empty() && tokens.is_empty() {
            return Ok(());
        }
        let n = games.len() + 1;
        let g = build(n, std::mem::take(tags), std::mem::take(tokens))?;
        games.push(g);
        Ok(())
    };
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        if !in_comment && line.starts_with('[') {
            if !tokens.is_empty() {
                flush(&mut tags, &mut tokens, &mut games)?;
            }
            let inner = line.trim_start_matches('[').trim_end_matches(']');
            let (key, rest) = inner.split_once(' ').ok_or_else(|| PgnError {
                game: games.len() + 1,
                line: line_no,
                message: format!("malformed tag {line:?}"),
            })?;
            let value = rest.trim().trim_matches('"').replace("\\\"", "\"");
            tags.push((key.to_string(), value));
            continue;
        }
        if line.starts_with('%') {
            continue;
        }
        let mut word = String::new();
        let mut depth = 0usize;
        for ch in line.chars() {
            if in_comment {
                if ch == '}' {
                    in_comment = false;
                }
                continue;
            }
            match ch {
                '{' => {
                    in_comment = true;
                    push_word(&mut word, &mut tokens, line_no, depth);
                }
                ';' => break,
                '(' => {
                    push_word(&mut word, &mut tokens, line_no, depth);
                    depth += 1;
                }
                ')' => {
                    push_word(&mut word, &mut tokens, line_no, depth);
                    depth = depth.saturating_sub(1);
                }
                c if c.is_whitespace() => push_word(&mut word, &mut tokens, line_no, depth),
                c => word.push(c),
            }
        }
        push_word(&mut word, &mut tokens, line_no, depth);
    }
    flush(&mut tags, &mut tokens, &mut games)?;
    Ok(games)
}

fn push_word(word: &mut String, tokens: &mut Vec<(usize, String)>, line: usize, depth: usize) {
    if !word.is_empty() {
        if depth == 0 {
            tokens.push((line, std::mem::take(word)));
        } else {
            word.clear();
        }
    }
}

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
        if ["1-0", "0-1", "1/2-1/2", "*"].contains(&tok.as_str()) {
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
        tags,
        moves,
        start,
        result,
    })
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
