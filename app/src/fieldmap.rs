//! The TUI's field view: the deformed mesh in physical space, rasterised
//! with half-block characters in true colour (each character cell is two
//! square pixels, upper and lower: a terminal character is about twice as
//! tall as wide), coloured by level or by a field, with the patch outlines
//! of every level, the cells a regrid would tag, a colour bar with its range
//! and a cursor whose cell is read out.

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use spall_solver::diagnostics::view::{Colouring, FieldView, ViewField};

/// What the field view colours by (`v` cycles through them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// The level of each leaf cell.
    Levels,
    /// Equivalent plastic strain.
    EpsP,
    /// Damage (0 to 1).
    Damage,
    /// Pressure.
    Pressure,
    /// Density.
    Density,
    /// The selected AMR indicator's value C (eq. 22).
    Indicator,
}

impl Mode {
    /// The cycle of `v`.
    pub const ALL: [Mode; 6] = [
        Mode::Levels,
        Mode::EpsP,
        Mode::Damage,
        Mode::Pressure,
        Mode::Density,
        Mode::Indicator,
    ];

    /// The next mode of the cycle.
    pub fn next(self) -> Mode {
        let k = Self::ALL.iter().position(|m| *m == self).unwrap_or(0);
        Self::ALL[(k + 1) % Self::ALL.len()]
    }

    /// The field a mode shows (none for levels and the indicator).
    pub fn field(self) -> Option<ViewField> {
        match self {
            Mode::EpsP => Some(ViewField::EpsP),
            Mode::Damage => Some(ViewField::Damage),
            Mode::Pressure => Some(ViewField::Pressure),
            Mode::Density => Some(ViewField::Density),
            Mode::Levels | Mode::Indicator => None,
        }
    }

    /// What the view is coloured by in this mode, `indicator` the selected one.
    pub fn colouring(self, indicator: usize) -> Colouring {
        match self {
            Mode::Levels => Colouring::Levels,
            Mode::Indicator => Colouring::Indicator(indicator),
            m => m.field().map_or(Colouring::Levels, Colouring::Field),
        }
    }

    /// Its name in the panel title.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Levels => "levels",
            Mode::EpsP => "eps_p",
            Mode::Damage => "damage",
            Mode::Pressure => "pressure",
            Mode::Density => "density",
            Mode::Indicator => "indicator",
        }
    }
}

/// Level colours (true colour) of the field view and its legend.
pub fn level_rgb(level: usize) -> Color {
    const C: [(u8, u8, u8); 6] = [
        (70, 80, 110),
        (40, 170, 200),
        (235, 200, 50),
        (220, 80, 200),
        (90, 210, 90),
        (230, 70, 60),
    ];
    let (r, g, b) = C[level.min(C.len() - 1)];
    Color::Rgb(r, g, b)
}

/// Outline colour of a level's patches (brighter than its cells).
pub fn outline_rgb(level: usize) -> Color {
    match level_rgb(level) {
        Color::Rgb(r, g, b) => Color::Rgb(
            r.saturating_add(60),
            g.saturating_add(60),
            b.saturating_add(60),
        ),
        c => c,
    }
}

/// The colour map (viridis-like, dark blue through green to yellow) at
/// `s` in [0, 1] (clamped; NaN is drawn as 0).
pub fn colour_map(s: f32) -> Color {
    const P: [(f32, f32, f32); 6] = [
        (68.0, 1.0, 84.0),
        (65.0, 68.0, 135.0),
        (42.0, 120.0, 142.0),
        (34.0, 168.0, 132.0),
        (122.0, 209.0, 81.0),
        (253.0, 231.0, 37.0),
    ];
    let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, 1.0) };
    let x = s * (P.len() - 1) as f32;
    let k = (x.floor() as usize).min(P.len() - 2);
    let f = x - k as f32;
    let lerp = |a: f32, b: f32| (a + (b - a) * f).round() as u8;
    Color::Rgb(
        lerp(P[k].0, P[k + 1].0),
        lerp(P[k].1, P[k + 1].1),
        lerp(P[k].2, P[k + 1].2),
    )
}

/// Colour of the cells a regrid would tag (a checkerboard over the cell).
pub const TAG_RGB: Color = Color::Rgb(255, 60, 255);
/// Colour of the cursor.
pub const CURSOR_RGB: Color = Color::Rgb(255, 255, 255);

/// Where the view looks: a centre and a zoom over the view's bounds; the
/// cursor in physical coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Centre of the window (physical).
    pub centre: [f64; 2],
    /// Zoom (1: the whole bounds fit).
    pub zoom: f64,
    /// The cursor (physical); `None` until first placed.
    pub cursor: Option<[f64; 2]>,
    /// Whether the camera follows the view's bounds (not yet moved).
    pub fitted: bool,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            centre: [0.0; 2],
            zoom: 1.0,
            cursor: None,
            fitted: true,
        }
    }
}

