//! A world's bodies as plain numbers (positions and radii), for drawing outside this crate: the
//! live view of a training run (`atoc watch`) draws what an actor sends of it.

use crate::state::State;

/// A disc: a landmark or the ball.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    pub x: f32,
    pub y: f32,
    pub radius: f32,
}

/// One team's agents.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneTeam {
    pub name: String,
    /// Every agent of a team has this radius.
    pub radius: f32,
    /// `[x, y]` per agent, in the team's agent order.
    pub positions: Vec<[f32; 2]>,
}

/// Everything drawable in one env at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Half-width of the arena the scenario spawns in (`[-arena, arena]^2`).
    pub arena: f32,
    pub teams: Vec<SceneTeam>,
    pub landmarks: Vec<Disc>,
    /// Pushball only; its target is the origin.
    pub ball: Option<Disc>,
}

impl Scene {
    pub(crate) fn of(state: &State, arena: f32, team_names: &[String]) -> Self {
        let pos = state.pos();
        let radius = state.radius();
        let disc = |i: usize| Disc {
            x: pos[i].x,
            y: pos[i].y,
            radius: radius[i],
        };
        let teams = state
            .team_ranges()
            .iter()
            .zip(state.team_radii())
            .zip(team_names)
            .map(|((range, &r), name)| SceneTeam {
                name: name.clone(),
                radius: r,
                positions: pos[range.clone()].iter().map(|p| [p.x, p.y]).collect(),
            })
            .collect();
        Scene {
            arena,
            teams,
            landmarks: state.landmarks().map(disc).collect(),
            ball: state.ball().map(disc),
        }
    }
}
