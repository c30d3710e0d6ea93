//! `report`: one SVG picture of a calibration and the data it was made from.
//!
//! ```text
//! ecompass-cli report -c calibration.json --mag FILE [--accel FILE] -o report.svg
//! ```
//! The picture is a grid of panels (all in body axes, after the axis maps):
//!
//! | row | panels |
//! |---|---|
//! | 1 | raw magnetometer readings in the x-y, x-z and y-z planes with the outline of the fitted ellipsoid (the raw readings that calibrate to \|M\| = field); \|M\| over the recording, before (raw, relative to its mean) and after (relative to the field) |
//! | 2 | calibrated readings in the same planes with the circle of radius field; a histogram of \|M\|/field − 1 |
//! | 3 | the coverage map of the calibrated field directions (6 equal-area latitude bands × 12 sectors, see [`ecompass_core::fit::coverage`]); the accelerometer residual `A − g` per Table 1 position; the quality numbers from the file |
//!
//! The ellipsoid outline in a plane is the silhouette of `{R : |P·(R − P0)| = field}` seen
//! along the third axis: with `L` the two rows of `P⁻¹` of the plane, its points are
//! `R = P0 + field·P⁻¹·u` with `u = Lᵀ·(L·Lᵀ)^(−1/2)·(cos t, sin t)`, which is a unit vector,
//! so every outline point calibrates to exactly |M| = field ([`ellipse_outline`]).
//!
//! At most [`MAX_POINTS`] samples (an even stride through the recording) are drawn as points,
//! which keeps the SVG near half a megabyte; the statistics use every sample. The file is
//! written atomically (a temporary file, then a rename). Text is SVG text (`sans-serif`), so
//! no font is needed to write the picture; convert it with e.g.
//! `rsvg-convert report.svg -o report.png`.

use crate::atomic::write_atomic;
use crate::calfile::CalibrationFile;
use crate::cli_err;
use crate::error::CliResult;
use crate::samples::Recording;
use ecompass_core::fit::coverage::{Coverage, BANDS, CELLS, SECTORS};
use ecompass_core::fit::Position;
use ecompass_core::{AxisMap, MagCalibration, Vector3};
use nalgebra::{Matrix2, Matrix2x3, SymmetricEigen, Vector2};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Most samples drawn as points in each scatter panel (an even stride through the recording).
pub const MAX_POINTS: usize = 1000;
/// Width of the picture, pixels.
pub const WIDTH: u32 = 1600;
/// Height of the picture, pixels.
pub const HEIGHT: u32 = 1300;
/// Number of panels in the picture (see the [module documentation](self)).
pub const PANELS: usize = 11;
/// File name used when the output path is an existing folder.
pub const DEFAULT_NAME: &str = "report.svg";

/// Points on each ellipse outline and circle.
const OUTLINE_POINTS: usize = 180;
/// Bins of the |M| histogram.
const HISTOGRAM_BINS: usize = 41;

const FONT: &str = "sans-serif";
const RAW: RGBColor = RGBColor(31, 119, 180);
const CALIBRATED: RGBColor = RGBColor(44, 160, 44);
const FIT: RGBColor = RGBColor(214, 39, 40);
const AXIS_COLOURS: [RGBColor; 3] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
];
const GREY: RGBColor = RGBColor(110, 110, 110);
const MISSING: RGBColor = RGBColor(247, 196, 196);

/// A projection plane of the body axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Plane {
    /// x (forward) horizontal, y (right) vertical.
    Xy,
    /// x horizontal, z (down) vertical.
    Xz,
    /// y horizontal, z vertical.
    Yz,
}

impl Plane {
    /// The three planes, in drawing order.
    pub const ALL: [Plane; 3] = [Plane::Xy, Plane::Xz, Plane::Yz];

    /// The body axes (0 = x, 1 = y, 2 = z) shown horizontally and vertically.
    pub const fn axes(self) -> (usize, usize) {
        match self {
            Plane::Xy => (0, 1),
            Plane::Xz => (0, 2),
            Plane::Yz => (1, 2),
        }
    }

    /// The plane's name, e.g. `x-y`.
    pub const fn name(self) -> &'static str {
        match self {
            Plane::Xy => "x-y",
            Plane::Xz => "x-z",
            Plane::Yz => "y-z",
        }
    }

    /// The two components of `v` in this plane.
    pub fn project(self, v: &Vector3<f64>) -> (f64, f64) {
        let (i, j) = self.axes();
        (v[i], v[j])
    }
}

/// The accelerometer residual in one Table 1 position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionResidual {
    /// The position.
    pub position: Position,
    /// Rows labelled with it.
    pub samples: usize,
    /// Mean of `A − g` over those rows, per body axis, in mg.
    pub mean_mg: [f64; 3],
    /// Root mean square of `|A − g|` over those rows, in mg (bias and noise).
    pub rms_mg: f64,
}

/// What a report shows, in numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportSummary {
    /// The file written; `None` from [`render_svg`].
    pub path: Option<PathBuf>,
    /// Size of the SVG, bytes.
    pub bytes: usize,
    /// The panel titles, in drawing order ([`PANELS`] of them).
    pub panels: Vec<String>,
    /// Magnetometer rows in the recording.
    pub mag_samples: usize,
    /// Of those, drawn as points.
    pub plotted: usize,
    /// Radius of the circles: the file's field, or the mean calibrated |M| without one.
    pub field: f64,
    /// Whether [`field`](Self::field) came from the file.
    pub field_from_file: bool,
    /// RMS of raw |R| relative to its mean, 1 = 100 %.
    pub raw_spread: f64,
    /// RMS of calibrated |M| / field − 1.
    pub calibrated_rms: f64,
    /// Coverage cells (of [`CELLS`]) holding a calibrated field direction.
    pub coverage_cells: usize,
    /// Accelerometer residuals per labelled position; `None` without an accelerometer file.
    pub accel: Option<Vec<PositionResidual>>,
}