/// The mapping between pixels and physical space for one frame: `w` × `h`
/// square pixels (`h` is twice the rows), `scale` physical units per pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Pixels across.
    pub w: usize,
    /// Pixels down (two per character row).
    pub h: usize,
    /// Physical length of a pixel's side.
    pub scale: f64,
    /// Physical position of the left edge of the frame.
    pub x0: f64,
    /// Physical position of the top edge of the frame.
    pub y1: f64,
}

impl Frame {
    /// The frame of `area` (in characters) looking through `cam` at `view`.
    pub fn new(area: Rect, view: &FieldView, cam: &Camera) -> Frame {
        let w = area.width as usize;
        let h = 2 * area.height as usize;
        let [lo, hi] = view.bounds;
        let (bw, bh) = (
            f64::from(hi[0] - lo[0]).max(1e-30),
            f64::from(hi[1] - lo[1]).max(1e-30),
        );
        let fit = (bw / w.max(1) as f64).max(bh / h.max(1) as f64) * 1.02;
        let scale = fit / cam.zoom.max(1e-6);
        let centre = if cam.fitted {
            [
                0.5 * f64::from(lo[0] + hi[0]),
                0.5 * f64::from(lo[1] + hi[1]),
            ]
        } else {
            cam.centre
        };
        Frame {
            w,
            h,
            scale,
            x0: centre[0] - 0.5 * w as f64 * scale,
            y1: centre[1] + 0.5 * h as f64 * scale,
        }
    }

    /// Physical centre of pixel (px, py) (py down from the top).
    pub fn pixel_centre(&self, px: usize, py: usize) -> [f64; 2] {
        [
            self.x0 + (px as f64 + 0.5) * self.scale,
            self.y1 - (py as f64 + 0.5) * self.scale,
        ]
    }

    /// The pixel holding a physical point, if inside the frame.
    pub fn pixel_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let fx = (p[0] - self.x0) / self.scale;
        let fy = (self.y1 - p[1]) / self.scale;
        (fx >= 0.0 && fy >= 0.0 && fx < self.w as f64 && fy < self.h as f64)
            .then_some((fx as usize, fy as usize))
    }

    /// Physical centre of the frame.
    pub fn centre(&self) -> [f64; 2] {
        [
            self.x0 + 0.5 * self.w as f64 * self.scale,
            self.y1 - 0.5 * self.h as f64 * self.scale,
        ]
    }
}

/// Rasterise the view: one colour per pixel (`None`: nothing there). Cells
/// in the view's order (coarse levels first, so finer ones paint over),
/// then the tags' checkerboard, then the outlines of the patches that cover
/// at least twice as many pixels as their outline is long.
pub fn rasterise(
    view: &FieldView,
    frame: &Frame,
    mode: Mode,
    indicator: usize,
    tags: bool,
) -> Vec<Option<Color>> {
    let mut px = vec![None; frame.w * frame.h];
    let mut painted: std::collections::HashMap<(u8, u32), usize> = Default::default();
    let by = mode.colouring(indicator);
    let (lo, hi) = view.colour_range(by);
    let span = if hi > lo { hi - lo } else { 1.0 };
    for (k, c) in view.cells.iter().enumerate() {
        let colour = match mode {
            Mode::Levels => level_rgb(c.level as usize),
            _ => colour_map((view.value(k, by) - lo) / span),
        };
        let mut bx = [f64::INFINITY, f64::NEG_INFINITY];
        let mut by = [f64::INFINITY, f64::NEG_INFINITY];
        for p in &c.corners {
            bx = [bx[0].min(f64::from(p[0])), bx[1].max(f64::from(p[0]))];
            by = [by[0].min(f64::from(p[1])), by[1].max(f64::from(p[1]))];
        }
        // Pixel ranges whose centres may fall inside the cell.
        let i0 = ((bx[0] - frame.x0) / frame.scale - 0.5).ceil().max(0.0);
        let i1 = ((bx[1] - frame.x0) / frame.scale - 0.5)
            .floor()
            .min(frame.w as f64 - 1.0);
        let j0 = ((frame.y1 - by[1]) / frame.scale - 0.5).ceil().max(0.0);
        let j1 = ((frame.y1 - by[0]) / frame.scale - 0.5)
            .floor()
            .min(frame.h as f64 - 1.0);
        if i1 < i0 || j1 < j0 {
            continue;
        }
        for py in j0 as usize..=j1 as usize {
            for pxx in i0 as usize..=i1 as usize {
                let [x, y] = frame.pixel_centre(pxx, py);
                if c.contains(x as f32, y as f32) {
                    *painted.entry((c.level, c.patch)).or_default() += 1;
                    let tagged = tags && c.tagged && (pxx + py) % 2 == 0;
                    px[py * frame.w + pxx] = Some(if tagged { TAG_RGB } else { colour });
                }
            }
        }
    }
    for o in &view.outlines {
        let n = o.points.len();
        // A patch too thin on screen to show its inside is not outlined (an
        // outline would hide its cells): zoom in to see it.
        let perimeter: f64 = (0..n)
            .map(|k| {
                let (a, b) = (o.points[k], o.points[(k + 1) % n]);
                f64::from(b[0] - a[0]).hypot(f64::from(b[1] - a[1])) / frame.scale
            })
            .sum();
        let area = painted.get(&(o.level, o.patch)).copied().unwrap_or(0);
        if (area as f64) < 2.0 * perimeter {
            continue;
        }
        for k in 0..n {
            let a = o.points[k];
            let b = o.points[(k + 1) % n];
            line(&mut px, frame, a, b, outline_rgb(o.level as usize));
        }
    }
    px
}

