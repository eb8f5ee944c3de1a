//! CSV files read whole, with the right line number of every record for LF and CRLF files.
//!
//! The `csv` crate's [`csv::Position::line`] of a record is that of the byte where its parser
//! resumed: after a CRLF line end that is the `\n` of the previous line, and before blank
//! lines (or comment lines) that is the first of them, so the line it gives is one (or more)
//! short for Windows files and after blank lines (`labels.csv:2` for a bad value on line 3).
//! [`CsvText::line`] counts the lines up to the record's first byte instead.

use std::path::Path;

use crate::error::{DataError, Result};

/// A CSV file's bytes and where its lines start.
pub(crate) struct CsvText {
    bytes: Vec<u8>,
    /// Offsets of every `\n`.
    newlines: Vec<usize>,
    /// The comment byte the reader skips lines with, if any.
    comment: Option<u8>,
}

impl CsvText {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
        Ok(Self::new(bytes))
    }

    /// The text `bytes`.
    pub fn new(bytes: Vec<u8>) -> Self {
        let newlines = bytes
            .iter()
            .enumerate()
            .filter_map(|(i, &b)| (b == b'\n').then_some(i))
            .collect();
        Self {
            bytes,
            newlines,
            comment: None,
        }
    }

    /// Says that the reader skips lines starting with `comment` (as
    /// [`csv::ReaderBuilder::comment`]), so [`CsvText::line`] skips them too.
    pub fn with_comment(mut self, comment: u8) -> Self {
        self.comment = Some(comment);
        self
    }

    /// A reader of the text configured by `builder`.
    pub fn reader(&self, builder: &csv::ReaderBuilder) -> csv::Reader<&[u8]> {
        builder.from_reader(&self.bytes[..])
    }

    /// The 1-based line of the record (or error) at `pos`: the line of its first byte after
    /// any line ends, blank lines and comment lines the parser skipped; 0 without a position.
    pub fn line(&self, pos: Option<&csv::Position>) -> u64 {
        let Some(pos) = pos else { return 0 };
        let b = &self.bytes;
        let mut at = (pos.byte() as usize).min(b.len());
        loop {
            while at < b.len() && matches!(b[at], b'\r' | b'\n') {
                at += 1;
            }
            if at < b.len() && Some(b[at]) == self.comment {
                at = b[at..]
                    .iter()
                    .position(|&c| c == b'\n')
                    .map_or(b.len(), |k| at + k);
                continue;
            }
            break;
        }
        self.newlines.partition_point(|&n| n < at) as u64 + 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (line, first field) of every record and error of `text`.
    fn lines(text: &str) -> Vec<(u64, String)> {
        let t = CsvText::new(text.as_bytes().to_vec());
        let mut b = csv::ReaderBuilder::new();
        b.has_headers(true);
        let mut r = t.reader(&b);
        r.records()
            .map(|rec| match rec {
                Ok(r) => (t.line(r.position()), r[0].to_string()),
                Err(e) => (t.line(e.position()), "error".to_string()),
            })
            .collect()
    }

    #[test]
    fn lf_crlf_and_blank_lines_give_the_same_lines() {
        let lf = "a,b\n1,2\n3,4\n\n5,6\n7\n";
        let want = vec![
            (2, "1".to_string()),
            (3, "3".to_string()),
            (5, "5".to_string()),
            (6, "error".to_string()),
        ];
        assert_eq!(lines(lf), want);
        assert_eq!(lines(&lf.replace('\n', "\r\n")), want);
        // No line end after the last record.
        assert_eq!(lines("a,b\r\n1,2\r\n3,4"), &want[..2]);
    }

    #[test]
    fn comment_lines_are_skipped() {
        let text = "a,b\r\n# c\r\n1,2\r\n\r\n# d\n3,4\n";
        let t = CsvText::new(text.as_bytes().to_vec()).with_comment(b'#');
        let mut b = csv::ReaderBuilder::new();
        b.comment(Some(b'#'));
        let mut r = t.reader(&b);
        let got: Vec<u64> = r.records().map(|r| t.line(r.unwrap().position())).collect();
        assert_eq!(got, vec![3, 6]);
    }
}