impl fmt::Display for ReportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(path) = &self.path {
            write!(
                f,
                "wrote {} ({} kB): ",
                path.display(),
                self.bytes.div_ceil(1000)
            )?;
        }
        write!(
            f,
            "{} magnetometer samples ({} drawn), |M| rms {:.2} % of {:.4} after calibration \
             ({:.1} % before), coverage {}/{CELLS} cells",
            self.mag_samples,
            self.plotted,
            self.calibrated_rms * 100.0,
            self.field,
            self.raw_spread * 100.0,
            self.coverage_cells,
        )?;
        if let Some(accel) = &self.accel {
            match accel_rms(accel) {
                Some(rms) => write!(
                    f,
                    ", accelerometer residual rms {rms:.1} mg over {} positions",
                    accel.len()
                )?,
                None => write!(f, ", no labelled accelerometer positions")?,
            }
        }
        Ok(())
    }
}

/// RMS of `|A − g|` over all labelled rows; `None` when there are none.
fn accel_rms(residuals: &[PositionResidual]) -> Option<f64> {
    let n: usize = residuals.iter().map(|r| r.samples).sum();
    (n > 0).then(|| {
        let sum: f64 = residuals
            .iter()
            .map(|r| r.rms_mg * r.rms_mg * r.samples as f64)
            .sum();
        (sum / n as f64).sqrt()
    })
}

/// Points on the outline of the fitted ellipsoid `{R : |P·(R − P0)| = field}` projected on
/// `plane`: `points` raw readings (body axes, evenly spaced in angle) whose projections trace
/// the ellipsoid's silhouette in that plane, each of which calibrates to |M| = `field`.
///
/// `None` when `P` is singular or `field` is not a positive number.
pub fn ellipse_outline(
    mag: &MagCalibration<f64>,
    field: f64,
    plane: Plane,
    points: usize,
) -> Option<Vec<Vector3<f64>>> {
    if !(field.is_finite() && field > 0.0) {
        return None;
    }
    let p_inv = mag.matrix().try_inverse()?;
    let (i, j) = plane.axes();
    let l = Matrix2x3::from_rows(&[p_inv.row(i).into_owned(), p_inv.row(j).into_owned()]);
    let gram: Matrix2<f64> = l * l.transpose();
    let eigen = SymmetricEigen::new(gram);
    if !eigen.eigenvalues.iter().all(|&v| v.is_finite() && v > 0.0) {
        return None;
    }
    let inv_sqrt = eigen.eigenvectors
        * Matrix2::from_diagonal(&eigen.eigenvalues.map(|v| 1.0 / v.sqrt()))
        * eigen.eigenvectors.transpose();
    let offset = mag.offset();
    Some(
        (0..points)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / points as f64;
                let u = l.transpose() * (inv_sqrt * Vector2::new(t.cos(), t.sin()));
                offset + p_inv * u * field
            })
            .collect(),
    )
}

/// The accelerometer residual `A − g` (mg) per Table 1 position, over the rows of `accel`
/// that carry a `position` label, with `A = P·R + P0` of the file and `map` applied to the
/// rows first. Positions without rows are left out.
pub fn accel_residuals(
    file: &CalibrationFile,
    accel: &Recording,
    map: AxisMap,
) -> Vec<PositionResidual> {
    Position::ALL
        .iter()
        .filter_map(|&position| {
            let gravity = position.gravity::<f64>();
            let residuals: Vec<Vector3<f64>> = accel
                .rows
                .iter()
                .filter(|row| row.position == Some(position.number()))
                .map(|row| {
                    (file.accel.apply(&map.apply(&Vector3::from(row.accel))) - gravity) * 1e3
                })
                .collect();
            let n = residuals.len();
            (n > 0).then(|| {
                let mean = residuals.iter().sum::<Vector3<f64>>() / n as f64;
                let rms =
                    (residuals.iter().map(|r| r.norm_squared()).sum::<f64>() / n as f64).sqrt();
                PositionResidual {
                    position,
                    samples: n,
                    mean_mg: [mean.x, mean.y, mean.z],
                    rms_mg: rms,
                }
            })
        })
        .collect()
}

/// Renders the report and writes it to `path` atomically (an existing folder gets
/// [`DEFAULT_NAME`] inside it). The path must end in `.svg`.
///
/// `axes` are the (accelerometer, magnetometer) chip-to-body maps applied to the rows, as for
/// `fit` and `heading`.
pub fn render_report(
    file: &CalibrationFile,
    mag: &Recording,
    accel: Option<&Recording>,
    axes: (AxisMap, AxisMap),
    path: &Path,
) -> CliResult<ReportSummary> {
    let path = if path.is_dir() {
        path.join(DEFAULT_NAME)
    } else {
        path.to_path_buf()
    };
    let is_svg = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    if !is_svg {
        return Err(cli_err!(Usage,
            "the report is an SVG picture, but {} does not end in .svg",
            path.display()
        )
        .hint("name the output e.g. report.svg; convert it with `rsvg-convert report.svg -o report.png`"));
    }
    let (svg, mut summary) = render_svg(file, mag, accel, axes)?;
    write_atomic(&path, svg.as_bytes(), false)?;
    summary.path = Some(path);
    Ok(summary)
}

/// Renders the report as SVG text, without writing anything.
pub fn render_svg(
    file: &CalibrationFile,
    mag: &Recording,
    accel: Option<&Recording>,
    axes: (AxisMap, AxisMap),
) -> CliResult<(String, ReportSummary)> {
    file.validate()
        .map_err(|m| cli_err!(Input, "the calibration cannot be drawn: {m}"))?;
    let data = Data::new(file, mag, accel, axes)?;
    let mut svg = String::new();
    let panels =
        draw(&mut svg, file, &data).map_err(|e| cli_err!(Output, "cannot draw the report: {e}"))?;
    let summary = ReportSummary {
        path: None,
        bytes: svg.len(),
        panels,
        mag_samples: data.raw.len(),
        plotted: data.shown.len(),
        field: data.field,
        field_from_file: data.field_from_file,
        raw_spread: rms(&data.raw_dev),
        calibrated_rms: rms(&data.cal_dev),
        coverage_cells: data.coverage.covered(),
        accel: data.residuals.clone(),
    };
    Ok((svg, summary))
}

fn rms(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
}