fn line(px: &mut [Option<Color>], frame: &Frame, a: [f32; 2], b: [f32; 2], colour: Color) {
    let (ax, ay) = (f64::from(a[0]), f64::from(a[1]));
    let (bx, by) = (f64::from(b[0]), f64::from(b[1]));
    let steps = ((bx - ax).abs().max((by - ay).abs()) / frame.scale).ceil() as usize + 1;
    if steps > 100_000 {
        return;
    }
    for s in 0..=steps {
        let f = s as f64 / steps as f64;
        if let Some((i, j)) = frame.pixel_of([ax + (bx - ax) * f, ay + (by - ay) * f]) {
            px[j * frame.w + i] = Some(colour);
        }
    }
}

/// Draw rasterised pixels into `area` as half blocks (`▀`: foreground the
/// upper pixel, background the lower), and the cursor as `┼`.
pub fn paint(
    px: &[Option<Color>],
    frame: &Frame,
    area: Rect,
    cursor: Option<[f64; 2]>,
    buf: &mut Buffer,
) {
    let bg = Color::Reset;
    for row in 0..area.height as usize {
        for col in 0..area.width as usize {
            if col >= frame.w || 2 * row + 1 >= frame.h {
                continue;
            }
            let up = px[2 * row * frame.w + col];
            let down = px[(2 * row + 1) * frame.w + col];
            let Some(cell) = buf.cell_mut((area.x + col as u16, area.y + row as u16)) else {
                continue;
            };
            match (up, down) {
                (None, None) => {
                    cell.set_symbol(" ").set_style(Style::default().bg(bg));
                }
                (u, d) => {
                    cell.set_symbol("▀")
                        .set_style(Style::default().fg(u.unwrap_or(bg)).bg(d.unwrap_or(bg)));
                }
            }
        }
    }
    if let Some(c) = cursor
        && let Some((i, j)) = frame.pixel_of(c)
        && let Some(cell) = buf.cell_mut((area.x + i as u16, area.y + (j / 2) as u16))
    {
        let under = px[j * frame.w + i].unwrap_or(bg);
        cell.set_symbol("┼")
            .set_style(Style::default().fg(CURSOR_RGB).bg(under));
    }
}

pub use spall_viz::plots::plain;

/// The colour bar of a mode: `lo` then a gradient then `hi` across `area`
/// (one row); the levels legend for [`Mode::Levels`]; the threshold's place
/// marked `|` for the indicator.
pub fn colour_bar(
    view: &FieldView,
    mode: Mode,
    indicator: usize,
    threshold: Option<f64>,
    area: Rect,
    buf: &mut Buffer,
) {
    if area.width < 12 || area.height == 0 {
        return;
    }
    if mode == Mode::Levels {
        let levels = view
            .cells
            .iter()
            .map(|c| c.level)
            .max()
            .map_or(0, |l| l + 1);
        let mut x = area.x;
        for l in 0..levels as usize {
            let text = format!(" L{l} ");
            for ch in text.chars() {
                if x >= area.x + area.width {
                    return;
                }
                if let Some(cell) = buf.cell_mut((x, area.y)) {
                    cell.set_symbol(&ch.to_string())
                        .set_style(Style::default().fg(Color::Black).bg(level_rgb(l)));
                }
                x += 1;
            }
            x += 1;
        }
        return;
    }
    let (lo, hi) = view.colour_range(mode.colouring(indicator));
    let left = plain(f64::from(lo));
    let right = plain(f64::from(hi));
    let bar_w = (area.width as usize).saturating_sub(left.len() + right.len() + 2);
    let y = area.y;
    buf.set_string(area.x, y, &left, Style::default());
    let bx = area.x + left.len() as u16 + 1;
    for k in 0..bar_w {
        let s = if bar_w > 1 {
            k as f32 / (bar_w - 1) as f32
        } else {
            0.0
        };
        if let Some(cell) = buf.cell_mut((bx + k as u16, y)) {
            cell.set_symbol(" ")
                .set_style(Style::default().bg(colour_map(s)));
        }
    }
    if let Some(t) = threshold
        && hi > lo
        && bar_w > 1
    {
        let s = ((t - f64::from(lo)) / f64::from(hi - lo)).clamp(0.0, 1.0);
        let k = (s * (bar_w - 1) as f64).round() as u16;
        if let Some(cell) = buf.cell_mut((bx + k, y)) {
            cell.set_symbol("|")
                .set_style(Style::default().fg(CURSOR_RGB).bg(colour_map(s as f32)));
        }
    }
    buf.set_string(bx + bar_w as u16 + 1, y, &right, Style::default());
}

