//! Sequences (drives, recording sessions) of a recording: cut where the logged time goes back
//! or jumps forward ([`super::ReaderOptions::session_gap_s`]), checked to increase within each,
//! and listed with their first frame and line ([`super::SequenceInfo`]).

use std::path::Path;

use super::rows::RowErrors;
use super::{Sample, SequenceInfo, SequenceStart};
use crate::error::Result;

/// How a reader's samples get their sequence ids.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Sequences {
    /// As read (a `sequence_id` column, or one sequence for a video).
    AsRead,
    /// Cut into recording sessions where the logged time goes back or jumps forward by more
    /// than the gap (seconds); the samples all come in with sequence 0.
    Sessions(f64),
}

/// Checks that timestamps increase within each sequence (equal ones too with `allow_equal`),
/// cutting sessions first as `sequences` says (see [`ReaderOptions::session_gap_s`]); returns
/// the sequences. A sample whose time does not increase is an error (or skipped).
pub(crate) fn check_monotonic(
    samples: &mut Vec<Sample>,
    path: &Path,
    errors: &mut RowErrors,
    allow_equal: bool,
    sequences: Sequences,
) -> Result<Vec<SequenceInfo>> {
    let mut last: std::collections::HashMap<u32, (f64, u64)> = Default::default();
    let mut keep = Vec::with_capacity(samples.len());
    let mut starts: Vec<(u32, SequenceStart)> = Vec::new();
    let mut prev: Option<(f64, u64)> = None;
    for mut s in samples.drain(..) {
        if let Sequences::Sessions(gap_s) = sequences {
            let seq = starts.last().map_or(0, |&(id, _)| id);
            let start = match prev {
                None => Some(SequenceStart::First),
                Some((t, line)) if s.timestamp_s < t => Some(SequenceStart::TimeWentBack {
                    previous_s: t,
                    previous_line: line,
                }),
                Some((t, line)) if s.timestamp_s - t > gap_s => Some(SequenceStart::Gap {
                    previous_s: t,
                    previous_line: line,
                }),
                Some(_) => None,
            };
            s.sequence_id = match start {
                Some(start) => {
                    let id = if starts.is_empty() { 0 } else { seq + 1 };
                    starts.push((id, start));
                    id
                }
                None => seq,
            };
        }
        if let Some(&(t, line)) = last.get(&s.sequence_id) {
            if s.timestamp_s < t || (s.timestamp_s == t && !allow_equal) {
                errors.handle(
                    path,
                    s.line,
                    format!(
                        "timestamp_s {} is not after {} (line {line}): timestamps must increase",
                        s.timestamp_s, t
                    ),
                )?;
                continue;
            }
        }
        last.insert(s.sequence_id, (s.timestamp_s, s.line));
        prev = Some((s.timestamp_s, s.line));
        keep.push(s);
    }
    *samples = keep;
    Ok(sequence_infos(samples, &starts))
}

/// The sequences of `samples` in order of their first frame; `starts` says why each starts
/// (a sequence missing from it starts with the recording or by its `sequence_id`).
pub(crate) fn sequence_infos(
    samples: &[Sample],
    starts: &[(u32, SequenceStart)],
) -> Vec<SequenceInfo> {
    let mut out: Vec<SequenceInfo> = Vec::new();
    let mut at: std::collections::HashMap<u32, usize> = Default::default();
    for (i, s) in samples.iter().enumerate() {
        match at.get(&s.sequence_id) {
            Some(&k) => {
                let q = &mut out[k];
                q.samples += 1;
                q.span_s.0 = q.span_s.0.min(s.timestamp_s);
                q.span_s.1 = q.span_s.1.max(s.timestamp_s);
            }
            None => {
                let start = starts
                    .iter()
                    .find(|(id, _)| *id == s.sequence_id)
                    .map(|&(_, st)| st)
                    .unwrap_or(if out.is_empty() {
                        SequenceStart::First
                    } else {
                        SequenceStart::Column
                    });
                at.insert(s.sequence_id, out.len());
                out.push(SequenceInfo {
                    sequence_id: s.sequence_id,
                    first_sample: i,
                    line: s.line,
                    samples: 1,
                    span_s: (s.timestamp_s, s.timestamp_s),
                    start,
                });
            }
        }
    }
    out
}