/// Everything the panels draw, computed once.
struct Data {
    /// Raw magnetometer readings in body axes, every row.
    raw: Vec<Vector3<f64>>,
    /// Calibrated, every row.
    cal: Vec<Vector3<f64>>,
    /// Indices of the rows drawn as points.
    shown: Vec<usize>,
    field: f64,
    field_from_file: bool,
    /// |R| / mean − 1, every row.
    raw_dev: Vec<f64>,
    /// |M| / field − 1, every row.
    cal_dev: Vec<f64>,
    coverage: Coverage<f64>,
    residuals: Option<Vec<PositionResidual>>,
    /// Unit of the raw magnetometer readings, for axis descriptions.
    raw_unit: String,
}

impl Data {
    fn new(
        file: &CalibrationFile,
        mag: &Recording,
        accel: Option<&Recording>,
        axes: (AxisMap, AxisMap),
    ) -> CliResult<Self> {
        if mag.rows.is_empty() {
            return Err(cli_err!(
                Input,
                "the magnetometer recording has no rows: nothing to draw"
            ));
        }
        let raw = mag
            .rows
            .iter()
            .map(|row| {
                row.mag
                    .map(|m| axes.1.apply(&Vector3::from(m)))
                    .ok_or_else(|| {
                        cli_err!(Input, "line {}: no magnetometer values (mx,my,mz)", row.line)
                            .hint("give the file recorded while rotating the device, with mx,my,mz columns")
                    })
            })
            .collect::<CliResult<Vec<_>>>()?;
        let cal: Vec<Vector3<f64>> = raw.iter().map(|r| file.mag.apply(r)).collect();
        for ((row, r), m) in mag.rows.iter().zip(&raw).zip(&cal) {
            check_drawable(row.line, "magnetometer reading", r, m)?;
        }
        if let Some(recording) = accel {
            for row in &recording.rows {
                let r = axes.0.apply(&Vector3::from(row.accel));
                check_drawable(row.line, "accelerometer reading", &r, &file.accel.apply(&r))?;
            }
        }
        let norms: Vec<f64> = cal.iter().map(|m| m.norm()).collect();
        let (field, field_from_file) = match file.field {
            Some(f) => (f, true),
            None => (norms.iter().sum::<f64>() / norms.len() as f64, false),
        };
        if !(field.is_finite() && field > 0.0) {
            return Err(cli_err!(
                Input,
                "the calibrated field is {field}: the calibration does not fit this recording"
            ));
        }
        let raw_norms: Vec<f64> = raw.iter().map(|r| r.norm()).collect();
        let raw_mean = raw_norms.iter().sum::<f64>() / raw_norms.len() as f64;
        let raw_dev = raw_norms
            .iter()
            .map(|n| {
                if raw_mean > 0.0 {
                    n / raw_mean - 1.0
                } else {
                    0.0
                }
            })
            .collect();
        let cal_dev = norms.iter().map(|n| n / field - 1.0).collect();
        let mut coverage = Coverage::new();
        for m in &cal {
            coverage.add(m);
        }
        let stride = raw.len().div_ceil(MAX_POINTS).max(1);
        let shown = (0..raw.len()).step_by(stride).collect();
        let residuals = match accel {
            None => None,
            Some(recording) if recording.rows.is_empty() => {
                return Err(cli_err!(Input, "the accelerometer recording has no rows"))
            }
            Some(recording) => Some(accel_residuals(file, recording, axes.0)),
        };
        Ok(Data {
            raw,
            cal,
            shown,
            field,
            field_from_file,
            raw_dev,
            cal_dev,
            coverage,
            residuals,
            raw_unit: raw_unit(mag),
        })
    }
}

/// Largest magnitude of a reading, raw or calibrated, the report draws: far beyond any sensor
/// in any unit (1e12 nT is a million tesla), and small enough that squares and sums of squares
/// stay finite. Beyond it the axes' ticks cannot be computed (plotters loops for ever).
pub const MAX_DRAWN_VALUE: f64 = 1e12;

/// Refuses a row whose raw reading `raw` or calibrated value `cal` is beyond
/// [`MAX_DRAWN_VALUE`], naming its line.
fn check_drawable(line: u64, what: &str, raw: &Vector3<f64>, cal: &Vector3<f64>) -> CliResult<()> {
    let too_big = |v: &Vector3<f64>| {
        v.iter()
            .any(|x| !x.is_finite() || x.abs() > MAX_DRAWN_VALUE)
    };
    if too_big(raw) || too_big(cal) {
        return Err(cli_err!(Input,
            "line {line}: the {what} ({}), calibrated ({}), is beyond ±{MAX_DRAWN_VALUE:e}: no sensor reads that",
            short_vector(raw),
            short_vector(cal)
        )
        .hint("check the file's units and columns, or remove the row"));
    }
    Ok(())
}

/// A vector for a message, large and small numbers in exponent form.
fn short_vector(v: &Vector3<f64>) -> String {
    let short = |x: f64| {
        if x == 0.0 || (1e-3..1e7).contains(&x.abs()) {
            num(x)
        } else {
            format!("{x:.3e}")
        }
    };
    format!("{}, {}, {}", short(v.x), short(v.y), short(v.z))
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type DrawResult<T> = Result<T, DrawingAreaErrorKind<std::io::Error>>;
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Chart frame sizes (pixels): margin on every side, label areas left and below.
const MARGIN: u32 = 8;
const Y_LABELS: u32 = 58;
const X_LABELS: u32 = 40;
const TITLE_HEIGHT: u32 = 44;
const KEY_HEIGHT: u32 = 26;
const ROW_HEIGHTS: [u32; 3] = [410, 410, 436];
const BOTTOM_WIDTHS: [u32; 2] = [640, 420];

fn caption_style() -> TextStyle<'static> {
    (FONT, 17).into_font().color(&BLACK)
}

fn label_style() -> TextStyle<'static> {
    (FONT, 13).into_font().color(&BLACK)
}

fn legend_style() -> TextStyle<'static> {
    (FONT, 13).into_font().color(&BLACK)
}