/// The readout of the cell under the cursor: level, index, position, fields,
/// and the selected indicator's value against its threshold on the cell's
/// level (`indicator`: its number and view).
pub fn readout(
    view: &FieldView,
    cursor: [f64; 2],
    indicator: Option<(usize, &crate::steer::IndicatorView)>,
) -> String {
    let Some(c) = view.cell_at(cursor[0] as f32, cursor[1] as f32) else {
        return format!(
            "cursor x {} y {}: no cell here",
            plain(cursor[0]),
            plain(cursor[1])
        );
    };
    let cell = &view.cells[c];
    let mut s = format!(
        "L{} ({}, {}){}  x {} y {}  rho {}  p {}  e {}  eps_p {}  D {}{}",
        cell.level,
        cell.index[0],
        cell.index[1],
        if view.block > 1 {
            format!(" block {0}x{0}", view.block)
        } else {
            String::new()
        },
        plain(cursor[0]),
        plain(cursor[1]),
        plain(f64::from(cell.get(ViewField::Density))),
        plain(f64::from(cell.get(ViewField::Pressure))),
        plain(f64::from(cell.get(ViewField::Energy))),
        plain(f64::from(cell.get(ViewField::EpsP))),
        plain(f64::from(cell.get(ViewField::Damage))),
        if cell.failed { " failed" } else { "" },
    );
    if let Some((k, ind)) = indicator {
        let threshold = ind.threshold_on(cell.level as usize);
        let v = f64::from(view.indicator_value(c, k));
        s.push_str(&format!(
            "  C[{k}:{}] {} {} {}{}",
            ind.field,
            plain(v),
            if v > threshold { ">" } else { "<=" },
            plain(threshold),
            if cell.tagged { " tagged" } else { "" }
        ));
    }
    s
}

impl Camera {
    /// Move the cursor by (dx, dy) pixels of `frame`, placing it at the
    /// frame's centre first; the window follows when the cursor would leave it.
    pub fn move_cursor(&mut self, frame: &Frame, dx: f64, dy: f64) {
        let c = self.cursor.unwrap_or_else(|| frame.centre());
        let c = [c[0] + dx * frame.scale, c[1] + dy * frame.scale];
        self.cursor = Some(c);
        if frame.pixel_of(c).is_none() {
            // Pan by whole steps until the cursor is back inside.
            let mid = frame.centre();
            let half = [
                0.5 * frame.w as f64 * frame.scale,
                0.5 * frame.h as f64 * frame.scale,
            ];
            let mut centre = mid;
            for d in 0..2 {
                let off = c[d] - mid[d];
                if off.abs() >= half[d] {
                    centre[d] = c[d] - off.signum() * 0.5 * half[d];
                }
            }
            self.centre = centre;
            self.fitted = false;
        }
    }

    /// Zoom by `factor` about the cursor (or the frame's centre).
    pub fn zoom_by(&mut self, frame: &Frame, factor: f64) {
        let about = self.cursor.unwrap_or_else(|| frame.centre());
        let mid = if self.fitted {
            frame.centre()
        } else {
            self.centre
        };
        let z = (self.zoom * factor).clamp(0.25, 1e4);
        let f = self.zoom / z;
        self.centre = [
            about[0] + (mid[0] - about[0]) * f,
            about[1] + (mid[1] - about[1]) * f,
        ];
        self.zoom = z;
        self.fitted = false;
    }

    /// Back to the whole view; the cursor is lifted (the next arrow puts
    /// it in the middle).
    pub fn reset(&mut self) {
        self.zoom = 1.0;
        self.fitted = true;
        self.cursor = None;
    }
}
