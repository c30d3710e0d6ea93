//! What the guided procedure shows: face-down drawings, the coverage map, progress.

use ecompass_core::fit::coverage::{cell_index, Coverage, BANDS, SECTORS};
use ecompass_core::fit::Position;

/// A small drawing of the device for a position: the box is the device seen from the side,
/// `>` its nose, `▄` the face that goes down.
pub fn drawing(position: Position) -> &'static str {
    match position {
        Position::ZDown => "      top up\n   ┌────────┐>\n   └▄▄▄▄▄▄▄▄┘  (flat on the table, nose forward)",
        Position::ZUp => "     top down\n   ┌▀▀▀▀▀▀▀▀┐>\n   └────────┘  (upside down, flat)",
        Position::YDown => "   right side on the table\n   ┌──┐\n   │  │ (device standing on its right edge)\n   └▄▄┘",
        Position::YUp => "   left side on the table\n   ┌──┐\n   │  │ (device standing on its left edge)\n   └▄▄┘",
        Position::XDown => "   nose down\n     ┌┐\n     ││ (standing on its nose)\n     └┘\n      v",
        Position::XUp => "   nose up\n      ^\n     ┌┐\n     ││ (standing on its tail)\n     └┘",
    }
}

/// Names of the latitude bands of the coverage map, for directions of the field in the
/// sensor (band 0 around +z).
const BAND_NAMES: [&str; BANDS] = ["+z  ", "    ", "    ", "    ", "    ", "-z  "];

/// The coverage map: 6 rows (bands, +z at the top) × 12 columns (30° sectors, +x first);
/// `█` visited, `·` missing.
pub fn coverage_map<T: ecompass_core::Real>(coverage: &Coverage<T>) -> String {
    let mut out = String::from("      +x    +y    -x    -y\n");
    for (band, name) in BAND_NAMES.iter().enumerate() {
        out.push_str("  ");
        out.push_str(name);
        for sector in 0..SECTORS {
            let covered = cell_index(band, sector).is_some_and(|c| coverage.is_covered(c));
            out.push_str(if covered { "█ " } else { "· " });
        }
        out.push('\n');
    }
    out
}

/// Plain words for where the missing directions are (for the magnetometer field direction in
/// sensor axes): the bands with the most missing cells.
pub fn missing_regions<T: ecompass_core::Real>(coverage: &Coverage<T>) -> String {
    let mut regions = Vec::new();
    for (band, name) in [
        "+z (top)",
        "upper",
        "upper equator",
        "lower equator",
        "lower",
        "-z (bottom)",
    ]
    .iter()
    .enumerate()
    {
        let missing = (0..SECTORS)
            .filter(|&s| cell_index(band, s).is_some_and(|c| !coverage.is_covered(c)))
            .count();
        if missing > 0 {
            regions.push(format!("{name}: {missing}/{SECTORS}"));
        }
    }
    if regions.is_empty() {
        "none".to_string()
    } else {
        regions.join(", ")
    }
}