/// Draws the whole picture into `svg`; returns the panel titles.
fn draw(svg: &mut String, file: &CalibrationFile, data: &Data) -> DrawResult<Vec<String>> {
    let root = SVGBackend::with_string(svg, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(TITLE_HEIGHT);
    draw_title(&title, file, data)?;
    let (row1, rest) = body.split_vertically(ROW_HEIGHTS[0]);
    let (row2, row3) = rest.split_vertically(ROW_HEIGHTS[1]);
    let (row1_left, norm_area) = row1.split_horizontally(3 * WIDTH / 4);
    let (row1_key, row1_left) = row1_left.split_vertically(KEY_HEIGHT);
    let top = row1_left.split_evenly((1, 3));
    let (row2_left, histogram_area) = row2.split_horizontally(3 * WIDTH / 4);
    let (row2_key, row2_left) = row2_left.split_vertically(KEY_HEIGHT);
    let middle = row2_left.split_evenly((1, 3));
    let (coverage_area, rest) = row3.split_horizontally(BOTTOM_WIDTHS[0]);
    let (accel_area, text_area) = rest.split_horizontally(BOTTOM_WIDTHS[1]);
    let mut titles = Vec::with_capacity(PANELS);

    // Rows 1 and 2: the projections.
    let unit = unit_label(file);
    let outlines: Vec<Vec<(f64, f64)>> = Plane::ALL
        .iter()
        .map(|&plane| {
            ellipse_outline(&file.mag, data.field, plane, OUTLINE_POINTS)
                .unwrap_or_default()
                .iter()
                .map(|r| plane.project(r))
                .collect()
        })
        .collect();
    let raw_points: Vec<Vec<(f64, f64)>> = Plane::ALL
        .iter()
        .map(|&plane| {
            data.shown
                .iter()
                .map(|&k| plane.project(&data.raw[k]))
                .collect()
        })
        .collect();
    let cal_points: Vec<Vec<(f64, f64)>> = Plane::ALL
        .iter()
        .map(|&plane| {
            data.shown
                .iter()
                .map(|&k| plane.project(&data.cal[k]))
                .collect()
        })
        .collect();
    let dims = plot_dims(&titled_dims(&top[0])?);
    let raw_boxes: Vec<Bounds> = raw_points
        .iter()
        .zip(&outlines)
        .map(|(p, o)| Bounds::of(p.iter().chain(o)))
        .collect();
    let raw_ranges = equal_scale(&raw_boxes, dims, 1.08);
    let reach = cal_points
        .iter()
        .flatten()
        .map(|&(x, y)| x.abs().max(y.abs()))
        .fold(data.field, f64::max);
    let cal_box = Bounds {
        x: (-reach, reach),
        y: (-reach, reach),
    };
    let cal_ranges = equal_scale(&[cal_box; 3], dims, 1.1);
    let circle: Vec<(f64, f64)> = (0..=OUTLINE_POINTS)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / OUTLINE_POINTS as f64;
            (data.field * t.cos(), data.field * t.sin())
        })
        .collect();
    let centre = file.mag.offset();
    let field_text = format!("{}{}", num(data.field), unit_suffix(file));
    key_strip(
        &row1_key,
        &[
            (
                Key::Dot(RAW),
                "raw magnetometer readings (body axes)".into(),
            ),
            (
                Key::Line(FIT),
                format!("fitted ellipsoid outline: the raw readings with |M| = {field_text}"),
            ),
            (Key::Cross, "hard-iron offset P0".into()),
        ],
    )?;
    key_strip(
        &row2_key,
        &[
            (
                Key::Dot(CALIBRATED),
                "calibrated readings M = P·(R − P0)".into(),
            ),
            (Key::Line(FIT), format!("circle |M| = {field_text}")),
        ],
    )?;
    for (k, &plane) in Plane::ALL.iter().enumerate() {
        let (h, v) = plane.axes();
        let names = ["x", "y", "z"];
        let mut outline = outlines[k].clone();
        if let Some(&first) = outline.first() {
            outline.push(first);
        }
        let caption = format!("Raw, {} plane", plane.name());
        scatter(
            &top[k],
            &caption,
            Scatter {
                points: &raw_points[k],
                colour: RAW,
                curve: &outline,
                centre: Some(plane.project(&centre)),
                ranges: raw_ranges[k].clone(),
                descs: (
                    format!("{} ({})", names[h], data.raw_unit),
                    format!("{} ({})", names[v], data.raw_unit),
                ),
            },
        )?;
        titles.push(caption);
    }
    titles.push(draw_norm_series(&norm_area, data)?);
    for (k, &plane) in Plane::ALL.iter().enumerate() {
        let (h, v) = plane.axes();
        let names = ["x", "y", "z"];
        let caption = format!("Calibrated, {} plane", plane.name());
        scatter(
            &middle[k],
            &caption,
            Scatter {
                points: &cal_points[k],
                colour: CALIBRATED,
                curve: &circle,
                centre: None,
                ranges: cal_ranges[k].clone(),
                descs: (format!("{}{unit}", names[h]), format!("{}{unit}", names[v])),
            },
        )?;
        titles.push(caption);
    }
    titles.push(draw_histogram(&histogram_area, data)?);
    titles.push(draw_coverage(&coverage_area, data)?);
    titles.push(draw_accel(&accel_area, data)?);
    titles.push(draw_text_block(&text_area, file, data)?);
    root.present()?;
    Ok(titles)
}

/// ` µT` and the like after a calibrated value; empty for raw units.
fn unit_suffix(file: &CalibrationFile) -> String {
    match file.field_unit.as_deref() {
        Some("uT") => " µT".into(),
        Some("raw") | None => String::new(),
        Some(unit) => format!(" {unit}"),
    }
}

/// A legend symbol.
#[derive(Debug, Clone, Copy)]
enum Key {
    Dot(RGBColor),
    Line(RGBColor),
    Cross,
    Swatch(RGBColor),
}

