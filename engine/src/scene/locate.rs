//! Finds the line and column of a field inside RON text, so that errors found after parsing
//! (a start on an obstacle, an unknown policy) can point at the place in the scene file.

/// One step of a path into a RON value.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PathSegment {
    /// A named field of a struct.
    Field(String),
    /// The i-th element of a list or tuple.
    Index(usize),
}

/// A path such as `agents[3].start` in segments.
pub fn parse_path(path: &str) -> Vec<PathSegment> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let mut rest = part;
        if let Some(open) = rest.find('[') {
            let name = &rest[..open];
            if !name.is_empty() {
                out.push(PathSegment::Field(name.to_string()));
            }
            rest = &rest[open..];
            while let Some(stripped) = rest.strip_prefix('[') {
                let close = stripped.find(']').unwrap_or(stripped.len());
                if let Ok(i) = stripped[..close].parse() {
                    out.push(PathSegment::Index(i));
                }
                rest = stripped.get(close + 1..).unwrap_or("");
            }
        } else if !rest.is_empty() {
            out.push(PathSegment::Field(rest.to_string()));
        }
    }
    out
}

struct Scanner<'a> {
    src: &'a [u8],
    pos: usize,
}

impl<'a> Scanner<'a> {
    fn rest(&self) -> &'a [u8] {
        self.src.get(self.pos..).unwrap_or(&[])
    }

    fn skip_trivia(&mut self) {
        loop {
            // RON's whitespace includes the vertical tab (0x0B), which ASCII's does not.
            while self.pos < self.src.len()
                && (self.src[self.pos].is_ascii_whitespace() || self.src[self.pos] == 0x0b)
            {
                self.pos += 1;
            }
            if self.rest().starts_with(b"//") {
                while self.pos < self.src.len() && self.src[self.pos] != b'\n' {
                    self.pos += 1;
                }
            } else if self.rest().starts_with(b"/*") {
                let mut depth = 0;
                while self.pos < self.src.len() {
                    if self.rest().starts_with(b"/*") {
                        depth += 1;
                        self.pos += 2;
                    } else if self.rest().starts_with(b"*/") {
                        depth -= 1;
                        self.pos += 2;
                        if depth == 0 {
                            break;
                        }
                    } else {
                        self.pos += 1;
                    }
                }
            } else {
                return;
            }
        }
    }

    fn peek(&self) -> Option<u8> {
        self.src.get(self.pos).copied()
    }

    fn ident(&mut self) -> Option<&'a str> {
        let start = self.pos;
        while self.pos < self.src.len()
            && (self.src[self.pos].is_ascii_alphanumeric() || self.src[self.pos] == b'_')
        {
            self.pos += 1;
        }
        (self.pos > start).then(|| std::str::from_utf8(&self.src[start..self.pos]).unwrap_or(""))
    }

    /// Skips one complete value (string, number, identifier with optional group, or group).
    fn skip_value(&mut self) {
        self.skip_trivia();
        match self.peek() {
            Some(b'"') => self.skip_string(),
            Some(b'r') if matches!(self.src.get(self.pos + 1), Some(b'#') | Some(b'"')) => {
                self.skip_raw_string()
            }
            Some(b'\'') => {
                self.pos += 1;
                while let Some(c) = self.peek() {
                    self.pos += 1;
                    if c == b'\\' {
                        self.pos += 1;
                    } else if c == b'\'' {
                        break;
                    }
                }
            }
            Some(b'(' | b'[' | b'{') => self.skip_group(),
            Some(_) => {
                while let Some(c) = self.peek() {
                    if c.is_ascii_alphanumeric() || matches!(c, b'_' | b'.' | b'-' | b'+') {
                        self.pos += 1;
                    } else {
                        break;
                    }
                }
                self.skip_trivia();
                if matches!(self.peek(), Some(b'(' | b'[' | b'{')) {
                    self.skip_group();
                }
            }
            None => {}
        }
    }

    fn skip_string(&mut self) {
        self.pos += 1;
        while let Some(c) = self.peek() {
            self.pos += 1;
            if c == b'\\' {
                self.pos += 1;
            } else if c == b'"' {
                break;
            }
        }
    }

    fn skip_raw_string(&mut self) {
        self.pos += 1;
        let mut hashes = 0;
        while self.peek() == Some(b'#') {
            hashes += 1;
            self.pos += 1;
        }
        self.pos += 1;
        while self.pos < self.src.len() {
            if self.src[self.pos] == b'"'
                && self.src[self.pos + 1..]
                    .iter()
                    .take(hashes)
                    .filter(|c| **c == b'#')
                    .count()
                    == hashes
            {
                self.pos += 1 + hashes;
                return;
            }
            self.pos += 1;
        }
    }

    fn skip_group(&mut self) {
        let mut depth = 0usize;
        while let Some(c) = self.peek() {
            match c {
                b'"' => {
                    self.skip_string();
                    continue;
                }
                b'(' | b'[' | b'{' => depth += 1,
                b')' | b']' | b'}' => {
                    depth -= 1;
                    if depth == 0 {
                        self.pos += 1;
                        return;
                    }
                }
                b'/' if matches!(self.src.get(self.pos + 1), Some(b'/') | Some(b'*')) => {
                    self.skip_trivia();
                    continue;
                }
                _ => {}
            }
            self.pos += 1;
        }
    }

    /// Positions of the items inside the group that starts at the current value
    /// (after an optional identifier). Each item: (start of item, field name if `name:`).
    fn items(&mut self) -> Vec<(usize, Option<&'a str>)> {
        self.skip_trivia();
        if self
            .peek()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == b'_')
        {
            self.ident();
            self.skip_trivia();
        }
        if !matches!(self.peek(), Some(b'(' | b'[' | b'{')) {
            return Vec::new();
        }
        self.pos += 1;
        let mut items = Vec::new();
        loop {
            self.skip_trivia();
            match self.peek() {
                None | Some(b')' | b']' | b'}') => break,
                _ => {}
            }
            let start = self.pos;
            let mut name = None;
            let save = self.pos;
            if let Some(id) = self.ident() {
                self.skip_trivia();
                if self.peek() == Some(b':') && self.src.get(self.pos + 1) != Some(&b':') {
                    self.pos += 1;
                    name = Some(id);
                } else {
                    self.pos = save;
                }
            }
            items.push((start, name));
            self.skip_value();
            self.skip_trivia();
            if self.peek() == Some(b',') {
                self.pos += 1;
            }
            if self.pos <= start {
                // A byte this scanner does not know (RON accepted it): step over it rather
                // than loop on it for ever.
                items.pop();
                self.pos = start + 1;
            }
        }
        items
    }
}

