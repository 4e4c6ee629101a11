//! The terminal UI (ratatui + crossterm): a status panel, the AMR indicators,
//! charts of energy and Δt, a map of the patch hierarchy, a help overlay, and
//! the key bindings of the help overlay. Draws from the solver's snapshots at most
//! 20 times a second; the terminal is restored on quit, on error and on panic
//! (ratatui's panic hook).

use crate::fieldmap::{Camera, Mode};
use crate::run::Finished;
use crate::steer::{Command, Handle, RunStatus, Snapshot};
use ratatui::Frame;
use ratatui::buffer::Buffer;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{
    Axis, Block, Borders, Chart, Clear, Dataset, GraphType, List, ListItem, Paragraph, Widget, Wrap,
};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// The key bindings, as the help overlay lists them.
pub const KEYS: [(&str, &str); 18] = [
    ("space", "pause / resume"),
    ("s", "advance one step while paused"),
    (
        "+ / -",
        "raise / lower the selected indicator's threshold by 10%",
    ),
    ("tab", "select the next AMR indicator"),
    ("f", "make the selected indicator watch the next field"),
    ("a", "toggle advection (ALE remap)"),
    ("r", "toggle AMR regridding"),
    ("g", "regrid now"),
    ("c", "write a checkpoint now"),
    (
        "v",
        "next field view: levels, eps_p, damage, p, rho, indicator",
    ),
    (
        "arrows",
        "move the cursor (shift: 8 times as far), read its cell",
    ),
    ("z / x", "zoom in / out about the cursor"),
    ("0", "fit the whole mesh again"),
    ("t", "show / hide the cells a regrid would tag"),
    ("q", "quit (writes summary.json, as at the end of a run)"),
    ("", "at the end of a run: q leaves the final state"),
    ("?", "show / hide this help"),
    ("esc", "close this help"),
];

/// What a key does.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Send a command to the solver thread.
    Send(Command),
    /// Select the next indicator.
    SelectNext,
    /// Show or hide the help overlay.
    ToggleHelp,
    /// Close the help overlay.
    CloseHelp,
    /// Leave (stops a running solver first).
    Quit,
    /// Show the next field in the field view.
    CycleView,
    /// Move the field view's cursor by (dx, dy) pixels (y up).
    Cursor(i32, i32),
    /// Zoom the field view by a factor about the cursor.
    Zoom(f64),
    /// Fit the whole mesh in the field view again.
    ResetView,
    /// Show or hide the tagged cells.
    ToggleTags,
}

/// The key → action map (`selected` is the selected indicator).
pub fn action_for(key: KeyEvent, selected: usize) -> Option<Action> {
    if key.kind != KeyEventKind::Press && key.kind != KeyEventKind::Repeat {
        return None;
    }
    if key.modifiers.contains(KeyModifiers::CONTROL) {
        return match key.code {
            KeyCode::Char('c') => Some(Action::Quit),
            _ => None,
        };
    }
    let far = if key.modifiers.contains(KeyModifiers::SHIFT) {
        8
    } else {
        1
    };
    Some(match key.code {
        // One character across is one pixel, one row two.
        KeyCode::Left => Action::Cursor(-far, 0),
        KeyCode::Right => Action::Cursor(far, 0),
        KeyCode::Up => Action::Cursor(0, 2 * far),
        KeyCode::Down => Action::Cursor(0, -2 * far),
        KeyCode::Char('v') => Action::CycleView,
        KeyCode::Char('z') => Action::Zoom(1.5),
        KeyCode::Char('x') => Action::Zoom(1.0 / 1.5),
        KeyCode::Char('0') => Action::ResetView,
        KeyCode::Char('t') => Action::ToggleTags,
        KeyCode::Char(' ') => Action::Send(Command::TogglePause),
        KeyCode::Char('s') => Action::Send(Command::Step),
        KeyCode::Char('+') | KeyCode::Char('=') => Action::Send(Command::ScaleThreshold {
            index: selected,
            factor: 1.1,
        }),
        KeyCode::Char('-') => Action::Send(Command::ScaleThreshold {
            index: selected,
            factor: 0.9,
        }),
        KeyCode::Tab => Action::SelectNext,
        KeyCode::Char('f') => Action::Send(Command::NextField { index: selected }),
        KeyCode::Char('a') => Action::Send(Command::ToggleAdvection),
        KeyCode::Char('r') => Action::Send(Command::ToggleAmr),
        KeyCode::Char('g') => Action::Send(Command::Regrid),
        KeyCode::Char('c') => Action::Send(Command::Checkpoint),
        KeyCode::Char('q') => Action::Quit,
        KeyCode::Char('?') => Action::ToggleHelp,
        KeyCode::Esc => Action::CloseHelp,
        _ => return None,
    })
}

