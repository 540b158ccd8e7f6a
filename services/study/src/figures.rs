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

/// One set of axes.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Vertical marker lines (x, label).
    pub markers: Vec<(f64, String)>,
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
        let (mut lo, mut hi) = panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if !lo.is_finite() {
            (lo, hi) = (-1.0, 1.0);
        }
        let pad = ((hi - lo) * 0.06).max(1e-9);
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
            .draw()
            .map_err(|e| err(&e))?;
        for s in &panel.series {
            let style = ShapeStyle::from(&s.color).stroke_width(2);
            let pts = s.points.iter().copied().filter(|p| p.0 >= x_range.0 && p.0 <= x_range.1);
            let legend_color = s.color;
            let anno = if s.dashed {
                chart.draw_series(DashedLineSeries::new(pts, 8, 5, style)).map_err(|e| err(&e))?
            } else {
                chart.draw_series(LineSeries::new(pts, style)).map_err(|e| err(&e))?
            };
            anno.label(&s.label).legend(move |(x, y)| PathElement::new([(x, y), (x + 22, y)], legend_color.stroke_width(3)));
        }
        for (x, label) in &panel.markers {
            let style = ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(1);
            chart
                .draw_series(DashedLineSeries::new([(*x, lo - pad), (*x, hi + pad)], 4, 4, style))
                .map_err(|e| err(&e))?
                .label(label)
                .legend(|(x, y)| PathElement::new([(x, y), (x + 22, y)], RGBColor(120, 120, 120)));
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

fn study_panels(runs: &[Run], q: Quantity, compare_initial: usize) -> Vec<Panel> {
    let mut panels = Vec::new();
    let axis_name = ["Azimuth (ARP)", "Pitch (PRP)"];
    for axis in 0..2 {
        let compared: Vec<&Run> = runs.iter().filter(|r| r.initial == compare_initial).collect();
        let mut series: Vec<Series> = compared
            .iter()
            .map(|r| Series {
                label: r.controller.to_string().to_uppercase(),
                color: controller_color(r.controller),
                dashed: false,
                points: decimated(r, |s| Some(q.value(s, axis))),
            })
            .collect();
        if let Some(r) = compared.first().filter(|_| q.reference(&runs[0].samples[0], axis).is_some()) {
            series.push(Series { label: "reference".into(), color: REFERENCE, dashed: true, points: decimated(r, |s| q.reference(s, axis)) });
        }
        panels.push(Panel {
            title: format!("{}: controllers from x(0) no. {compare_initial}", axis_name[axis]),
            y_label: q.unit().into(),
            series,
            markers: Vec::new(),
        });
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
        panels.push(Panel {
            title: format!("{}: RNFTTSM from every x(0)", axis_name[axis]),
            y_label: q.unit().into(),
            series,
            markers: Vec::new(),
        });
    }
    // Grid order: row 1 azimuth (compare, all ICs), row 2 pitch.
    vec![panels[0].clone(), panels[2].clone(), panels[1].clone(), panels[3].clone()]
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
            markers: cases.iter().map(|c| (c.analytic_s[axis], format!("Theorem 1: {:.4} s", c.analytic_s[axis]))).collect(),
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
            let series = runs
                .iter()
                .filter(|r| r.condition == condition && r.initial == shown)
                .map(|r| Series {
                    label: r.controller.to_string().to_uppercase(),
                    color: controller_color(r.controller),
                    dashed: false,
                    points: decimated(r, |s| {
                        let e = (s.theta_true_rad[axis] - s.reference.theta_rad[axis]).abs();
                        Some(e.max(1e-10).log10())
                    }),
                })
                .collect();
            panels.push(Panel {
                title: format!("{condition}: {} from x(0) no. {shown}", axis_name[axis]),
                y_label: "log10 |e1| (rad)".into(),
                series,
                markers: vec![(1.5, "1.5 s".into())],
            });
        }
    }
    let until = runs.first().map_or(10.0, |r| r.samples.len() as f64 * r.period_s);
    draw(&dir.join(file), "Controllers under each condition: true angle error", "time (s)", (0.0, until), 2, &panels)?;
    Ok(file.to_owned())
}
