//! The one error type of this crate.

use std::path::PathBuf;

/// Errors of lane detection, ROI validation and region shares.
#[derive(Debug, thiserror::Error)]
pub enum LanesError {
    /// The ROI polygon has fewer than three vertices.
    #[error("ROI polygon needs at least 3 vertices, got {count}")]
    RoiTooFewVertices {
        /// Vertices given.
        count: usize,
    },
    /// A ROI vertex is not a finite fraction in `[0, 1]`.
    #[error(
        "ROI vertex {index} = ({x}, {y}) lies outside the image: coordinates must be fractions in [0, 1]"
    )]
    RoiVertexOutside {
        /// Index of the vertex (0-based).
        index: usize,
        /// Its x (fraction of the width).
        x: f32,
        /// Its y (fraction of the height).
        y: f32,
    },
    /// Two vertices of the ROI polygon coincide.
    #[error("ROI vertices {first} and {second} coincide at ({x}, {y})")]
    RoiDuplicateVertex {
        /// Index of the first vertex.
        first: usize,
        /// Index of the second vertex.
        second: usize,
        /// Shared x (fraction).
        x: f32,
        /// Shared y (fraction).
        y: f32,
    },
    /// Two non-adjacent edges of the ROI polygon cross or touch.
    #[error(
        "ROI polygon is self-intersecting: edge {a} (vertex {a} → {a_next}) crosses edge {b} (vertex {b} → {b_next})"
    )]
    RoiSelfIntersecting {
        /// First edge (starts at this vertex).
        a: usize,
        /// End vertex of the first edge.
        a_next: usize,
        /// Second edge (starts at this vertex).
        b: usize,
        /// End vertex of the second edge.
        b_next: usize,
    },
    /// The ROI polygon has (nearly) zero area.
    #[error("ROI polygon has zero area (all {count} vertices on one line)")]
    RoiZeroArea {
        /// Vertices given.
        count: usize,
    },
    /// A ROI string (`x,y;x,y;...`) could not be parsed.
    #[error("bad ROI vertex {index} {text:?}: expected `x,y` with fractions in [0, 1]")]
    RoiParse {
        /// Index of the vertex (0-based).
        index: usize,
        /// The offending text.
        text: String,
    },
    /// Canny thresholds that cannot work.
    #[error("Canny thresholds must be finite with 0 < low <= high, got low {low}, high {high}")]
    Thresholds {
        /// Low hysteresis threshold.
        low: f32,
        /// High hysteresis threshold.
        high: f32,
    },
    /// A detector setting out of range.
    #[error("invalid lane-detector setting `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        reason: &'static str,
    },
    /// An image or buffer of the wrong size.
    #[error("{what}: expected {expected} values ({width}×{height}), got {got}")]
    BufferSize {
        /// What the buffer is.
        what: &'static str,
        /// Width of the grid.
        width: u32,
        /// Height of the grid.
        height: u32,
        /// Values expected.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// An image too small to process.
    #[error("image is {width}×{height}; at least 3×3 pixels are needed")]
    ImageTooSmall {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// A saliency value that is negative or not finite.
    #[error(
        "saliency value {index} (row {row}, column {col}) is {value}: values must be finite and >= 0"
    )]
    BadSaliency {
        /// Index into the map.
        index: usize,
        /// Its row.
        row: usize,
        /// Its column.
        col: usize,
        /// The value.
        value: f32,
    },
    /// The saliency map has no mass inside the regions (all zero, or the mask is empty), so
    /// shares are undefined.
    #[error(
        "saliency shares {which} are undefined: the map sums to {total} over {pixels} region pixels"
    )]
    NoSaliency {
        /// `"without ROI"` or `"with ROI"`.
        which: &'static str,
        /// Saliency summed over the region pixels.
        total: f64,
        /// Number of region pixels.
        pixels: usize,
    },
    /// Regions need both lane lines, and one is missing.
    #[error("regions need both lane lines; the {side} line is missing")]
    MissingLine {
        /// `"left"` or `"right"`.
        side: &'static str,
    },
    /// Writing or reading a file failed.
    #[error("{}: {source}", path.display())]
    Image {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: image::ImageError,
    },
}

/// Result with [`LanesError`].
pub type Result<T, E = LanesError> = std::result::Result<T, E>;