/// The UI's state: the latest snapshot and what is selected.
pub struct App {
    /// Latest snapshot.
    pub snap: Arc<Snapshot>,
    /// Selected indicator.
    pub selected: usize,
    /// Help overlay shown.
    pub help: bool,
    /// A notice of the UI itself (e.g. "stopping...").
    pub notice: Option<String>,
    /// The addresses served (web page, Rerun viewer), shown in the title bar.
    pub web: Option<String>,
    /// What the field view colours by.
    pub mode: Mode,
    /// Where the field view looks, and its cursor.
    pub camera: Camera,
    /// Whether the field view shows the cells a regrid would tag.
    pub tags: bool,
    /// The field view's last frame (the cursor and zoom move in its pixels).
    pub frame: std::cell::Cell<Option<crate::fieldmap::Frame>>,
}

impl App {
    /// A fresh UI state.
    pub fn new(snap: Arc<Snapshot>) -> Self {
        App {
            snap,
            selected: 0,
            help: false,
            notice: None,
            web: None,
            mode: Mode::Levels,
            camera: Camera::default(),
            tags: true,
            frame: std::cell::Cell::new(None),
        }
    }

    /// Apply an action that stays in the UI; commands are returned to send.
    pub fn handle(&mut self, action: Action) -> Option<Command> {
        match action {
            Action::Send(cmd) => Some(cmd),
            Action::SelectNext => {
                let n = self.snap.indicators.len();
                self.selected = if n == 0 { 0 } else { (self.selected + 1) % n };
                None
            }
            Action::ToggleHelp => {
                self.help = !self.help;
                None
            }
            Action::CloseHelp => {
                self.help = false;
                None
            }
            Action::CycleView => {
                self.mode = self.mode.next();
                None
            }
            Action::Cursor(dx, dy) => {
                if let Some(f) = self.frame.get() {
                    self.camera.move_cursor(&f, f64::from(dx), f64::from(dy));
                }
                None
            }
            Action::Zoom(factor) => {
                if let Some(f) = self.frame.get() {
                    self.camera.zoom_by(&f, factor);
                }
                None
            }
            Action::ResetView => {
                self.camera.reset();
                None
            }
            Action::ToggleTags => {
                self.tags = !self.tags;
                None
            }
            Action::Quit => None,
        }
    }
}

/// Colour of a level on the patch map and in the legend.
pub fn level_colour(level: usize) -> Color {
    const C: [Color; 6] = [
        Color::DarkGray,
        Color::Cyan,
        Color::Yellow,
        Color::Magenta,
        Color::Green,
        Color::Red,
    ];
    C[level.min(C.len() - 1)]
}

/// Map symbol of a level.
pub fn level_symbol(level: usize) -> &'static str {
    const S: [&str; 5] = ["·", "░", "▒", "▓", "█"];
    S[level.min(S.len() - 1)]
}

/// The hierarchy drawn over the base level's index domain: every character
/// shows the finest level whose patches cover its centre (y up).
pub struct PatchMap<'a> {
    snap: &'a Snapshot,
}

impl<'a> PatchMap<'a> {
    /// The map of a snapshot.
    pub fn new(snap: &'a Snapshot) -> Self {
        PatchMap { snap }
    }

    /// The finest level covering the point (x, y) in base-level cell units.
    pub fn level_at(&self, x: f64, y: f64) -> Option<usize> {
        let [nx, ny] = self.snap.base_cells;
        if x < 0.0 || y < 0.0 || x >= nx as f64 || y >= ny as f64 {
            return None;
        }
        let mut best = None;
        for b in &self.snap.boxes {
            let s = (self.snap.ratio as f64).powi(b.level as i32);
            let inside = x * s >= b.lo[0] as f64
                && x * s < (b.hi[0] + 1) as f64
                && y * s >= b.lo[1] as f64
                && y * s < (b.hi[1] + 1) as f64;
            if inside && best.is_none_or(|l| b.level > l) {
                best = Some(b.level);
            }
        }
        best
    }
}

impl Widget for PatchMap<'_> {
    fn render(self, area: Rect, buf: &mut Buffer) {
        let [nx, ny] = self.snap.base_cells;
        if nx <= 0 || ny <= 0 || area.width == 0 || area.height == 0 {
            return;
        }
        // A character is about twice as tall as it is wide.
        let cx = (nx as f64 / area.width as f64).max(ny as f64 / (2.0 * area.height as f64));
        let cy = 2.0 * cx;
        for row in 0..area.height {
            for col in 0..area.width {
                let x = (col as f64 + 0.5) * cx;
                let y = ny as f64 - (row as f64 + 0.5) * cy;
                if let Some(level) = self.level_at(x, y)
                    && let Some(cell) = buf.cell_mut((area.x + col, area.y + row))
                {
                    cell.set_symbol(level_symbol(level))
                        .set_style(Style::default().fg(level_colour(level)));
                }
            }
        }
    }
}

fn fmt_levels(v: &[usize]) -> String {
    v.iter()
        .map(|n| n.to_string())
        .collect::<Vec<_>>()
        .join(" / ")
}

