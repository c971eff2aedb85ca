//! Figures: line plots of time series with optional markers, written as PNG and SVG.
//! The font is embedded (DejaVu Sans, see `assets/DejaVuSans-LICENSE.txt`), so a fresh
//! machine needs no system fonts to render text into bitmaps.

mod figure;
mod font;

pub use figure::{render, Figure, Series, SeriesKind};

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw `{path}`: {reason}")]
pub struct PlotError {
    /// The file (or directory) that could not be written.
    pub path: String,
    /// What went wrong.
    pub reason: String,
}
