//! Robix script tokens: words (keywords, macro names), signed integers,
//! commas and command separators (`;`, `:` or a newline). `#` comments run
//! to the end of the line. Every token knows its line and column (1-based).

use super::RobixError;

/// Longest token the controller accepts (error 100 beyond).
pub const MAX_TOKEN_LEN: usize = 32;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Kind {
    /// A word, lower-cased (keywords and macro names are case-insensitive).
    Word(String),
    /// A signed decimal integer as written.
    Int(i64),
    Comma,
    /// End of a command: `;`, `:`, a newline or the end of the script.
    End,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Token {
    pub kind: Kind,
    pub line: usize,
    pub column: usize,
    /// The text as written.
    pub text: String,
}

/// Splits a script into tokens.
///
/// # Errors
/// A token longer than [`MAX_TOKEN_LEN`] (100), a malformed number (101), or
/// a character that cannot start a token (104).
pub fn tokenize(src: &str) -> Result<Vec<Token>, RobixError> {
    let mut out = Vec::new();
    for (li, line) in src.split('\n').enumerate() {
        let line_no = li + 1;
        let chars: Vec<char> = line.chars().collect();
        let mut i = 0;
        while i < chars.len() {
            let c = chars[i];
            let col = i + 1;
            if c == '#' {
                break;
            }
            if c.is_whitespace() {
                i += 1;
                continue;
            }
            if c == ',' {
                out.push(Token {
                    kind: Kind::Comma,
                    line: line_no,
                    column: col,
                    text: ",".into(),
                });
                i += 1;
                continue;
            }
            if c == ';' || c == ':' {
                out.push(Token {
                    kind: Kind::End,
                    line: line_no,
                    column: col,
                    text: c.to_string(),
                });
                i += 1;
                continue;
            }
            let start = i;
            while i < chars.len()
                && !chars[i].is_whitespace()
                && !matches!(chars[i], ',' | ';' | ':' | '#')
            {
                i += 1;
            }
            let text: String = chars[start..i].iter().collect();
            if text.chars().count() > MAX_TOKEN_LEN {
                return Err(RobixError::at(100, line_no, col, &text));
            }
            let first = text.chars().next().unwrap_or(' ');
            if first.is_ascii_digit() || first == '-' || first == '+' {
                let n: i64 = text
                    .parse()
                    .map_err(|_| RobixError::at(101, line_no, col, &text))?;
                out.push(Token {
                    kind: Kind::Int(n),
                    line: line_no,
                    column: col,
                    text,
                });
            } else if first.is_alphabetic() || first == '_' {
                if !text.chars().all(|c| c.is_alphanumeric() || c == '_') {
                    return Err(RobixError::at(104, line_no, col, &text));
                }
                out.push(Token {
                    kind: Kind::Word(text.to_lowercase()),
                    line: line_no,
                    column: col,
                    text,
                });
            } else {
                return Err(RobixError::at(104, line_no, col, &text));
            }
        }
        out.push(Token {
            kind: Kind::End,
            line: line_no,
            column: chars.len() + 1,
            text: String::new(),
        });
    }
    Ok(out)
}