/// A one-line legend across `area`: symbol, text, symbol, text, ...
fn key_strip(area: &Area<'_>, items: &[(Key, String)]) -> DrawResult<()> {
    let style = legend_style().pos(Pos::new(HPos::Left, VPos::Center));
    let (_, h) = area.dim_in_pixel();
    let y = h as i32 / 2;
    let mut x = 24;
    for (key, text) in items {
        match *key {
            Key::Dot(c) => area.draw(&Circle::new((x + 8, y), 3, c.filled()))?,
            Key::Line(c) => area.draw(&PathElement::new(
                vec![(x, y), (x + 16, y)],
                c.stroke_width(2),
            ))?,
            Key::Cross => area.draw(&Cross::new((x + 8, y), 4, BLACK.stroke_width(2)))?,
            Key::Swatch(c) => area.draw(&Rectangle::new(
                [(x + 2, y - 6), (x + 14, y + 6)],
                c.filled(),
            ))?,
        }
        area.draw_text(text, &style, (x + 22, y))?;
        x += 22 + text_width(text) + 26;
    }
    Ok(())
}

/// Width of legend text in pixels: about 6 pixels a character at the legend size (SVG text
/// is measured by the viewer, so this is an estimate; plotters' own counts bytes).
fn text_width(text: &str) -> i32 {
    (text.chars().count() as f64 * 6.1).round() as i32
}

/// The unit of the raw magnetometer columns for axis descriptions.
fn raw_unit(mag: &Recording) -> String {
    match mag.scales.mag_to_ut {
        None => "raw".into(),
        Some(1.0) => "raw, µT".into(),
        Some(s) => format!("raw, {} µT per unit", num(s)),
    }
}

/// ` (µT)` and the like for axis descriptions of calibrated values.
fn unit_label(file: &CalibrationFile) -> String {
    match file.field_unit.as_deref() {
        Some("uT") => " (µT)".into(),
        Some("raw") | None => " (calibrated)".into(),
        Some(unit) => format!(" ({unit})"),
    }
}

fn draw_title(area: &Area<'_>, file: &CalibrationFile, data: &Data) -> DrawResult<()> {
    let style = (FONT, 24).into_font().style(FontStyle::Bold).color(&BLACK);
    area.draw_text("ecompass calibration report", &style, (16, 10))?;
    let mut facts = Vec::new();
    if let Some(sensor) = &file.sensor {
        facts.push(sensor.clone());
    }
    if let Some(created) = &file.created {
        facts.push(format!("calibrated {created}"));
    }
    facts.push(format!("{} magnetometer samples", data.raw.len()));
    if let Some(axes) = &file.axes {
        facts.push(format!("axes accel {} mag {}", axes.accel, axes.mag));
    }
    let style = (FONT, 15)
        .into_font()
        .color(&GREY)
        .pos(Pos::new(HPos::Right, VPos::Top));
    area.draw_text(&facts.join("  ·  "), &style, (WIDTH as i32 - 16, 16))?;
    Ok(())
}

/// The size of `area` below a caption, as [`DrawingArea::titled`] leaves it (every caption has
/// the same height).
fn titled_dims(area: &Area<'_>) -> DrawResult<(u32, u32)> {
    let (w, h) = area.dim_in_pixel();
    let (_, text_h) = area.estimate_text_size("Caption", &caption_style())?;
    let padding = (text_h / 2).min(5);
    Ok((w, h.saturating_sub(2 * padding + text_h)))
}

/// The plotting area of a chart built with the frame constants on an area of `dims`.
fn plot_dims(&(w, h): &(u32, u32)) -> (u32, u32) {
    (
        w.saturating_sub(2 * MARGIN + Y_LABELS).max(1),
        h.saturating_sub(2 * MARGIN + X_LABELS).max(1),
    )
}

#[derive(Debug, Clone, Copy)]
struct Bounds {
    x: (f64, f64),
    y: (f64, f64),
}

impl Bounds {
    fn of<'a>(points: impl Iterator<Item = &'a (f64, f64)>) -> Self {
        let mut b = Bounds {
            x: (f64::INFINITY, f64::NEG_INFINITY),
            y: (f64::INFINITY, f64::NEG_INFINITY),
        };
        for &(x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
            b.x = (b.x.0.min(x), b.x.1.max(x));
            b.y = (b.y.0.min(y), b.y.1.max(y));
        }
        if !b.x.0.is_finite() {
            b = Bounds {
                x: (-1.0, 1.0),
                y: (-1.0, 1.0),
            };
        }
        b
    }
}

/// Ranges for each box with one common scale (units per pixel) in x and y and across boxes,
/// so that circles are round and the panels comparable.
fn equal_scale(boxes: &[Bounds], (w, h): (u32, u32), pad: f64) -> Vec<(Range<f64>, Range<f64>)> {
    let (w, h) = (f64::from(w), f64::from(h));
    let scale = boxes
        .iter()
        .map(|b| ((b.x.1 - b.x.0) / w).max((b.y.1 - b.y.0) / h))
        .fold(0.0, f64::max)
        * pad;
    let scale = if scale > 0.0 && scale.is_finite() {
        scale
    } else {
        1.0
    };
    boxes
        .iter()
        .map(|b| {
            let (cx, cy) = ((b.x.0 + b.x.1) / 2.0, (b.y.0 + b.y.1) / 2.0);
            let (hw, hh) = (scale * w / 2.0, scale * h / 2.0);
            (cx - hw..cx + hw, cy - hh..cy + hh)
        })
        .collect()
}

struct Scatter<'p> {
    points: &'p [(f64, f64)],
    colour: RGBColor,
    curve: &'p [(f64, f64)],
    centre: Option<(f64, f64)>,
    ranges: (Range<f64>, Range<f64>),
    descs: (String, String),
}

fn chart_on<'a, 'b>(
    area: &'a Area<'b>,
    ranges: (Range<f64>, Range<f64>),
) -> DrawResult<Chart<'a, 'b>> {
    ChartBuilder::on(area)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(ranges.0, ranges.1)
}

fn mesh(chart: &mut Chart<'_, '_>, x_desc: &str, y_desc: &str) -> DrawResult<()> {
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(BLACK.mix(0.08))
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&|v| num(*v))
        .y_label_formatter(&|v| num(*v))
        .label_style(label_style())
        .axis_desc_style(label_style())
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()
}

fn legend_box<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    position: SeriesLabelPosition,
) -> DrawResult<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font(legend_style())
        .margin(6)
        .draw()
}

