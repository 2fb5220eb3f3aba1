//! The embedded font. Figures must render the same on every machine, and a bare CI
//! machine has no fontconfig, so DejaVu Sans (see `report/assets/DejaVuSans-LICENSE.txt`)
//! is compiled in and registered with plotters' `ab_glyph` text renderer.

use std::sync::OnceLock;

use anyhow::{Result, bail};
use plotters::style::FontStyle;

/// The family name every text style of the report uses.
pub const FAMILY: &str = "sans-serif";

static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the font once per process.
pub fn ensure() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok()
    });
    if !ok {
        bail!("the embedded font DejaVuSans.ttf could not be loaded");
    }
    Ok(())
}