fn status_lines(s: &Snapshot) -> Vec<Line<'static>> {
    let state_style = match s.status {
        RunStatus::Running => Style::default().fg(Color::Green),
        RunStatus::Paused | RunStatus::Starting => Style::default().fg(Color::Yellow),
        RunStatus::Completed => Style::default().fg(Color::Cyan),
        RunStatus::Failed | RunStatus::Stopped => Style::default().fg(Color::Red),
    };
    let onoff = |b: bool| if b { "on" } else { "off" };
    let pct = if s.t_end > 0.0 {
        100.0 * s.t / s.t_end
    } else {
        0.0
    };
    vec![
        Line::from(vec![
            Span::raw("status   "),
            Span::styled(
                if s.status == RunStatus::Completed {
                    "finished (reached its end time)"
                } else {
                    s.status.name()
                },
                state_style.add_modifier(Modifier::BOLD),
            ),
        ]),
        Line::from(format!(
            "t        {:.5e} us of {:.4e} ({pct:.1}%)",
            s.t, s.t_end
        )),
        Line::from(format!("cycle    {}", s.cycle)),
        Line::from(format!("dt       {:.4e} us", s.dt)),
        Line::from(format!(
            "levels   {}  (AMR regrid {})",
            s.cells_per_level.len(),
            if s.adaptive { onoff(s.amr) } else { "n/a" }
        )),
        Line::from(format!(
            "patches  {} ({})",
            s.patches(),
            fmt_levels(&s.patches_per_level)
        )),
        Line::from(format!(
            "cells    {} ({})",
            s.cells(),
            fmt_levels(&s.cells_per_level)
        )),
        Line::from(format!("energy error  {:.3e}", s.energy_error)),
        Line::from(if s.ranks > 1 {
            format!(
                "grind    {:.1} ns/cell-cycle on {} ranks",
                s.grind_ns, s.ranks
            )
        } else {
            format!("grind    {:.1} ns/cell-cycle", s.grind_ns)
        }),
        Line::from(format!("AMR overhead  {:.1}%", 100.0 * s.amr_overhead)),
        Line::from(format!(
            "advection  {}",
            match s.advection {
                Some(b) => onoff(b),
                None => "n/a (no ALE)",
            }
        )),
        Line::from(match (s.failed_cells, s.fragments) {
            (Some(n), Some(f)) => format!("failed cells  {n}   fragments  {f}"),
            (Some(n), None) => format!("failed cells  {n}"),
            _ => "failed cells  n/a (no failure model)".to_string(),
        }),
    ]
}

fn chart<'a>(title: &'a str, pts: &'a [(f64, f64)], colour: Color, t_end: f64) -> Chart<'a> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in pts {
        lo = lo.min(p.1);
        hi = hi.max(p.1);
    }
    if !lo.is_finite() {
        lo = 0.0;
        hi = 1.0;
    }
    let pad = ((hi - lo) * 0.05).max(hi.abs() * 1e-9).max(1e-300);
    let (t0, t1) = match (pts.first(), pts.last()) {
        (Some(a), Some(b)) if b.0 > a.0 => (a.0, b.0),
        _ => (0.0, t_end.max(1e-300)),
    };
    Chart::new(vec![
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::default().fg(colour))
            .data(pts),
    ])
    .block(Block::default().borders(Borders::ALL).title(title))
    .x_axis(Axis::default().bounds([t0, t1]).labels([
        crate::fieldmap::plain(t0),
        format!("t {} us", crate::fieldmap::plain(t1)),
    ]))
    .y_axis(
        Axis::default()
            .bounds([lo - pad, hi + pad])
            .labels([crate::fieldmap::plain(lo), crate::fieldmap::plain(hi)]),
    )
}

/// The right-hand panel: the field view when the snapshot carries one (the
/// deformed mesh in physical space), else the patch map in index space.
fn draw_map(f: &mut ratatui::Frame, app: &App, area: Rect) {
    let s = &*app.snap;
    let Some(view) = s.view.as_deref().filter(|v| !v.cells.is_empty()) else {
        let legend: Vec<Span> = (0..s.cells_per_level.len())
            .flat_map(|l| {
                [
                    Span::styled(level_symbol(l), Style::default().fg(level_colour(l))),
                    Span::raw(format!(" L{l} ")),
                ]
            })
            .collect();
        let block = Block::default()
            .borders(Borders::ALL)
            .title("patch map")
            .title_bottom(Line::from(legend));
        let inner = block.inner(area);
        f.render_widget(block, area);
        f.render_widget(PatchMap::new(s), inner);
        return;
    };
    let selected = app.selected.min(s.indicators.len().saturating_sub(1));
    let mode = if app.mode == Mode::Indicator && s.indicators.is_empty() {
        Mode::Levels
    } else {
        app.mode
    };
    let title = match mode {
        Mode::Indicator => format!(
            "field view: indicator {selected} ({}, threshold {})",
            s.indicators[selected].field,
            crate::fieldmap::plain(s.indicators[selected].threshold)
        ),
        m => format!("field view: {}", m.name()),
    };
    let block = Block::default()
        .borders(Borders::ALL)
        .title(title)
        .title_bottom(Line::styled(
            " v field  arrows cursor  z/x zoom  0 fit  t tags ",
            Style::default().fg(Color::DarkGray),
        ));
    let inner = block.inner(area);
    f.render_widget(block, area);
    let [map, bar, read] = Layout::vertical([
        Constraint::Min(2),
        Constraint::Length(1),
        Constraint::Length(2),
    ])
    .areas(inner);
    let frame = crate::fieldmap::Frame::new(map, view, &app.camera);
    app.frame.set(Some(frame));
    let px = crate::fieldmap::rasterise(view, &frame, mode, selected, app.tags);
    let buf = f.buffer_mut();
    crate::fieldmap::paint(&px, &frame, map, app.camera.cursor, buf);
    let threshold = (mode == Mode::Indicator).then(|| s.indicators[selected].threshold);
    crate::fieldmap::colour_bar(view, mode, selected, threshold, bar, buf);
    let text = match app.camera.cursor {
        Some(c) => {
            crate::fieldmap::readout(view, c, s.indicators.get(selected).map(|i| (selected, i)))
        }
        None => format!(
            "{} cells drawn{}; arrows place the cursor",
            view.cells.len(),
            if view.block > 1 {
                format!(" (blocks of {0}x{0})", view.block)
            } else {
                String::new()
            }
        ),
    };
    f.render_widget(Paragraph::new(text).wrap(Wrap { trim: true }), read);
}