fn scatter(area: &Area<'_>, caption: &str, s: Scatter<'_>) -> DrawResult<()> {
    let area = area.titled(caption, caption_style())?;
    let mut chart = chart_on(&area, s.ranges)?;
    mesh(&mut chart, &s.descs.0, &s.descs.1)?;
    let style = s.colour.mix(0.4).filled();
    chart.draw_series(s.points.iter().map(|&p| Circle::new(p, 1.6, style)))?;
    chart.draw_series(std::iter::once(PathElement::new(
        s.curve.to_vec(),
        FIT.stroke_width(2),
    )))?;
    if let Some(centre) = s.centre {
        chart.draw_series(std::iter::once(Cross::new(
            centre,
            6,
            BLACK.stroke_width(2),
        )))?;
    }
    Ok(())
}

/// |M| relative deviation over the sample index, before and after.
fn draw_norm_series(area: &Area<'_>, data: &Data) -> DrawResult<String> {
    let caption = "|M| over the recording".to_string();
    let area = area.titled(&caption, caption_style())?;
    let raw: Vec<(f64, f64)> = data
        .shown
        .iter()
        .map(|&k| (k as f64, data.raw_dev[k] * 100.0))
        .collect();
    let cal: Vec<(f64, f64)> = data
        .shown
        .iter()
        .map(|&k| (k as f64, data.cal_dev[k] * 100.0))
        .collect();
    let b = Bounds::of(raw.iter().chain(&cal));
    let span = (b.y.1 - b.y.0).max(1.0);
    let ranges = (
        0.0..(data.raw.len().max(2) - 1) as f64,
        b.y.0 - 0.08 * span..b.y.1 + 0.35 * span,
    );
    let mut chart = chart_on(&area, ranges)?;
    mesh(&mut chart, "sample", "deviation (%)")?;
    chart
        .draw_series(LineSeries::new(raw, RAW.stroke_width(1)))?
        .label("raw |R| / mean − 1")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RAW.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(cal, CALIBRATED.stroke_width(2)))?
        .label("calibrated |M| / field − 1")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], CALIBRATED.stroke_width(2)));
    legend_box(&mut chart, SeriesLabelPosition::UpperRight)?;
    Ok(caption)
}

/// Histogram of |M| / field − 1 after calibration, every sample.
fn draw_histogram(area: &Area<'_>, data: &Data) -> DrawResult<String> {
    let caption = "|M| after calibration".to_string();
    let area = area.titled(&caption, caption_style())?;
    let mut magnitudes: Vec<f64> = data.cal_dev.iter().map(|d| d.abs() * 100.0).collect();
    magnitudes.sort_by(f64::total_cmp);
    let p995 = magnitudes
        .get(((magnitudes.len() as f64 * 0.995) as usize).min(magnitudes.len() - 1))
        .copied()
        .unwrap_or(1.0);
    let limit = (p995 * 1.15).max(0.05);
    let width = 2.0 * limit / HISTOGRAM_BINS as f64;
    let mut counts = [0usize; HISTOGRAM_BINS];
    for d in &data.cal_dev {
        let bin = ((d * 100.0 + limit) / width).floor();
        let bin = if bin.is_finite() {
            bin.clamp(0.0, (HISTOGRAM_BINS - 1) as f64)
        } else {
            0.0
        };
        counts[bin as usize] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64;
    let mut chart = chart_on(&area, (-limit..limit, 0.0..top * 1.3))?;
    mesh(&mut chart, "|M| / field − 1 (%)", "samples")?;
    let rms_percent = rms(&data.cal_dev) * 100.0;
    let max_percent = magnitudes.last().copied().unwrap_or(0.0);
    chart
        .draw_series(counts.iter().enumerate().map(|(k, &n)| {
            let x0 = -limit + k as f64 * width;
            Rectangle::new(
                [(x0, 0.0), (x0 + width, n as f64)],
                CALIBRATED.mix(0.75).filled(),
            )
        }))?
        .label(format!("rms {rms_percent:.2} %, max {max_percent:.2} %"))
        .legend(|(x, y)| Rectangle::new([(x + 2, y - 5), (x + 14, y + 5)], CALIBRATED.filled()));
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (0.0, top * 1.3)],
            FIT.stroke_width(2),
        )))?
        .label("|M| = field")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], FIT.stroke_width(2)));
    legend_box(&mut chart, SeriesLabelPosition::UpperRight)?;
    Ok(caption)
}

