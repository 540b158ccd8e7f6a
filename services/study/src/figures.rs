//! PNG figures in the manner of the paper's Figures 4 to 8.

use std::path::Path;
use std::sync::Once;

use apdl_core::closed_loop::LoopSample;
use apdl_core::config::ControllerKind;
use plotters::prelude::*;
use plotters::series::DashedLineSeries;
use plotters::style::FontStyle;

use crate::Run;
use crate::sliding_phase::SlidingCase;

/// A figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("figure {path}: {message}")]
pub struct FigureError {
    pub path: String,
    pub message: String,
}

/// One line in a panel.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub color: RGBColor,
    pub dashed: bool,
    pub points: Vec<(f64, f64)>,
}

/// A vertical dashed line at `x`, in the legend as `label`.
#[derive(Debug, Clone)]
pub struct Marker {
    pub x: f64,
    pub label: String,
    pub color: RGBColor,
}

/// One set of axes.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub markers: Vec<Marker>,
    /// This panel's time window, if not the figure's.
    pub x_range: Option<(f64, f64)>,
}

impl Panel {
    pub fn new(title: impl Into<String>, y_label: impl Into<String>, series: Vec<Series>) -> Self {
        Self { title: title.into(), y_label: y_label.into(), series, markers: Vec::new(), x_range: None }
    }
}

/// A tick label: as many decimals as the axis span needs, exponents for tiny or huge
/// spans, and never `-0`.
/// A tick's label: as many digits as it takes to tell ticks a twelfth of the span apart
/// (an angle of -0.1697 rad over 5e-4 rad reads -1.6970e-1, not -1.7e-1 at every tick).
fn tick(v: f64, span: f64) -> String {
    if v.abs() <= span * 1e-9 {
        return "0".into();
    }
    let step = span / 12.0;
    let text = if span < 1e-2 || v.abs() >= 1e5 {
        let digits = (v.abs().log10().floor() - step.log10().floor()).clamp(1.0, 12.0) as usize;
        let t = format!("{v:.digits$e}");
        t.replace(".0e", "e")
    } else {
        let decimals = (-step.log10()).ceil().clamp(0.0, 6.0) as usize;
        format!("{v:.decimals$}")
    };
    if text.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') { "0".into() } else { text }
}

/// A legend glyph at (x, y): solid, or dashed like its line.
macro_rules! glyph {
    ($color:expr, $dashed:expr) => {{
        let (color, gap) = ($color, if $dashed { 5 } else { 0 });
        move |(x, y): (i32, i32)| {
            EmptyElement::at((x, y))
                + PathElement::new([(0, 0), (8, 0)], color.stroke_width(3))
                + PathElement::new([(8 + gap, 0), (22 - gap / 5, 0)], color.stroke_width(3))
        }
    }};
}

/// Colours for callers outside this crate.
pub mod palette {
    use plotters::style::RGBColor;
    pub const RED: RGBColor = RGBColor(220, 0, 0);
    pub const BLUE: RGBColor = RGBColor(0, 90, 220);
}

const REFERENCE: RGBColor = RGBColor(0, 0, 0);
const IC_COLORS: [RGBColor; 5] =
    [RGBColor(228, 26, 28), RGBColor(55, 126, 184), RGBColor(77, 175, 74), RGBColor(152, 78, 163), RGBColor(255, 127, 0)];

/// The paper's colours: RNFTTSM red, SOFNTSM magenta; ours for the rest.
pub fn controller_color(kind: ControllerKind) -> RGBColor {
    match kind {
        ControllerKind::Rnfttsm => RGBColor(220, 0, 0),
        ControllerKind::Nfttsm => RGBColor(0, 90, 220),
        ControllerKind::Sofntsm => RGBColor(200, 0, 200),
        ControllerKind::Pd => RGBColor(0, 150, 70),
    }
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Embedded font: no system font or fontconfig needed.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT);
    });
}

