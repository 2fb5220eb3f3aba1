//! A declarative description of a figure: panels of lines, reference lines, shaded
//! spans, shapes and markers, with a shared legend.
//!
//! Figures are built as data first and drawn second (by `draw`), so one description
//! gives both the PNG and the SVG, and tests can inspect what a figure shows.

/// An RGB colour.
pub type Rgb = (u8, u8, u8);

pub const BLACK: Rgb = (0, 0, 0);
pub const GREY: Rgb = (120, 120, 120);
pub const RED: Rgb = (200, 30, 30);

/// The colour of follower `j` (1-based): the tab10 palette, which stays readable in
/// print and for the common colour-vision deficiencies.
pub fn vehicle_colour(j: usize) -> Rgb {
    const TAB10: [Rgb; 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    TAB10[j.saturating_sub(1) % TAB10.len()]
}

/// Mixes `c` with white: `amount = 0` is `c`, `1` is white.
pub fn lighten(c: Rgb, amount: f64) -> Rgb {
    let mix =
        |v: u8| (f64::from(v) + (255.0 - f64::from(v)) * amount.clamp(0.0, 1.0)).round() as u8;
    (mix(c.0), mix(c.1), mix(c.2))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    Linear,
    Log,
}

/// How a line is stroked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stroke {
    pub colour: Rgb,
    pub width: u32,
    pub dashed: bool,
}

impl Stroke {
    pub fn solid(colour: Rgb, width: u32) -> Stroke {
        Stroke {
            colour,
            width,
            dashed: false,
        }
    }

    pub fn dashed(colour: Rgb, width: u32) -> Stroke {
        Stroke {
            colour,
            width,
            dashed: true,
        }
    }
}

/// A polyline in data coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub label: Option<String>,
    pub points: Vec<(f64, f64)>,
    pub stroke: Stroke,
}

/// A horizontal (`y = value`) or vertical (`x = value`) reference line across the panel.
#[derive(Debug, Clone, PartialEq)]
pub struct RefLine {
    pub value: f64,
    pub label: Option<String>,
    pub stroke: Stroke,
}

/// A shaded interval of x, the whole height of the panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Span {
    pub from: f64,
    pub to: f64,
    pub label: Option<String>,
    pub colour: Rgb,
    pub opacity: f64,
}

/// A filled rectangle in data coordinates (timeline bars).
#[derive(Debug, Clone, PartialEq)]
pub struct Rect {
    pub from: (f64, f64),
    pub to: (f64, f64),
    pub label: Option<String>,
    pub colour: Rgb,
}

/// A closed polygon outline in data coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    pub label: Option<String>,
    pub points: Vec<(f64, f64)>,
    pub stroke: Stroke,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MarkerShape {
    Circle,
    Square,
    Star,
    /// A triangle pointing along the heading `theta` (rad, in data coordinates).
    Heading(f64),
}

/// A marker drawn at a data point with a fixed pixel size, optionally with a text.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    pub at: (f64, f64),
    pub shape: MarkerShape,
    /// Radius in pixels of the PNG (scaled for other sizes).
    pub size: f64,
    pub colour: Rgb,
    pub filled: bool,
    pub label: Option<String>,
    /// Text written inside (centred on) the marker, e.g. a node number.
    pub inner_text: Option<String>,
    /// Text written beside the marker.
    pub side_text: Option<String>,
}

/// An arrow between two data points, shortened at both ends by a pixel amount (to
/// stop at the rim of a node marker), with an optional bend (to tell apart `i -> j`
/// from `j -> i`) and a text at its middle.
#[derive(Debug, Clone, PartialEq)]
pub struct Arrow {
    pub from: (f64, f64),
    pub to: (f64, f64),
    pub stroke: Stroke,
    pub shorten_px: f64,
    /// Sideways shift of the arrow, in pixels, to the left of its direction.
    pub shift_px: f64,
    pub text: Option<String>,
}

/// One chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub y_scale: Scale,
    /// One data unit is as long along x as along y (the plane, the formation).
    pub equal_aspect: bool,
    /// No axes, ticks or grid (graph drawings).
    pub bare: bool,
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    /// Text ticks on y at the given values instead of numbers (timeline rows).
    pub y_categories: Option<Vec<(f64, String)>>,
    pub spans: Vec<Span>,
    pub rects: Vec<Rect>,
    pub lines: Vec<Line>,
    pub polygons: Vec<Polygon>,
    pub hlines: Vec<RefLine>,
    pub vlines: Vec<RefLine>,
    pub arrows: Vec<Arrow>,
    pub markers: Vec<Marker>,
}

impl Panel {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Panel {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            y_scale: Scale::Linear,
            equal_aspect: false,
            bare: false,
            x_range: None,
            y_range: None,
            y_categories: None,
            spans: Vec::new(),
            rects: Vec::new(),
            lines: Vec::new(),
            polygons: Vec::new(),
            hlines: Vec::new(),
            vlines: Vec::new(),
            arrows: Vec::new(),
            markers: Vec::new(),
        }
    }

    pub fn line(&mut self, label: Option<String>, points: Vec<(f64, f64)>, stroke: Stroke) {
        self.lines.push(Line {
            label,
            points,
            stroke,
        });
    }
}

/// What a legend entry shows next to its text.
#[derive(Debug, Clone, PartialEq)]
pub enum LegendKey {
    Stroke(Stroke),
    Patch(Rgb, f64),
    Marker(MarkerShape, Rgb, bool),
}

/// A figure: a title, panels in a grid, and one legend for all of them (the colours of
/// the vehicles are the same in every panel, so one legend says it once).
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File name without extension.
    pub stem: String,
    pub title: String,
    /// A sentence for the report page: what the figure shows, the thesis figure.
    pub caption: String,
    /// Pixel size of the PNG; the SVG has the same size.
    pub size: (u32, u32),
    /// Panels per row.
    pub columns: usize,
    pub panels: Vec<Panel>,
}

impl Figure {
    /// The legend entries of all panels, first occurrence of each text kept.
    pub fn legend(&self) -> Vec<(String, LegendKey)> {
        let mut out: Vec<(String, LegendKey)> = Vec::new();
        let mut push = |label: &Option<String>, key: LegendKey| {
            if let Some(text) = label
                && !out.iter().any(|(t, _)| t == text)
            {
                out.push((text.clone(), key));
            }
        };
        for p in &self.panels {
            for l in &p.lines {
                push(&l.label, LegendKey::Stroke(l.stroke));
            }
            for l in p.hlines.iter().chain(&p.vlines) {
                push(&l.label, LegendKey::Stroke(l.stroke));
            }
            for pg in &p.polygons {
                push(&pg.label, LegendKey::Stroke(pg.stroke));
            }
            for s in &p.spans {
                push(&s.label, LegendKey::Patch(s.colour, s.opacity));
            }
            for r in &p.rects {
                push(&r.label, LegendKey::Patch(r.colour, 1.0));
            }
            for m in &p.markers {
                push(&m.label, LegendKey::Marker(m.shape, m.colour, m.filled));
            }
        }
        out
    }

    /// Every line of every panel with the given label (for tests and for the page).
    pub fn lines_labelled(&self, label: &str) -> Vec<&Line> {
        self.panels
            .iter()
            .flat_map(|p| &p.lines)
            .filter(|l| l.label.as_deref() == Some(label))
            .collect()
    }
}
