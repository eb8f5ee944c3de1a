//! The conditions CSV: each frame's road and light conditions ([`Conditions`]), written by the
//! simulator as `conditions.csv` in a folder dataset and as the sidecar
//! [`conditions_sidecar`] of a `.steer` file.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::{SidecarError, io_err};
use crate::atomic::AtomicFile;
use crate::conditions::Conditions;

/// The per-frame conditions of a folder dataset: `conditions.csv` beside `labels.csv`, with the
/// header `frame,conditions,grain,cracks,patches,faded,shadows,glare,wet,dusk` — the frame's
/// name (as in `labels.csv`) or, in a `.steer` file's sidecar ([`conditions_sidecar`]), its
/// index; the label ([`Conditions::label`], `clean` when all are off) and the eight intensities.
pub const CONDITIONS_CSV: &str = "conditions.csv";

/// Where the simulator records each frame's conditions for `steer`: `NAME.steer` →
/// `NAME.conditions.csv` beside it (same columns as [`CONDITIONS_CSV`], `frame` = index).
pub fn conditions_sidecar(steer: &Path) -> PathBuf {
    steer.with_extension("conditions.csv")
}

/// Reads a conditions CSV ([`CONDITIONS_CSV`]): per row the frame key and its conditions.
pub fn read_conditions_csv(path: &Path) -> Result<Vec<(String, Conditions)>, SidecarError> {
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |line: usize, reason: String| SidecarError::Conditions {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = match lines.next() {
        Some((_, h)) => h.trim_end_matches('\r').split(',').collect(),
        None => return Err(bad(1, "empty file".into())),
    };
    let expect: Vec<&str> = ["frame", "conditions"]
        .into_iter()
        .chain(Conditions::KEYS)
        .collect();
    if header != expect {
        return Err(bad(1, format!("header must be {}", expect.join(","))));
    }
    let mut out = Vec::new();
    for (k, line) in lines {
        let line = line.trim_end_matches('\r');
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != expect.len() {
            return Err(bad(
                k + 1,
                format!("{} fields, expected {}", f.len(), expect.len()),
            ));
        }
        let mut c = Conditions::default();
        for (key, v) in Conditions::KEYS.iter().zip(&f[2..]) {
            let x: f64 = v
                .parse()
                .map_err(|_| bad(k + 1, format!("{key} = {v:?} is not a number")))?;
            *c.get_mut(key).expect("a key") = x;
        }
        c.validate().map_err(|e| bad(k + 1, e.to_string()))?;
        out.push((f[0].to_string(), c));
    }
    Ok(out)
}

/// Writer of a conditions CSV ([`CONDITIONS_CSV`]): the header on creation, a row per frame,
/// committed atomically at the end.
#[derive(Debug)]
pub struct ConditionsCsv {
    file: AtomicFile,
    path: PathBuf,
}

impl ConditionsCsv {
    /// Starts the file `path` (written beside it until [`ConditionsCsv::commit`]).
    pub fn create(path: &Path) -> Result<Self, SidecarError> {
        let mut file = AtomicFile::create(path)?;
        writeln!(file, "frame,conditions,{}", Conditions::KEYS.join(",")).map_err(io_err(path))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
        })
    }

    /// Appends the row of frame `frame` (its name or index) with conditions `c`.
    pub fn row(&mut self, frame: &str, c: &Conditions) -> Result<(), SidecarError> {
        let vals: Vec<String> = c.values().iter().map(|v| v.to_string()).collect();
        writeln!(self.file, "{frame},{},{}", c.label(), vals.join(",")).map_err(io_err(&self.path))
    }

    /// Renames the finished file into place.
    pub fn commit(self) -> Result<(), SidecarError> {
        Ok(self.file.commit()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_and_bad_rows_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(CONDITIONS_CSV);
        let wet = Conditions {
            wet: 0.5,
            ..Conditions::default()
        };
        let mut w = ConditionsCsv::create(&p).unwrap();
        w.row("0", &Conditions::default()).unwrap();
        w.row("1", &wet).unwrap();
        w.commit().unwrap();
        let text = fs::read_to_string(&p).unwrap();
        assert_eq!(
            text,
            "frame,conditions,grain,cracks,patches,faded,shadows,glare,wet,dusk\n\
             0,clean,0,0,0,0,0,0,0,0\n1,wet=0.5,0,0,0,0,0,0,0.5,0\n"
        );
        let rows = read_conditions_csv(&p).unwrap();
        assert_eq!(
            rows,
            vec![("0".into(), Conditions::default()), ("1".into(), wet)]
        );
        fs::write(&p, format!("{}1,x,0,0,0,0,0,0,2,0\n", &text)).unwrap();
        let e = read_conditions_csv(&p).unwrap_err().to_string();
        let want = format!(
            "invalid simulator setting `conditions.csv` = {}:4: ",
            p.display()
        );
        assert!(e.starts_with(&want) && e.contains("wet"), "{e}");
    }
}