/// Draws `panels` on a `cols`-wide grid with a title above, into a PNG at `path`.
pub fn draw(path: &Path, title: &str, x_label: &str, x_range: (f64, f64), cols: usize, panels: &[Panel]) -> Result<(), FigureError> {
    register_font();
    let err = |e: &dyn std::fmt::Display| FigureError { path: path.display().to_string(), message: e.to_string() };
    let rows = panels.len().div_ceil(cols);
    let root = BitMapBackend::new(path, (800 * cols as u32, 480 * rows as u32 + 50)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (head, body) = root.split_vertically(50);
    head.titled(title, ("sans-serif", 30)).map_err(|e| err(&e))?;
    for (panel, area) in panels.iter().zip(body.split_evenly((rows, cols))) {
        let x_range = panel.x_range.unwrap_or(x_range);
        let in_window = |p: &&(f64, f64)| p.0 >= x_range.0 && p.0 <= x_range.1 && p.1.is_finite();
        let (mut lo, mut hi) = panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().filter(in_window).map(|p| p.1))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if !lo.is_finite() {
            (lo, hi) = (-1.0, 1.0);
        }
        let pad = ((hi - lo) * 0.06).max(1e-9);
        // Headroom above the data for the legend (upper right), so it covers no curve.
        let entries = panel.series.iter().filter(|s| !s.label.is_empty()).count() + panel.markers.len();
        let legend = ((entries as f64 * 21.0 + 14.0) / 370.0).min(0.6);
        let (lo, hi) = (lo - pad, hi + pad + (hi - lo + 2.0 * pad) * legend / (1.0 - legend));
        let pad = 0.0;
        let span = hi - lo;
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(75)
            .build_cartesian_2d(x_range.0..x_range.1, (lo - pad)..(hi + pad))
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(&panel.y_label)
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 18))
            .light_line_style(RGBColor(235, 235, 235))
            .y_label_formatter(&|v| tick(*v, span))
            .x_label_formatter(&|v| tick(*v, x_range.1 - x_range.0))
            .draw()
            .map_err(|e| err(&e))?;
        // Only what lies in the plot area is drawn (non-finite points are dropped), so no
        // line crosses the labels.
        for s in &panel.series {
            let style = ShapeStyle::from(&s.color).stroke_width(2);
            let pts = s.points.iter().filter(in_window).copied();
            let anno = if s.dashed {
                chart.draw_series(DashedLineSeries::new(pts, 8, 5, style)).map_err(|e| err(&e))?
            } else {
                // Two 1-pixel lines a pixel apart, not one 2-pixel line: plotters turns a
                // thick path into a polygon whose mitre joins shoot far out of the plot
                // where a dense series reverses within a pixel or two (the spikes through
                // the tick labels and titles).
                let one_pixel = span / 380.0;
                let thin = ShapeStyle::from(&s.color).stroke_width(1);
                chart.draw_series(LineSeries::new(pts.clone().map(|(x, y)| (x, y + one_pixel)), thin)).map_err(|e| err(&e))?;
                chart.draw_series(LineSeries::new(pts, thin)).map_err(|e| err(&e))?
            };
            if !s.label.is_empty() {
                anno.label(&s.label).legend(glyph!(s.color, s.dashed));
            }
        }
        for m in &panel.markers {
            let style = ShapeStyle::from(&m.color).stroke_width(2);
            chart
                .draw_series(DashedLineSeries::new([(m.x, lo - pad), (m.x, hi + pad)], 6, 4, style))
                .map_err(|e| err(&e))?
                .label(&m.label)
                .legend(glyph!(m.color, true));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Which quantity a study figure shows.
#[derive(Debug, Clone, Copy)]
enum Quantity {
    Angle,
    AngleError,
    Velocity,
    VelocityError,
}

impl Quantity {
    fn value(self, s: &LoopSample, axis: usize) -> f64 {
        match self {
            Self::Angle => s.measurement.theta_rad[axis],
            Self::AngleError => s.output.e1_rad[axis],
            Self::Velocity => s.measurement.theta_dot_rad_s[axis],
            Self::VelocityError => s.output.e2_rad_s[axis],
        }
    }

    fn reference(self, s: &LoopSample, axis: usize) -> Option<f64> {
        match self {
            Self::Angle => Some(s.reference.theta_rad[axis]),
            Self::Velocity => Some(s.reference.theta_dot_rad_s[axis]),
            _ => None,
        }
    }

    fn unit(self) -> &'static str {
        match self {
            Self::Angle => "angle (rad)",
            Self::AngleError => "e1 (rad)",
            Self::Velocity => "angular velocity (rad/s)",
            Self::VelocityError => "e2 (rad/s)",
        }
    }
}

/// About 2000 points per line.
fn decimated<'a>(run: &'a Run, f: impl Fn(&LoopSample) -> Option<f64> + 'a) -> Vec<(f64, f64)> {
    let every = (run.samples.len() / 2000).max(1);
    run.samples.iter().step_by(every).filter_map(|s| f(s).map(|v| (run.time_s(s), v))).collect()
}