/// Draw the whole UI.
pub fn draw(f: &mut Frame, app: &App) {
    let s = &*app.snap;
    let [top, body, charts, foot] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(12),
        Constraint::Length(9),
        Constraint::Length(2),
    ])
    .areas(f.area());
    f.render_widget(
        Paragraph::new(Line::from(vec![
            Span::styled(" spall ", Style::default().add_modifier(Modifier::BOLD)),
            Span::raw(s.title.clone()),
            Span::styled(
                app.web
                    .as_ref()
                    .map(|u| format!("   {u}"))
                    .unwrap_or_default(),
                Style::default().fg(Color::Cyan),
            ),
            Span::styled("   ? help", Style::default().fg(Color::DarkGray)),
        ])),
        top,
    );
    let [left, right] =
        Layout::horizontal([Constraint::Length(46), Constraint::Min(20)]).areas(body);
    let [status, indicators] =
        Layout::vertical([Constraint::Length(14), Constraint::Min(3)]).areas(left);
    f.render_widget(
        Paragraph::new(status_lines(s))
            .block(Block::default().borders(Borders::ALL).title("status")),
        status,
    );
    let items: Vec<ListItem> = if s.indicators.is_empty() {
        vec![ListItem::new(if s.adaptive {
            "no indicators (static refinement only)"
        } else {
            "single level: no AMR"
        })]
    } else {
        s.indicators
            .iter()
            .enumerate()
            .map(|(k, i)| {
                let sel = k == app.selected;
                let text = format!(
                    "{} {k}: {:<16} threshold {:.4e}",
                    if sel { ">" } else { " " },
                    i.field,
                    i.threshold
                );
                let style = if sel {
                    Style::default().fg(Color::Black).bg(Color::Yellow)
                } else {
                    Style::default()
                };
                ListItem::new(text).style(style)
            })
            .collect()
    };
    f.render_widget(
        List::new(items).block(
            Block::default()
                .borders(Borders::ALL)
                .title("AMR indicators"),
        ),
        indicators,
    );
    draw_map(f, app, right);
    let energy: Vec<(f64, f64)> = s.history.iter().map(|p| (p.t, p.energy)).collect();
    let dt: Vec<(f64, f64)> = s.history.iter().map(|p| (p.t, p.dt)).collect();
    let [ce, cd] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(charts);
    f.render_widget(chart("total energy", &energy, Color::Cyan, s.t_end), ce);
    f.render_widget(chart("dt (us)", &dt, Color::Yellow, s.t_end), cd);
    let msg = app
        .notice
        .clone()
        .or_else(|| s.error.clone())
        .or_else(|| s.message.clone())
        .unwrap_or_default();
    let hint = if s.status.ended() {
        "the run has ended: its final state stays here (v arrows z x look, +/- tab f g tune and regrid, c checkpoint); q leaves"
    } else {
        "space pause  s step  +/- threshold  tab indicator  r AMR  g regrid  q quit"
    };
    f.render_widget(
        Paragraph::new(vec![
            Line::from(msg),
            Line::styled(hint, Style::default().fg(Color::DarkGray)),
        ])
        .wrap(Wrap { trim: true }),
        foot,
    );
    if app.help {
        let w = 72.min(f.area().width);
        let h = (KEYS.len() as u16 + 4).min(f.area().height);
        let area = Rect {
            x: f.area().x + (f.area().width - w) / 2,
            y: f.area().y + (f.area().height - h) / 2,
            width: w,
            height: h,
        };
        let lines: Vec<Line> = KEYS
            .iter()
            .map(|(k, d)| {
                Line::from(vec![
                    Span::styled(format!(" {k:<7}"), Style::default().fg(Color::Yellow)),
                    Span::raw(*d),
                ])
            })
            .collect();
        f.render_widget(Clear, area);
        f.render_widget(
            Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title("keys")),
            area,
        );
    }
}

