//! Tokens of a file as error messages quote them: one line, and short whatever the file holds.

/// The most characters of a file's token that an error message quotes.
pub const MAX_QUOTED_CHARS: usize = 80;

/// `token` as error messages quote it: control characters escaped (`\u{0}`) so that the message stays
/// on one line, and whole when that takes at most [`MAX_QUOTED_CHARS`] characters, otherwise cut to at
/// most [`MAX_QUOTED_CHARS`] characters followed by `...` and the token's length in bytes, so that a
/// corrupt file cannot put a megabyte token (or a few hundred escaped control bytes) into a message.
///
/// ```
/// assert_eq!(csgn_fs::excerpt("a\nb"), "a\\nb");
/// assert!(csgn_fs::excerpt(&"x".repeat(1000)).ends_with("... (1000 bytes)"));
/// ```
pub fn excerpt(token: &str) -> String {
    let mut out = String::new();
    let mut written = 0;
    for (at, c) in token.char_indices() {
        let shown: String = if c.is_control() { c.escape_default().collect() } else { c.to_string() };
        let width = shown.chars().count();
        if written + width > MAX_QUOTED_CHARS {
            debug_assert!(at < token.len());
            out.push_str(&format!("... ({} bytes)", token.len()));
            return out;
        }
        out.push_str(&shown);
        written += width;
    }
    out
}

/// `message` with each token it quotes in backticks or double quotes, and each word outside them,
/// cut by [`excerpt`]: parsers (serde, TOML, JSON) quote a file's unknown keys and wrong-typed
/// strings whole, and print a float such as `1e308` with all of its 309 digits.
///
/// ```
/// let message = format!("unknown field `{}`", "k".repeat(500));
/// assert!(csgn_fs::shorten_tokens(&message).len() < 120);
/// ```
pub fn shorten_tokens(message: &str) -> String {
    let words = |text: &str| text.split(' ').map(excerpt).collect::<Vec<_>>().join(" ");
    let mut out = String::new();
    let mut rest = message;
    while let Some(open) = rest.find(['`', '"']) {
        let quote = rest[open..].chars().next().expect("a quote was found");
        let Some(close) = rest[open + 1..].find(quote) else { break };
        out.push_str(&words(&rest[..open]));
        out.push(quote);
        out.push_str(&excerpt(&rest[open + 1..open + 1 + close]));
        out.push(quote);
        rest = &rest[open + 1 + close + 1..];
    }
    out.push_str(&words(rest));
    out
}

/// A parser's message about `text` on one line: `line L: message`, with `L` the line of the byte
/// offset `at` (when the parser gives one), the message's whitespace runs collapsed to one space and
/// its tokens cut by [`shorten_tokens`]. TOML's own error text spans several lines and quotes the
/// source line whole; its `message()` and `span()` are what this takes.
///
/// ```
/// let text = "a = 1\nb = [\n";
/// assert_eq!(csgn_fs::located_message(text, Some(10), "unclosed\narray"), "line 2: unclosed array");
/// ```
pub fn located_message(text: &str, at: Option<usize>, message: &str) -> String {
    let message = shorten_tokens(&message.split_whitespace().collect::<Vec<_>>().join(" "));
    match at {
        Some(at) => {
            let line = text.as_bytes()[..at.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1;
            format!("line {line}: {message}")
        }
        None => message,
    }
}

#[cfg(test)]
mod tests {
    use super::{MAX_QUOTED_CHARS, excerpt, shorten_tokens};

    #[test]
    fn excerpts_stay_within_the_quoted_length_after_escaping() {
        assert_eq!(excerpt("12x"), "12x");
        let plain = "a".repeat(MAX_QUOTED_CHARS);
        assert_eq!(excerpt(&plain), plain, "exactly the limit is quoted whole");
        let long = "b".repeat(1000);
        assert_eq!(excerpt(&long), format!("{}... (1000 bytes)", "b".repeat(MAX_QUOTED_CHARS)));
        // 400 NUL bytes escape to 6 characters each: at most 80 of them are quoted.
        let nuls = "\0".repeat(400);
        let quoted = excerpt(&nuls);
        let shown = quoted.split("...").next().unwrap();
        assert!(shown.chars().count() <= MAX_QUOTED_CHARS, "{quoted}");
        assert!(shown.starts_with("\\u{0}") && quoted.ends_with("... (400 bytes)"), "{quoted}");
        assert!(!quoted.contains('\0') && !quoted.contains('\n'));
        assert_eq!(excerpt("a\nb"), "a\\nb");
    }

    #[test]
    fn shortened_messages_keep_short_tokens_and_cut_long_ones() {
        assert_eq!(shorten_tokens("unknown field `a`, expected `b`"), "unknown field `a`, expected `b`");
        assert_eq!(shorten_tokens("an `unclosed quote"), "an `unclosed quote");
        let long = format!("invalid value \"{}\" and a word {}", "q".repeat(300), "9".repeat(309));
        let short = shorten_tokens(&long);
        assert!(short.contains("... (300 bytes)\"") && short.ends_with("... (309 bytes)"), "{short}");
    }
}