/// 1-based (line, column) of the value at `path` in RON `text`, or of the deepest part of the
/// path that exists.
pub fn locate(text: &str, path: &[PathSegment]) -> (usize, usize) {
    let mut s = Scanner {
        src: text.as_bytes(),
        pos: 0,
    };
    s.skip_trivia();
    let mut found = s.pos;
    for seg in path {
        let here = s.pos;
        let items = s.items();
        let target = match seg {
            PathSegment::Field(f) => items
                .iter()
                .find(|(_, n)| *n == Some(f.as_str()))
                .map(|(p, _)| *p),
            PathSegment::Index(i) => {
                // A newtype variant such as `Explicit([...])` wraps the list in one more group.
                if items.len() == 1 && items[0].1.is_none() {
                    let mut inner = Scanner {
                        src: s.src,
                        pos: items[0].0,
                    };
                    inner.skip_trivia();
                    if matches!(inner.peek(), Some(b'[')) {
                        inner.items().get(*i).map(|(p, _)| *p)
                    } else {
                        items.get(*i).map(|(p, _)| *p)
                    }
                } else {
                    items.get(*i).map(|(p, _)| *p)
                }
            }
        };
        match target {
            Some(p) => {
                found = p;
                s.pos = p;
                if let PathSegment::Field(_) = seg {
                    // Move past `name:` to the value.
                    s.ident();
                    s.skip_trivia();
                    s.pos += 1;
                    s.skip_trivia();
                }
            }
            None => {
                let _ = here;
                break;
            }
        }
    }
    line_col(text, found)
}

/// 1-based (line, column) of byte offset `offset`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(before.chars().count(), |nl| {
        before[nl + 1..].chars().count()
    }) + 1;
    (line, col)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "Scene(\n  // comment (with parens)\n  map: Ascii([\"..\", \"..\"]),\n  agents: Explicit([\n    (start: (0, 0), goal: (1, 1)),\n    (start: (0, 1), goal: (1, 0)),\n  ]),\n  policy: Greedy(),\n)\n";

    #[test]
    fn finds_nested_fields() {
        assert_eq!(locate(TEXT, &parse_path("policy")), (8, 3));
        assert_eq!(locate(TEXT, &parse_path("agents[1].goal")), (6, 21));
        assert_eq!(locate(TEXT, &parse_path("agents[0]")), (5, 5));
    }

    #[test]
    fn bytes_the_scanner_does_not_know_end_neither_in_a_loop_nor_a_panic() {
        // Found by the fuzzer: a vertical tab (RON whitespace) after `Ascii([` looped for ever.
        let text = "Scene(\n  map: Ascii([\u{b}\"..\", \"..\"]),\n  policy: Greedy(),\n)\n";
        assert_eq!(locate(text, &parse_path("map[1]")), (2, 22));
        assert_eq!(locate(text, &parse_path("policy")), (3, 3));
        for junk in [
            "#", "\u{b}", "é", "\u{2028}", "\\", "\"", "r#", "'", "/*", "//", "@:",
        ] {
            let text = format!("Scene(\n  a: [{junk} 1, 2],\n  b: ({junk}),\n  c: {junk}\n");
            for path in ["a[1]", "b", "c", "a[9].x", "d"] {
                let (line, col) = locate(&text, &parse_path(path));
                assert!(line >= 1 && col >= 1, "{junk:?} {path}");
            }
        }
        assert_eq!(line_col("aé", 2), (1, 2), "an offset inside a character");
    }

    #[test]
    fn missing_part_falls_back_to_the_deepest_found() {
        assert_eq!(locate(TEXT, &parse_path("agents[7].goal")), (4, 3));
        assert_eq!(locate(TEXT, &parse_path("nothing")), (1, 1));
    }
}
