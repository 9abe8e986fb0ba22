//! SVG drawing of a world state: agents coloured by team, landmarks, optional
//! communication-group edges, and whatever a scenario adds (pushball: the ball and its target).

use std::fmt::Write;

use crate::physics::V2;
use crate::state::State;

/// Fill colour per team (navigation/pushball agents, predators), then prey.
const TEAM_COLOURS: [&str; 4] = ["#3973ac", "#c0392b", "#27ae60", "#8e44ad"];
const LANDMARK_COLOUR: &str = "#7f8c8d";
const EDGE_COLOUR: &str = "#f1c40f";
/// Extra view space around the arena, as a fraction of its half-width.
const VIEW_MARGIN: f32 = 0.15;
const PIXELS: u32 = 800;

/// A standalone SVG document (y up) being drawn. Writing to a `String` cannot fail, so the
/// `fmt::Result`s are dropped.
pub(crate) struct Canvas {
    s: String,
}

impl Canvas {
    /// An empty white view of `[-arena, arena]^2` plus a margin.
    pub(crate) fn new(arena: f32) -> Self {
        let half = arena * (1.0 + VIEW_MARGIN);
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{PIXELS}" height="{PIXELS}" viewBox="{} {} {} {}">"#,
            -half,
            -half,
            2.0 * half,
            2.0 * half
        );
        let _ = writeln!(
            s,
            r##"<rect x="{}" y="{}" width="{}" height="{}" fill="#ffffff"/>"##,
            -half,
            -half,
            2.0 * half,
            2.0 * half
        );
        let _ = writeln!(s, r#"<g transform="scale(1,-1)">"#);
        Self { s }
    }

    pub(crate) fn finish(mut self) -> String {
        let _ = writeln!(self.s, "</g>\n</svg>");
        self.s
    }

    pub(crate) fn circle(&mut self, p: V2, r: f32, fill: &str, opacity: f32) {
        let _ = writeln!(
            self.s,
            r#"<circle cx="{}" cy="{}" r="{}" fill="{fill}" fill-opacity="{opacity}"/>"#,
            p.x, p.y, r
        );
    }

    /// An unfilled dashed circle, e.g. a target outline.
    pub(crate) fn dashed_circle(&mut self, p: V2, r: f32, stroke: &str, width: f32, dash: f32) {
        let _ = writeln!(
            self.s,
            r#"<circle cx="{}" cy="{}" r="{}" fill="none" stroke="{stroke}" stroke-width="{}" stroke-dasharray="{}"/>"#,
            p.x, p.y, r, width, dash
        );
    }

    pub(crate) fn landmarks(&mut self, state: &State) {
        let lm = state.landmarks();
        for (l, r) in state.pos()[lm.clone()].iter().zip(&state.radius()[lm]) {
            self.circle(*l, *r, LANDMARK_COLOUR, 0.8);
        }
    }

    /// `edges` are `(team, agent a, agent b)`; one naming a missing team or agent is not drawn
    /// and is listed in an XML comment instead.
    pub(crate) fn edges(&mut self, state: &State, edges: &[(usize, usize, usize)]) {
        let width = state.team_radii().iter().cloned().fold(0.0, f32::max) * 0.4;
        let pos = state.pos();
        for &(team, a, b) in edges {
            let ends = state
                .team_ranges()
                .get(team)
                .filter(|r| a < r.len() && b < r.len())
                .map(|r| (pos[r.start + a], pos[r.start + b]));
            let _ = match ends {
                Some((pa, pb)) => writeln!(
                    self.s,
                    r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="{EDGE_COLOUR}" stroke-width="{width}"/>"#,
                    pa.x, pa.y, pb.x, pb.y
                ),
                None => writeln!(
                    self.s,
                    "<!-- edge ({team}, {a}, {b}) names no agent: not drawn -->"
                ),
            };
        }
    }

    pub(crate) fn agents(&mut self, state: &State) {
        for (team, range) in state.team_ranges().iter().enumerate() {
            let colour = TEAM_COLOURS[team % TEAM_COLOURS.len()];
            let r = state.team_radii()[team];
            for p in &state.pos()[range.clone()] {
                self.circle(*p, r, colour, 1.0);
            }
        }
    }
}