/// Run the UI until the user leaves; stops a running solver on quit and
/// waits for it to write its outputs.
pub fn run(
    handle: &Handle,
    mut watch: watch::Receiver<Arc<Snapshot>>,
    solver: &std::thread::JoinHandle<Finished>,
    web: Option<String>,
) -> std::io::Result<()> {
    let mut terminal = ratatui::init();
    let r = event_loop(&mut terminal, handle, &mut watch, solver, web);
    ratatui::restore();
    r
}

/// Terminal input read on its own thread, so the UI loop never blocks in the
/// terminal: on a terminal that has closed, crossterm's `poll` reads the end
/// of input for ever and never returns. The reader stops when this is dropped
/// (or stays behind, spinning, only until the process ends if the terminal is
/// gone).
struct Input {
    events: std::sync::mpsc::Receiver<std::io::Result<Event>>,
    reading: Arc<std::sync::atomic::AtomicBool>,
}

impl Input {
    fn start() -> std::io::Result<Self> {
        use std::sync::atomic::{AtomicBool, Ordering};
        let (tx, events) = std::sync::mpsc::channel();
        let reading = Arc::new(AtomicBool::new(true));
        let on = reading.clone();
        std::thread::Builder::new()
            .name("spall-tui-input".into())
            .spawn(move || {
                while on.load(Ordering::SeqCst) {
                    let next = match event::poll(Duration::from_millis(50)) {
                        Ok(false) => continue,
                        Ok(true) => event::read(),
                        Err(e) => Err(e),
                    };
                    let failed = next.is_err();
                    if tx.send(next).is_err() || failed {
                        return;
                    }
                }
            })?;
        Ok(Self { events, reading })
    }

    /// The next event within `wait`; `None` when there is none yet.
    fn next(&self, wait: Duration) -> std::io::Result<Option<Event>> {
        use std::sync::mpsc::RecvTimeoutError;
        match self.events.recv_timeout(wait) {
            Ok(e) => e.map(Some),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => {
                Err(std::io::Error::other("the terminal input reader ended"))
            }
        }
    }
}

impl Drop for Input {
    fn drop(&mut self) {
        self.reading
            .store(false, std::sync::atomic::Ordering::SeqCst);
    }
}