/// One line per controller of `runs`, in its colour, with `point` of each sample.
fn controller_series<'a>(runs: &[&'a Run], point: impl Fn(&'a Run, &LoopSample) -> Option<f64> + Copy + 'a) -> Vec<Series> {
    runs.iter()
        .map(|&r| Series {
            label: r.controller.to_string().to_uppercase(),
            color: controller_color(r.controller),
            dashed: false,
            points: decimated(r, move |s| point(r, s)),
        })
        .collect()
}

fn study_panels(runs: &[Run], q: Quantity, compare_initial: usize) -> Vec<Panel> {
    let mut panels = Vec::new();
    let axis_name = ["Azimuth (ARP)", "Pitch (PRP)"];
    for axis in 0..2 {
        let compared: Vec<&Run> = runs.iter().filter(|r| r.initial == compare_initial).collect();
        let mut series = controller_series(&compared, move |_, s| Some(q.value(s, axis)));
        if let Some(r) = compared.first().filter(|_| q.reference(&runs[0].samples[0], axis).is_some()) {
            series.push(Series { label: "reference".into(), color: REFERENCE, dashed: true, points: decimated(r, |s| q.reference(s, axis)) });
        }
        panels.push(Panel::new(format!("{}: controllers from x(0) no. {compare_initial}", axis_name[axis]), q.unit(), series));
    }
    for axis in 0..2 {
        let ours: Vec<&Run> = runs.iter().filter(|r| r.controller == ControllerKind::Rnfttsm).collect();
        let mut series: Vec<Series> = ours
            .iter()
            .map(|r| Series {
                label: format!("x(0) no. {}", r.initial),
                color: IC_COLORS[(r.initial - 1) % IC_COLORS.len()],
                dashed: false,
                points: decimated(r, |s| Some(q.value(s, axis))),
            })
            .collect();
        if let Some(r) = ours.first().filter(|_| q.reference(&runs[0].samples[0], axis).is_some()) {
            series.push(Series { label: "reference".into(), color: REFERENCE, dashed: true, points: decimated(r, |s| q.reference(s, axis)) });
        }
        panels.push(Panel::new(format!("{}: RNFTTSM from every x(0)", axis_name[axis]), q.unit(), series));
    }
    // Grid order: row 1 azimuth (compare, all ICs), row 2 pitch.
    let mut grid = vec![panels[0].clone(), panels[2].clone(), panels[1].clone(), panels[3].clone()];
    if matches!(q, Quantity::AngleError) {
        grid.extend(steady_error_panels(runs, compare_initial));
    }
    grid
}

/// Where the paper's insets look: the steady error zoomed, with the ±1e-3 rad band, and
/// log10 |e1|, where steady errors from 1e-7 to 1e-3 rad can be compared at all.
fn steady_error_panels(runs: &[Run], compare_initial: usize) -> Vec<Panel> {
    let compared: Vec<&Run> = runs.iter().filter(|r| r.initial == compare_initial).collect();
    let end = compared.first().map_or(10.0, |r| r.samples.len() as f64 * r.period_s);
    let from = 2.0f64.min(end / 2.0);
    let axis_name = ["Azimuth", "Pitch"];
    let mut zoomed = Vec::new();
    let mut logs = Vec::new();
    for axis in 0..2 {
        let mut series = controller_series(&compared, move |r, s| (r.time_s(s) >= from).then_some(s.output.e1_rad[axis]));
        for (sign, label) in [(1.0, "+-1e-3 rad band"), (-1.0, "")] {
            let band = Series { label: label.into(), color: RGBColor(120, 120, 120), dashed: true, points: vec![(from, sign * 1e-3), (end, sign * 1e-3)] };
            series.push(band);
        }
        let mut zoom = Panel::new(format!("{}: steady error from {from} s, zoomed", axis_name[axis]), "e1 (rad)", series);
        zoom.x_range = Some((from, end));
        zoomed.push(zoom);
        let series = controller_series(&compared, move |_, s| Some(s.output.e1_rad[axis].abs().max(1e-12).log10()));
        logs.push(Panel::new(format!("{}: log10 |e1|", axis_name[axis]), "log10 |e1| (rad)", series));
    }
    zoomed.into_iter().chain(logs).collect()
}

