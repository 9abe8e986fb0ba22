//! SVG drawing of a world state: agents coloured by team, landmarks, the ball and its target,
//! and optional communication-group edges.

use std::fmt::Write;

use crate::physics::V2;
use crate::world::World;

/// Fill colour per team (navigation/pushball agents, predators), then prey.
const TEAM_COLOURS: [&str; 4] = ["#3973ac", "#c0392b", "#27ae60", "#8e44ad"];
const LANDMARK_COLOUR: &str = "#7f8c8d";
const BALL_COLOUR: &str = "#e67e22";
const EDGE_COLOUR: &str = "#f1c40f";
/// Extra view space around the arena, as a fraction of its half-width.
const VIEW_MARGIN: f32 = 0.15;
const PIXELS: u32 = 800;

impl World {
    /// The current state as a standalone SVG document (y up). `edges` are
    /// `(team, agent a, agent b)`; an edge naming a missing team or agent is not drawn and is
    /// listed in an XML comment instead.
    pub fn svg(&self, edges: &[(usize, usize, usize)]) -> String {
        let half = self.view_half_width() * (1.0 + VIEW_MARGIN);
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
        self.draw_static(&mut s);
        self.draw_edges(&mut s, edges);
        for team in 0..self.teams.len() {
            let colour = TEAM_COLOURS[team % TEAM_COLOURS.len()];
            let r = self.team_radius[team];
            for p in self.agent_positions(team) {
                circle(&mut s, *p, r, colour, 1.0);
            }
        }
        let _ = writeln!(s, "</g>\n</svg>");
        s
    }

    fn view_half_width(&self) -> f32 {
        use crate::config::ScenarioConfig as S;
        match &self.cfg {
            S::Navigation(c) => c.arena,
            S::Pushball(c) => c.arena,
            S::PredatorPrey(c) => c.arena,
        }
    }

    fn draw_static(&self, s: &mut String) {
        for (l, r) in self
            .landmark_positions()
            .iter()
            .zip(&self.bodies.radius[self.landmarks.clone()])
        {
            circle(s, *l, *r, LANDMARK_COLOUR, 0.8);
        }
        if let Some((ball, _)) = self.ball() {
            let r = self.bodies.radius[self.obstacles.start];
            let _ = writeln!(
                s,
                r#"<circle cx="0" cy="0" r="{}" fill="none" stroke="{BALL_COLOUR}" stroke-width="{}" stroke-dasharray="0.05"/>"#,
                r,
                r * 0.05
            );
            circle(s, ball, r, BALL_COLOUR, 0.9);
        }
    }

    fn draw_edges(&self, s: &mut String, edges: &[(usize, usize, usize)]) {
        let width = self.team_radius.iter().cloned().fold(0.0, f32::max) * 0.4;
        for &(team, a, b) in edges {
            let ends = self
                .team_range
                .get(team)
                .filter(|r| a < r.len() && b < r.len())
                .map(|r| (self.bodies.pos[r.start + a], self.bodies.pos[r.start + b]));
            match ends {
                Some((pa, pb)) => {
                    let _ = writeln!(
                        s,
                        r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="{EDGE_COLOUR}" stroke-width="{width}"/>"#,
                        pa.x, pa.y, pb.x, pb.y
                    );
                }
                None => {
                    let _ = writeln!(
                        s,
                        "<!-- edge ({team}, {a}, {b}) names no agent: not drawn -->"
                    );
                }
            }
        }
    }
}

fn circle(s: &mut String, p: V2, r: f32, fill: &str, opacity: f32) {
    let _ = writeln!(
        s,
        r#"<circle cx="{}" cy="{}" r="{}" fill="{fill}" fill-opacity="{opacity}"/>"#,
        p.x, p.y, r
    );
}