fn event_loop(
    terminal: &mut ratatui::DefaultTerminal,
    handle: &Handle,
    watch: &mut watch::Receiver<Arc<Snapshot>>,
    solver: &std::thread::JoinHandle<Finished>,
    web: Option<String>,
) -> std::io::Result<()> {
    let mut app = App::new(watch.borrow_and_update().clone());
    app.web = web;
    let mut dirty = true;
    let mut last_draw = Instant::now() - Duration::from_secs(1);
    let input = Input::start()?;
    loop {
        if watch.has_changed().unwrap_or(false) {
            app.snap = watch.borrow_and_update().clone();
            dirty = true;
        }
        if dirty && last_draw.elapsed() >= Duration::from_millis(50) {
            terminal.draw(|f| draw(f, &app))?;
            last_draw = Instant::now();
            dirty = false;
        }
        // The solver thread ends on quit (also after the end of a run, whose
        // final state it keeps on show until then), on a signal (SIGHUP when
        // the terminal closes, SIGTERM or SIGINT from outside), on a quit
        // from the web page, or when it could not build the run: leave.
        if solver.is_finished() {
            return Ok(());
        }
        let Some(ev) = input.next(Duration::from_millis(50))? else {
            continue;
        };
        match ev {
            Event::Key(key) => {
                let Some(action) = action_for(key, app.selected) else {
                    continue;
                };
                dirty = true;
                if action == Action::Quit {
                    if solver.is_finished() {
                        return Ok(());
                    }
                    app.notice = Some(if app.snap.status.ended() {
                        "leaving...".into()
                    } else {
                        "stopping: writing the outputs...".into()
                    });
                    if !handle.send(Command::Quit) {
                        return Ok(());
                    }
                    continue;
                }
                if let Some(cmd) = app.handle(action)
                    && !handle.send(cmd)
                {
                    app.notice = Some("the solver has ended; q leaves".into());
                }
            }
            Event::Resize(..) => dirty = true,
            _ => {}
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::steer::{IndicatorView, PatchBox};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;

    fn snap() -> Snapshot {
        let mut s = Snapshot::starting("Aluminium bar");
        s.status = RunStatus::Running;
        s.t = 12.5;
        s.t_end = 30.0;
        s.cycle = 217;
        s.dt = 5.5e-3;
        s.adaptive = true;
        s.amr = true;
        s.indicators = vec![
            IndicatorView {
                field: "internal_energy",
                threshold: 0.02,
                level_factor: 1.0,
            },
            IndicatorView {
                field: "eps_p",
                threshold: 0.1,
                level_factor: 1.0,
            },
        ];
        s.cells_per_level = vec![48, 252, 1836];
        s.patches_per_level = vec![1, 2, 3];
        s.base_cells = [4, 12];
        s.ratio = 3;
        // Level 0 everywhere; level 1 over the bottom half; level 2 over the
        // bottom sixth (in its own index space).
        s.boxes = vec![
            PatchBox {
                level: 0,
                lo: [0, 0],
                hi: [3, 11],
                rank: 0,
            },
            PatchBox {
                level: 1,
                lo: [0, 0],
                hi: [11, 17],
                rank: 0,
            },
            PatchBox {
                level: 2,
                lo: [0, 0],
                hi: [35, 17],
                rank: 0,
            },
        ];
        s.energy_error = 1.25e-3;
        s.grind_ns = 238.7;
        s.amr_overhead = 0.076;
        s.failed_cells = Some(42);
        s.fragments = Some(3);
        s
    }

    fn render(app: &App, w: u16, h: u16) -> Vec<String> {
        let mut t = Terminal::new(TestBackend::new(w, h)).expect("test backend");
        t.draw(|f| draw(f, app)).expect("draw");
        let buf = t.backend().buffer().clone();
        (0..h)
            .map(|y| {
                (0..w)
                    .map(|x| buf.cell((x, y)).map_or(" ", |c| c.symbol()).to_string())
                    .collect()
            })
            .collect()
    }

    fn key(c: KeyCode) -> KeyEvent {
        KeyEvent::new(c, KeyModifiers::NONE)
    }

    #[test]
    fn status_panel_shows_the_run() {
        let mut app = App::new(Arc::new(snap()));
        app.web = Some("web http://127.0.0.1:8080/".into());
        let screen = render(&app, 110, 34).join("\n");
        for want in [
            "running",
            "cycle    217",
            "1.25000e1 us",
            "5.5000e-3 us",
            "levels   3  (AMR regrid on)",
            "patches  6 (1 / 2 / 3)",
            "cells    2136 (48 / 252 / 1836)",
            "energy error  1.250e-3",
            "grind    238.7 ns/cell-cycle",
            "AMR overhead  7.6%",
            "n/a (no ALE)",
            "failed cells  42   fragments  3",
            "> 0: internal_energy",
            "2.0000e-2",
            "1: eps_p",
            "total energy",
            "dt (us)",
            "web http://127.0.0.1:8080/",
        ] {
            assert!(screen.contains(want), "missing {want:?} in\n{screen}");
        }
        assert!(!screen.contains("keys"), "help hidden by default");
    }

    #[test]
    fn patch_map_draws_the_finest_level_over_the_domain() {
        let s = snap();
        let map = PatchMap::new(&s);
        assert_eq!(map.level_at(2.0, 11.5), Some(0));
        assert_eq!(map.level_at(3.9, 4.0), Some(1));
        assert_eq!(map.level_at(0.1, 1.9), Some(2));
        assert_eq!(map.level_at(4.1, 1.0), None);
        // Drawn: bottom rows finest, top rows base; nothing outside the domain.
        let area = Rect::new(0, 0, 12, 12);
        let mut buf = Buffer::empty(area);
        PatchMap::new(&s).render(area, &mut buf);
        let row = |y: u16| -> String {
            (0..12)
                .map(|x| buf.cell((x, y)).map_or(" ", |c| c.symbol()).to_string())
                .collect()
        };
        // 4x12 cells into 12x12 chars: one char is half a cell wide and one
        // cell tall (characters are twice as tall as wide): 8 columns drawn.
        assert_eq!(row(0), "········    ");
        assert_eq!(row(5), "········    ");
        assert_eq!(row(6), "░░░░░░░░    ");
        assert_eq!(row(9), "░░░░░░░░    ");
        assert_eq!(row(10), "▒▒▒▒▒▒▒▒    ");
        assert_eq!(row(11), "▒▒▒▒▒▒▒▒    ");
        assert_eq!(buf.cell((0, 10)).map(|c| c.fg), Some(level_colour(2)));
        assert_eq!(buf.cell((0, 0)).map(|c| c.fg), Some(level_colour(0)));
    }

    #[test]
    fn help_overlay_lists_every_key() {
        let mut app = App::new(Arc::new(snap()));
        assert_eq!(app.handle(Action::ToggleHelp), None);
        let screen = render(&app, 110, 34).join("\n");
        assert!(screen.contains("keys"));
        for (k, d) in KEYS {
            assert!(screen.contains(d), "help lacks {k}: {d}\n{screen}");
        }
        app.handle(Action::CloseHelp);
        assert!(
            !render(&app, 110, 34)
                .join("\n")
                .contains("write a checkpoint now")
        );
    }

    #[test]
    fn keys_map_to_the_contract_commands() {
        let a = |c| action_for(key(c), 1);
        assert_eq!(
            a(KeyCode::Char(' ')),
            Some(Action::Send(Command::TogglePause))
        );
        assert_eq!(a(KeyCode::Char('s')), Some(Action::Send(Command::Step)));
        assert_eq!(
            a(KeyCode::Char('+')),
            Some(Action::Send(Command::ScaleThreshold {
                index: 1,
                factor: 1.1
            }))
        );
        assert_eq!(
            a(KeyCode::Char('-')),
            Some(Action::Send(Command::ScaleThreshold {
                index: 1,
                factor: 0.9
            }))
        );
        assert_eq!(a(KeyCode::Tab), Some(Action::SelectNext));
        assert_eq!(
            a(KeyCode::Char('a')),
            Some(Action::Send(Command::ToggleAdvection))
        );
        assert_eq!(
            a(KeyCode::Char('r')),
            Some(Action::Send(Command::ToggleAmr))
        );
        assert_eq!(a(KeyCode::Char('g')), Some(Action::Send(Command::Regrid)));
        assert_eq!(
            a(KeyCode::Char('c')),
            Some(Action::Send(Command::Checkpoint))
        );
        assert_eq!(a(KeyCode::Char('q')), Some(Action::Quit));
        assert_eq!(a(KeyCode::Char('?')), Some(Action::ToggleHelp));
        assert_eq!(a(KeyCode::Char('w')), None);
        assert_eq!(a(KeyCode::Char('v')), Some(Action::CycleView));
        assert_eq!(a(KeyCode::Char('z')), Some(Action::Zoom(1.5)));
        assert_eq!(a(KeyCode::Char('x')), Some(Action::Zoom(1.0 / 1.5)));
        assert_eq!(a(KeyCode::Char('0')), Some(Action::ResetView));
        assert_eq!(a(KeyCode::Char('t')), Some(Action::ToggleTags));
        assert_eq!(a(KeyCode::Left), Some(Action::Cursor(-1, 0)));
        assert_eq!(a(KeyCode::Up), Some(Action::Cursor(0, 2)));
        assert_eq!(
            action_for(KeyEvent::new(KeyCode::Down, KeyModifiers::SHIFT), 0),
            Some(Action::Cursor(0, -16))
        );
        assert_eq!(
            action_for(KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL), 0),
            Some(Action::Quit)
        );
        let mut release = key(KeyCode::Char('s'));
        release.kind = KeyEventKind::Release;
        assert_eq!(action_for(release, 0), None);
    }

    use crate::fieldmap::{self, colour_map, level_rgb};
    use spall_solver::diagnostics::view::{FieldView, ViewCell};

    /// Two unit cells side by side: the left at εp 0, the right at εp 1,
    /// the right one tagged, on levels 0 and 1.
    fn two_cells() -> FieldView {
        let cell = |x0: f32, level: u8, eps: f32, tagged: bool| ViewCell {
            level,
            patch: 0,
            index: [x0 as i64, 0],
            corners: [[x0, 0.0], [x0 + 1.0, 0.0], [x0 + 1.0, 1.0], [x0, 1.0]],
            fields: [2.7, 0.01 * eps, 0.0, eps, 0.5 * eps],
            failed: false,
            tagged,
        };
        FieldView {
            block: 1,
            cells: vec![cell(0.0, 0, 0.0, false), cell(1.0, 1, 1.0, true)],
            indicator: vec![0.01, 0.2],
            indicators: 1,
            outlines: Vec::new(),
            bounds: [[0.0, 0.0], [2.0, 1.0]],
        }
    }

    fn paint_view(view: &FieldView, mode: Mode, w: u16, h: u16, tags: bool) -> Buffer {
        let area = Rect::new(0, 0, w, h);
        let frame = fieldmap::Frame::new(area, view, &Camera::default());
        let px = fieldmap::rasterise(view, &frame, mode, 0, tags);
        let mut buf = Buffer::empty(area);
        fieldmap::paint(&px, &frame, area, None, &mut buf);
        buf
    }

    #[test]
    fn a_known_field_renders_known_colours_in_half_blocks() {
        let v = two_cells();
        // 40 x 10 characters: 40 x 20 square pixels for a 2 x 1 domain.
        let buf = paint_view(&v, Mode::EpsP, 40, 10, false);
        let at = |x: u16, y: u16| buf.cell((x, y)).unwrap().clone();
        let left = at(10, 5);
        assert_eq!(left.symbol(), "▀");
        assert_eq!((left.fg, left.bg), (colour_map(0.0), colour_map(0.0)));
        let right = at(30, 5);
        assert_eq!((right.fg, right.bg), (colour_map(1.0), colour_map(1.0)));
        // By level: the left cell level 0's colour, the right level 1's.
        let buf = paint_view(&v, Mode::Levels, 40, 10, false);
        assert_eq!(buf.cell((10, 5)).unwrap().fg, level_rgb(0));
        assert_eq!(buf.cell((30, 5)).unwrap().fg, level_rgb(1));
        // Tags: a checkerboard on the tagged cell only.
        let buf = paint_view(&v, Mode::EpsP, 40, 10, true);
        let c = buf.cell((30, 5)).unwrap();
        assert!(c.fg == fieldmap::TAG_RGB || c.bg == fieldmap::TAG_RGB);
        assert_ne!(c.fg, c.bg);
        let c = buf.cell((10, 5)).unwrap();
        assert!(c.fg != fieldmap::TAG_RGB && c.bg != fieldmap::TAG_RGB);
    }

    #[test]
    fn the_field_view_keeps_the_aspect_ratio() {
        let mut v = two_cells();
        v.cells.truncate(1);
        v.bounds = [[0.0, 0.0], [1.0, 1.0]];
        // A unit square in a wide panel: as many pixels across as down.
        let buf = paint_view(&v, Mode::Levels, 60, 12, false);
        let filled = |x: u16, y: u16| {
            let c = buf.cell((x, y)).unwrap();
            c.symbol() == "▀"
        };
        let across = (0..60).filter(|&x| filled(x, 6)).count();
        let rows = (0..12).filter(|&y| filled(30, y)).count();
        // Rows hold two pixels each.
        assert!(
            across.abs_diff(2 * rows) <= 1,
            "{across} across, {rows} rows"
        );
        assert!(across >= 22, "the square fills the height: {across}");
        assert!(
            !filled(5, 6) && !filled(55, 6),
            "centred, nothing beside it"
        );
    }

    #[test]
    fn the_cursor_reads_out_its_cell_against_the_threshold() {
        let v = two_cells();
        let ind = |level_factor| IndicatorView {
            field: "eps_p",
            threshold: 0.1,
            level_factor,
        };
        let r = fieldmap::readout(&v, [1.5, 0.5], Some((0, &ind(1.0))));
        for want in [
            "L1 (1, 0)",
            "x 1.5 y 0.5",
            "rho 2.7",
            "eps_p 1",
            "D 0.5",
            "C[0:eps_p] 0.2 > 0.1 tagged",
        ] {
            assert!(r.contains(want), "{want:?} in {r}");
        }
        let r = fieldmap::readout(&v, [0.5, 0.5], Some((0, &ind(1.0))));
        assert!(
            r.contains("L0 (0, 0)") && r.contains("C[0:eps_p] 0.01 <= 0.1"),
            "{r}"
        );
        assert!(!r.contains("tagged"));
        // A level factor of 3: the level-1 cell is measured against 0.3.
        let r = fieldmap::readout(&v, [1.5, 0.5], Some((0, &ind(3.0))));
        assert!(r.contains("C[0:eps_p] 0.2 <= 0.3"), "{r}");
        assert!(fieldmap::readout(&v, [5.0, 0.5], None).contains("no cell here"));
        // The cursor moves in the frame's pixels and the window follows it.
        let area = Rect::new(0, 0, 40, 10);
        let mut cam = Camera::default();
        let f = fieldmap::Frame::new(area, &v, &cam);
        cam.move_cursor(&f, 0.0, 0.0);
        assert_eq!(cam.cursor, Some(f.centre()));
        cam.move_cursor(&f, 100.0, 0.0);
        let f2 = fieldmap::Frame::new(area, &v, &cam);
        assert!(
            f2.pixel_of(cam.cursor.unwrap()).is_some(),
            "panned to the cursor"
        );
        cam.zoom_by(&f2, 2.0);
        let f3 = fieldmap::Frame::new(area, &v, &cam);
        assert!((f3.scale - f2.scale / 2.0).abs() < 1e-12);
        assert!(
            f3.pixel_of(cam.cursor.unwrap()).is_some(),
            "zoomed about the cursor"
        );
        cam.reset();
        assert_eq!(fieldmap::Frame::new(area, &v, &cam), f);
    }

    #[test]
    fn the_map_panel_shows_the_field_view_and_v_cycles_it() {
        let mut s = snap();
        s.view = Some(Arc::new(two_cells()));
        s.status = RunStatus::Completed;
        let mut app = App::new(Arc::new(s));
        let screen = render(&app, 120, 40).join("\n");
        assert!(screen.contains("field view: levels"), "{screen}");
        assert!(
            screen.contains("finished (reached its end time)"),
            "{screen}"
        );
        assert!(screen.contains("q leaves"), "{screen}");
        let names: Vec<String> = (0..6)
            .map(|_| {
                app.handle(Action::CycleView);
                let screen = render(&app, 120, 40).join("\n");
                let at = screen.find("field view: ").expect("title");
                screen[at..].chars().take(30).collect()
            })
            .collect();
        for (got, want) in names.iter().zip([
            "field view: eps_p",
            "field view: damage",
            "field view: pressure",
            "field view: density",
            "field view: indicator 0 (internal",
            "field view: levels",
        ]) {
            assert!(
                got.starts_with(&want[..want.len().min(30)]),
                "{got} / {want}"
            );
        }
        assert_eq!(fieldmap::plain(1.6), "1.6");
        assert_eq!(fieldmap::plain(0.04455), "0.04455");
        assert_eq!(fieldmap::plain(1.25e-7), "1.25e-7");
        assert_eq!(fieldmap::plain(2300.0), "2300");
    }

    #[test]
    fn tab_cycles_the_selected_indicator() {
        let mut app = App::new(Arc::new(snap()));
        assert_eq!(app.selected, 0);
        app.handle(Action::SelectNext);
        assert_eq!(app.selected, 1);
        let screen = render(&app, 110, 34).join("\n");
        assert!(screen.contains("> 1: eps_p"), "{screen}");
        app.handle(Action::SelectNext);
        assert_eq!(app.selected, 0);
    }
}
