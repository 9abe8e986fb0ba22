//! `atoc render --gif`: a test game as one animated GIF (plotters' GIF backend): landmarks, the
//! ball and its target, the groups as edges from initiator to members, and each agent shaded by
//! its attention probability `p` (light: 0, dark: 1), as the live page draws them.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;

use atoc_actor::world::Scene;

/// Edge of the square picture, in pixels.
const PIXELS: u32 = 480;
/// Team hues (as the live page's): blue, red, green, purple.
const HUES: [f64; 4] = [210.0, 0.0, 140.0, 280.0];

/// One drawn step: the bodies, and per team the groups in force and the attention `p`.
pub struct Picture {
    pub scene: Scene,
    /// `[team]` groups as `(initiator, members)`, members in channel order.
    pub groups: Vec<Vec<(usize, Vec<usize>)>>,
    /// `[team]` attention `p` per agent (empty: the method has none).
    pub attention: Vec<Vec<f32>>,
}

/// Writes `pictures` to `path` as a looping GIF, `delay_ms` per picture.
pub fn write_gif(path: &Path, pictures: &[Picture], delay_ms: u32) -> Result<()> {
    let root = BitMapBackend::gif(path, (PIXELS, PIXELS), delay_ms)
        .map_err(|e| anyhow!("creating {}: {e}", path.display()))?
        .into_drawing_area();
    for p in pictures {
        draw(&root, p).map_err(|e| anyhow!("drawing a GIF frame: {e:?}"))?;
        root.present()
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    p: &Picture,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let half = f64::from(p.scene.arena) * 1.15;
    let px = |r: f32| ((f64::from(r) / (2.0 * half) * f64::from(PIXELS)).round() as i32).max(2);
    let at = |x: f32, y: f32| (f64::from(x), f64::from(y));
    let area = root.apply_coord_spec(Cartesian2d::<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >::new(
        -half..half,
        half..-half,
        (0..PIXELS as i32, 0..PIXELS as i32),
    ));
    let grey = RGBColor(127, 140, 141).mix(0.7);
    for d in &p.scene.landmarks {
        area.draw(&Circle::new(at(d.x, d.y), px(d.radius), grey.filled()))?;
    }
    if let Some(b) = &p.scene.ball {
        let orange = RGBColor(211, 84, 0);
        area.draw(&Circle::new(
            (0.0, 0.0),
            px(b.radius),
            orange.stroke_width(1),
        ))?;
        area.draw(&Circle::new(
            at(b.x, b.y),
            px(b.radius),
            orange.mix(0.35).filled(),
        ))?;
    }
    let amber = RGBColor(241, 196, 15);
    for (team, groups) in p.scene.teams.iter().zip(&p.groups) {
        for (initiator, members) in groups {
            let Some(a) = team.positions.get(*initiator) else {
                continue;
            };
            for b in members
                .iter()
                .skip(1)
                .filter_map(|&m| team.positions.get(m))
            {
                let line = vec![at(a[0], a[1]), at(b[0], b[1])];
                area.draw(&PathElement::new(line, amber.stroke_width(2)))?;
            }
        }
    }
    for (t, team) in p.scene.teams.iter().enumerate() {
        let hue = HUES[t % HUES.len()] / 360.0;
        let initiators: Vec<usize> = p.groups[t].iter().map(|g| g.0).collect();
        for (i, pos) in team.positions.iter().enumerate() {
            let prob = p.attention[t].get(i).copied().unwrap_or(0.5);
            let fill = HSLColor(hue, 0.7, 0.88 - 0.58 * f64::from(prob));
            let ring = if initiators.contains(&i) {
                BLACK.stroke_width(2)
            } else {
                HSLColor(hue, 0.6, 0.35).stroke_width(1)
            };
            area.draw(&Circle::new(
                at(pos[0], pos[1]),
                px(team.radius),
                fill.filled(),
            ))?;
            area.draw(&Circle::new(at(pos[0], pos[1]), px(team.radius), ring))?;
        }
    }
    Ok(())
}
