//! The embedded font, registered once per process under plotters' "sans-serif" family.

use plotters::style::FontStyle;

static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

pub fn ensure_registered() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for style in [
            FontStyle::Normal,
            FontStyle::Bold,
            FontStyle::Italic,
            FontStyle::Oblique,
        ] {
            // The bytes are a valid TrueType font; a failure would be a packaging bug.
            plotters::style::register_font("sans-serif", style, DEJAVU_SANS)
                .unwrap_or_else(|_| panic!("the embedded DejaVu Sans font is invalid"));
        }
    });
}