/// The coverage map in an equal-area (Lambert cylindrical) projection: longitude of the
/// direction across, its z component up, so every cell is the same rectangle.
fn draw_coverage(area: &Area<'_>, data: &Data) -> DrawResult<String> {
    let covered = data.coverage.covered();
    let caption = format!(
        "Coverage of calibrated field directions: {covered}/{CELLS} cells ({:.0} %)",
        covered as f64 * 100.0 / CELLS as f64
    );
    let area = area.titled(&caption, caption_style())?;
    let (key, area) = area.split_vertically(KEY_HEIGHT);
    let sector = 360.0 / SECTORS as f64;
    let mut chart = ChartBuilder::on(&area)
        .margin(MARGIN)
        .margin_right(16)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(-sector / 2.0..360.0 - sector / 2.0, -1.0..1.0)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(0)
        .y_labels(5)
        .y_label_formatter(&|v| format!("{v:+.1}"))
        .label_style(label_style())
        .axis_desc_style(label_style())
        .x_desc("longitude atan2(y, x) of the direction")
        .y_desc("z component (+z = down)")
        .draw()?;
    let most = (0..CELLS)
        .map(|c| data.coverage.count(c))
        .max()
        .unwrap_or(1)
        .max(2);
    let shade = move |count: u16| -> RGBColor {
        let t = (f64::from(count).ln() / f64::from(most).ln()).clamp(0.0, 1.0);
        let mix = |light: u8, dark: u8| {
            (f64::from(light) + (f64::from(dark) - f64::from(light)) * t) as u8
        };
        RGBColor(mix(199, 0), mix(233, 109), mix(192, 44))
    };
    let typical = shade(most / 4 + 1);
    let band_height = 2.0 / BANDS as f64;
    let cells: Vec<Rectangle<(f64, f64)>> = (0..CELLS)
        .map(|cell| {
            let (band, s) = (cell / SECTORS, cell % SECTORS);
            let x0 = s as f64 * sector - sector / 2.0;
            let y1 = 1.0 - band as f64 * band_height;
            let colour = if data.coverage.is_covered(cell) {
                shade(data.coverage.count(cell))
            } else {
                MISSING
            };
            Rectangle::new([(x0, y1 - band_height), (x0 + sector, y1)], colour.filled())
        })
        .collect();
    chart.draw_series(cells)?;
    let grid = (0..=SECTORS)
        .map(|s| {
            let x = s as f64 * sector - sector / 2.0;
            PathElement::new(vec![(x, -1.0), (x, 1.0)], WHITE.stroke_width(2))
        })
        .chain((0..=BANDS).map(|b| {
            let y = 1.0 - b as f64 * band_height;
            PathElement::new(
                vec![(-sector / 2.0, y), (360.0 - sector / 2.0, y)],
                WHITE.stroke_width(2),
            )
        }));
    chart.draw_series(grid)?;
    chart.draw_series(data.shown.iter().filter_map(|&k| {
        let m = data.cal[k];
        let norm = m.norm();
        (norm > 0.0).then(|| {
            let longitude = m.y.atan2(m.x).to_degrees();
            let longitude = (longitude + sector / 2.0).rem_euclid(360.0) - sector / 2.0;
            Circle::new((longitude, m.z / norm), 1, BLACK.mix(0.55).filled())
        })
    }))?;
    let tick = label_style().pos(Pos::new(HPos::Center, VPos::Top));
    for (longitude, name) in [(0.0, "+x"), (90.0, "+y"), (180.0, "−x"), (270.0, "−y")] {
        let (px, py) = chart.backend_coord(&(longitude, -1.0));
        let base = area.get_base_pixel();
        area.draw_text(
            &format!("{longitude:.0}° ({name})"),
            &tick,
            (px - base.0, py - base.1 + 6),
        )?;
    }
    key_strip(
        &key,
        &[
            (
                Key::Swatch(typical),
                "covered (darker: more samples)".into(),
            ),
            (Key::Swatch(MISSING), "missing".into()),
            (Key::Dot(BLACK), "calibrated field directions".into()),
        ],
    )?;
    Ok(caption)
}

/// Short name of a position: the body axis that points down, e.g. `+z`.
fn position_axis(position: Position) -> &'static str {
    match position {
        Position::ZDown => "+z",
        Position::ZUp => "−z",
        Position::YDown => "+y",
        Position::YUp => "−y",
        Position::XDown => "+x",
        Position::XUp => "−x",
    }
}

/// Bars of the mean accelerometer residual per axis and of its rms, per position.
fn draw_accel(area: &Area<'_>, data: &Data) -> DrawResult<String> {
    let caption = "Accelerometer residual A − g per position".to_string();
    let inner = area.titled(&caption, caption_style())?;
    let note = |text: &str| -> DrawResult<()> {
        let (w, h) = inner.dim_in_pixel();
        let style = (FONT, 15)
            .into_font()
            .color(&GREY)
            .pos(Pos::new(HPos::Center, VPos::Center));
        inner.draw_text(text, &style, (w as i32 / 2, h as i32 / 2))
    };
    let residuals = match &data.residuals {
        None => {
            note("no accelerometer file given (--accel)")?;
            return Ok(caption);
        }
        Some(r) if r.is_empty() => {
            note("the accelerometer file has no position labels (1-6)")?;
            return Ok(caption);
        }
        Some(r) => r,
    };
    let values = || {
        residuals
            .iter()
            .flat_map(|r| r.mean_mg.iter().copied().chain([r.rms_mg]))
    };
    let high = values().fold(1.0, f64::max);
    let low = values().fold(0.0, f64::min).min(-0.15 * high);
    let span = high - low;
    let mut chart = chart_on(&inner, (0.5..6.5, low - 0.1 * span..high + 0.45 * span))?;
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(BLACK.mix(0.08))
        .x_labels(0)
        .y_labels(7)
        .y_label_formatter(&|v| num(*v))
        .label_style(label_style())
        .axis_desc_style(label_style())
        .x_desc("Table 1 position (axis down)")
        .y_desc("mg")
        .draw()?;
    let width = 0.2;
    for (axis, colour) in AXIS_COLOURS.iter().enumerate() {
        let name = ["x", "y", "z"][axis];
        let colour = *colour;
        chart
            .draw_series(residuals.iter().map(|r| {
                let x0 = f64::from(r.position.number()) - 2.0 * width + axis as f64 * width;
                Rectangle::new([(x0, 0.0), (x0 + width, r.mean_mg[axis])], colour.filled())
            }))?
            .label(format!("mean {name}"))
            .legend(move |(x, y)| {
                Rectangle::new([(x + 2, y - 5), (x + 14, y + 5)], colour.filled())
            });
    }
    chart
        .draw_series(residuals.iter().map(|r| {
            let x0 = f64::from(r.position.number()) + width;
            Rectangle::new([(x0, 0.0), (x0 + width, r.rms_mg)], GREY.mix(0.6).filled())
        }))?
        .label("rms |A − g|")
        .legend(|(x, y)| Rectangle::new([(x + 2, y - 5), (x + 14, y + 5)], GREY.mix(0.6).filled()));
    chart.draw_series(std::iter::once(PathElement::new(
        vec![(0.5, 0.0), (6.5, 0.0)],
        BLACK.stroke_width(1),
    )))?;
    let tick = label_style().pos(Pos::new(HPos::Center, VPos::Top));
    let base = inner.get_base_pixel();
    let bottom = chart.y_range().start;
    for position in Position::ALL {
        let (px, py) = chart.backend_coord(&(f64::from(position.number()), bottom));
        inner.draw_text(
            &format!("{} {}", position.number(), position_axis(position)),
            &tick,
            (px - base.0, py - base.1 + 6),
        )?;
    }
    legend_box(&mut chart, SeriesLabelPosition::UpperRight)?;
    Ok(caption)
}

