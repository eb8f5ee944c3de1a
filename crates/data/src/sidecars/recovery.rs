//! The recovery sidecar of a `.steer` file: one row per recovery view the simulator rendered
//! (an extra frame seen from a shifted and rotated pose), naming the recorded frame it was
//! rendered from.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{SidecarError, io_err};
use crate::atomic::{remove_if_exists, write_atomic};

/// Header of a `.steer` file's recovery sidecar ([`recovery_sidecar`]): the view's frame
/// index in the file, the index of the recorded frame it was rendered from, its shift (m,
/// left positive), rotation (degrees, left positive) and label.
pub const RECOVERY_CSV_HEADER: &str = "frame,origin,offset_m,yaw_deg,steering_deg";

/// Where the simulator lists the recovery views of `steer` (when the run has any):
/// `NAME.steer` → `NAME.recovery.csv` ([`RECOVERY_CSV_HEADER`]).
pub fn recovery_sidecar(steer: &Path) -> PathBuf {
    steer.with_extension("recovery.csv")
}

/// One recovery view: a row of the recovery sidecar.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryRow {
    /// The view's frame index in the `.steer` file.
    pub frame: usize,
    /// The index of the recorded frame it was rendered from.
    pub origin: usize,
    /// Its shift, m, left positive.
    pub offset_m: f64,
    /// Its rotation, rad, left positive (written in degrees).
    pub yaw_rad: f64,
    /// Its steering label, degrees.
    pub steering_deg: f32,
}

/// Writes the recovery sidecar `path` ([`RECOVERY_CSV_HEADER`], values to 4 decimals)
/// atomically.
pub fn write_recovery_csv(path: &Path, rows: &[RecoveryRow]) -> Result<(), SidecarError> {
    let mut csv = String::from(RECOVERY_CSV_HEADER);
    csv.push('\n');
    for r in rows {
        let (frame, origin, dd, label) = (r.frame, r.origin, r.offset_m, r.steering_deg);
        writeln!(
            csv,
            "{frame},{origin},{dd:.4},{:.4},{label:.4}",
            r.yaw_rad.to_degrees()
        )
        .expect("writing to a String");
    }
    Ok(write_atomic(path, csv.as_bytes())?)
}

/// Removes a stale recovery sidecar `path` (of a run without views), if there is one.
pub fn remove_recovery_csv(path: &Path) -> Result<(), SidecarError> {
    remove_if_exists(path).map_err(io_err(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_written_to_four_decimals_and_removed() {
        let dir = tempfile::tempdir().unwrap();
        let p = recovery_sidecar(&dir.path().join("d.steer"));
        assert!(p.ends_with("d.recovery.csv"));
        let row = RecoveryRow {
            frame: 3,
            origin: 2,
            offset_m: -0.25,
            yaw_rad: 1f64.to_radians(),
            steering_deg: 12.5,
        };
        write_recovery_csv(&p, &[row]).unwrap();
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "frame,origin,offset_m,yaw_deg,steering_deg\n3,2,-0.2500,1.0000,12.5000\n"
        );
        remove_recovery_csv(&p).unwrap();
        assert!(!p.exists());
        remove_recovery_csv(&p).unwrap();
    }
}