/// Figures 4 to 7 into `dir`: returns the files written.
pub fn study_figures(dir: &Path, runs: &[Run], window_s: f64) -> Result<Vec<String>, FigureError> {
    let figures = [
        ("fig4_angles.png", "Figure 4: angle tracking", Quantity::Angle),
        ("fig5_angle_errors.png", "Figure 5: angle tracking errors", Quantity::AngleError),
        ("fig6_velocities.png", "Figure 6: angular velocity tracking", Quantity::Velocity),
        ("fig7_velocity_errors.png", "Figure 7: angular velocity tracking errors", Quantity::VelocityError),
    ];
    let mut written = Vec::new();
    if runs.is_empty() {
        return Ok(written);
    }
    let compare = runs[0].initial;
    for (file, title, q) in figures {
        let path = dir.join(file);
        draw(&path, title, "time (s)", (0.0, window_s), 2, &study_panels(runs, q, compare))?;
        written.push(file.to_owned());
    }
    Ok(written)
}

/// Figure 8 into `dir`.
pub fn sliding_phase_figure(dir: &Path, cases: &[SlidingCase]) -> Result<String, FigureError> {
    let file = "fig8_sliding_phase.png";
    let axis_name = ["Azimuth", "Pitch"];
    let panels: Vec<Panel> = (0..2)
        .map(|axis| Panel {
            title: format!("{}: sliding phase from e1(0) = {}", axis_name[axis], cases.first().map_or(0.0, |c| c.e1_0[axis])),
            y_label: "e1 (rad)".into(),
            series: cases
                .iter()
                .enumerate()
                .map(|(i, c)| Series {
                    label: format!("beta = {}", c.beta[axis]),
                    color: IC_COLORS[i % IC_COLORS.len()],
                    dashed: false,
                    points: c.trajectory[axis].clone(),
                })
                .collect(),
            // Each bound in its case's colour, dashed as in the legend.
            markers: cases
                .iter()
                .enumerate()
                .map(|(i, c)| Marker {
                    x: c.analytic_s[axis],
                    label: format!("Theorem 1, beta = {}: {:.4} s", c.beta[axis], c.analytic_s[axis]),
                    color: IC_COLORS[i % IC_COLORS.len()],
                })
                .collect(),
            x_range: None,
        })
        .collect();
    let until = cases.iter().flat_map(|c| c.trajectory[0].last().map(|p| p.0)).fold(0.0, f64::max);
    draw(&dir.join(file), "Figure 8: sliding phase, e1 on sigma = 0", "time (s)", (0.0, until), 2, &panels)?;
    Ok(file.to_owned())
}

/// The comparison: log10 |e1| of every controller, one row per condition, from x(0) no. 3
/// (the slowest to settle in the study). Steady errors from 1e-8 to 1e-2 rad side by side.
pub fn compare_figure(dir: &Path, runs: &[Run]) -> Result<String, FigureError> {
    let file = "compare_errors.png";
    let shown = 3;
    let axis_name = ["azimuth", "pitch"];
    let mut panels = Vec::new();
    for condition in crate::Condition::ALL {
        for axis in 0..2 {
            let shown_runs: Vec<&Run> = runs.iter().filter(|r| r.condition == condition && r.initial == shown).collect();
            let series = controller_series(&shown_runs, move |_, s| {
                let e = (s.theta_true_rad[axis] - s.reference.theta_rad[axis]).abs();
                Some(e.max(1e-10).log10())
            });
            let mut panel = Panel::new(format!("{condition}: {} from x(0) no. {shown}", axis_name[axis]), "log10 |e1| (rad)", series);
            panel.markers = vec![Marker { x: 1.5, label: "1.5 s".into(), color: RGBColor(120, 120, 120) }];
            panels.push(panel);
        }
    }
    let until = runs.first().map_or(10.0, |r| r.samples.len() as f64 * r.period_s);
    draw(&dir.join(file), "Controllers under each condition: true angle error", "time (s)", (0.0, until), 2, &panels)?;
    Ok(file.to_owned())
}

#[cfg(test)]
mod tick_tests {
    use super::tick;

    /// The console finding: every tick of a narrow range read the same.
    #[test]
    fn ticks_tell_neighbours_apart() {
        for (lo, hi) in [(-0.1700, -0.1695), (0.5, 0.5001), (0.61, 0.6102), (-3e-6, 4e-6), (0.0, 20.0), (1.2e5, 1.2001e5)] {
            let span: f64 = hi - lo;
            let labels: Vec<String> = (0..=12).map(|k| tick(lo + span * k as f64 / 12.0, span)).collect();
            for w in labels.windows(2) {
                assert_ne!(w[0], w[1], "{lo}..{hi}: {labels:?}");
            }
        }
    }
}