/// The quality numbers: the file's reference and quality report, and what the data show.
fn draw_text_block(area: &Area<'_>, file: &CalibrationFile, data: &Data) -> DrawResult<String> {
    let caption = "Quality".to_string();
    let inner = area.titled(&caption, caption_style())?;
    let unit = match file.field_unit.as_deref() {
        Some("uT") => " µT".to_string(),
        Some(u) => format!(" {u}"),
        None => String::new(),
    };
    let mut lines: Vec<(String, bool)> = Vec::new();
    let mut line = |text: String, heading: bool| lines.push((text, heading));
    line("From the data".into(), true);
    line(
        format!(
            "field {}{unit}{}",
            num(data.field),
            if data.field_from_file {
                ""
            } else {
                " (mean |M|; none in the file)"
            }
        ),
        false,
    );
    if let Some(dip) = file.dip_deg {
        line(format!("dip {dip:.2}°"), false);
    }
    line(
        format!(
            "|M| rms {:.3} % of field after, {:.2} % before",
            rms(&data.cal_dev) * 100.0,
            rms(&data.raw_dev) * 100.0
        ),
        false,
    );
    line(
        format!(
            "coverage {}/{CELLS} cells, spread {:.3} (1/3 = even)",
            data.coverage.covered(),
            data.coverage.spread()
        ),
        false,
    );
    if let Some(residuals) = &data.residuals {
        match accel_rms(residuals) {
            Some(rms) => line(
                format!(
                    "accelerometer |A − g| rms {rms:.2} mg, {} positions",
                    residuals.len()
                ),
                false,
            ),
            None => line("accelerometer: no labelled positions".into(), false),
        }
    }
    line("From the calibration file".into(), true);
    let mut entries = Vec::new();
    if let Some(quality) = &file.quality {
        flatten(
            &serde_json::Value::Object(quality.to_json()),
            "",
            &mut entries,
        );
    }
    // The verdict and the headline numbers first, the rest in the file's order.
    entries.sort_by_key(|entry| {
        let key = entry.split(": ").next().unwrap_or("");
        QUALITY_FIRST
            .iter()
            .position(|k| *k == key)
            .unwrap_or(QUALITY_FIRST.len())
    });
    if entries.is_empty() {
        entries.push("(no quality report in the file)".into());
    }
    let (w, h) = inner.dim_in_pixel();
    let line_height = 19;
    let room = ((h as i32 - 12) / line_height).max(1) as usize;
    let max_chars = ((w as usize).saturating_sub(24) / 7).max(10);
    let fits = room.saturating_sub(lines.len());
    let total = entries.len();
    if total > fits {
        entries.truncate(fits.saturating_sub(1));
        entries.push(format!("… {} more in the file", total - entries.len()));
    }
    for entry in entries {
        lines.push((entry, false));
    }
    let plain = (FONT, 14).into_font().color(&BLACK);
    let bold = (FONT, 14).into_font().style(FontStyle::Bold).color(&BLACK);
    for (k, (text, heading)) in lines.iter().enumerate() {
        let text = shorten(text, max_chars);
        let x = if *heading { 12 } else { 22 };
        inner.draw_text(
            &text,
            if *heading { &bold } else { &plain },
            (x, 6 + k as i32 * line_height),
        )?;
    }
    Ok(caption)
}

/// Keys of the `fit` quality report shown first, in this order.
const QUALITY_FIRST: [&str; 16] = [
    "accepted",
    "refusals",
    "limitations",
    "field_ut",
    "field_rms_percent",
    "dip_spread_deg",
    "coverage_percent",
    "heading_uncertainty_deg",
    "misalignment_deg",
    "mag_model",
    "mag_model_reason",
    "mag_samples_used",
    "mag_samples_rejected",
    "accel.method",
    "accel.magnitude_rms_mg",
    "expected_field.difference_percent",
];

/// `text` cut to `max` characters with an ellipsis.
fn shorten(text: &str, max: usize) -> String {
    if text.chars().count() <= max {
        return text.to_string();
    }
    let mut cut: String = text.chars().take(max.saturating_sub(1)).collect();
    cut.push('…');
    cut
}

/// `key: value` lines of a JSON report, nested keys joined with dots; nulls are left out and
/// lists of objects summarised by their length.
fn flatten(value: &serde_json::Value, prefix: &str, out: &mut Vec<String>) {
    use serde_json::Value;
    let key = |name: &str| {
        if prefix.is_empty() {
            name.to_string()
        } else {
            format!("{prefix}.{name}")
        }
    };
    match value {
        Value::Null => {}
        Value::Object(map) => {
            for (name, v) in map {
                flatten(v, &key(name), out);
            }
        }
        Value::Array(items) if items.iter().all(|v| !v.is_object() && !v.is_array()) => {
            let text: Vec<String> = items.iter().map(scalar).collect();
            let text = if text.is_empty() {
                "none".into()
            } else {
                text.join("; ")
            };
            out.push(format!("{prefix}: {text}"));
        }
        Value::Array(items) => out.push(format!("{prefix}: {} entries", items.len())),
        v => out.push(format!("{prefix}: {}", scalar(v))),
    }
}

fn scalar(value: &serde_json::Value) -> String {
    match value {
        serde_json::Value::Number(n) => n.as_f64().map_or_else(|| n.to_string(), num),
        serde_json::Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

/// A number with about four significant digits, integers as integers.
fn num(x: f64) -> String {
    if !x.is_finite() {
        return x.to_string();
    }
    if x == x.round() && x.abs() < 1e7 {
        return format!("{x:.0}");
    }
    let magnitude = x.abs().log10().floor();
    let digits = (3.0 - magnitude).clamp(0.0, 6.0) as usize;
    format!("{x:.digits$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short() {
        assert_eq!(num(480.0), "480");
        assert_eq!(num(0.123456), "0.1235");
        assert_eq!(num(66.234), "66.23");
        assert_eq!(num(-1234.5), "-1234");
        assert_eq!(shorten("abcdef", 4), "abc…");
    }

    #[test]
    fn json_is_flattened() {
        let mut out = Vec::new();
        let v = serde_json::json!({"a": 1.5, "b": {"c": "x", "d": null}, "e": [], "f": [{"g": 1}]});
        flatten(&v, "", &mut out);
        assert_eq!(out, ["a: 1.500", "b.c: x", "e: none", "f: 1 entries"]);
    }
}
