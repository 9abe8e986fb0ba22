//! Scripted reference policies ("ceilings"): hand-written controllers that read the full world
//! state, so an evaluation table can show what each task allows in this physics beside the
//! floors (still, random) and the learnt policies. They are references, not agents: they see
//! global state no observation holds.
//!
//! - navigation: greedy assignment of agents to landmarks (nearest free pair first, recomputed
//!   every step), each agent driven onto its landmark by a PD controller that stops on it;
//!   agents of landmarks closer than an agent's diameter stop side by side, not touching; in the
//!   compass variant the blind agents run flat out along the bearing (the action corner nearest
//!   to it).
//! - pushball: agents go round the ball to its far side (away from the origin) and push it
//!   towards the origin through contact, easing off as it arrives.
//! - predator_prey: each predator chases the nearest prey; each prey flees the nearest predator
//!   and turns back from the arena's edge before the boundary penalty starts.
//!
//! [`actions`] gives every team's actions for a [`VecWorld`] in the layout `VecWorld::step`
//! takes; [`env_actions`] does the same for one [`World`].

use crate::config::{NavigationConfig, PredatorPreyConfig, PushballConfig, ScenarioConfig};
use crate::physics::{PhysicsConfig, V2};
use crate::{VecWorld, World};

/// Navigation: steps over which the PD controller closes the gap to the landmark (2: half the
/// gap per step once unsaturated, no overshoot in the damped MPE integrator; 1, 1.5 and 3 gave
/// the same 100 % occupied and mean rewards within 0.01 over 30 episodes).
const NAV_TAU: f32 = 2.0;
/// Navigation: agents on near landmarks sit this factor beyond touching (centre distance
/// `2 r * NAV_SPREAD_GAP`) ...
const NAV_SPREAD_GAP: f32 = 1.1;
/// ... staying within this fraction of `occupy_radius` of their landmark ...
const NAV_SPREAD_KEEP: f32 = 0.9;
/// ... found by this many rounds of pairwise relaxation at most.
const NAV_SPREAD_ITERS: usize = 10;
/// Pushball: an agent within this angle of the ball's far-side axis pushes; beyond it, it goes
/// round the ball first.
const PUSH_ANGLE_DEG: f32 = 50.0;
/// Pushball: weight of the sideways correction that keeps a pushing agent near the axis (a push
/// straight at the target would slide it round the ball's surface, away from the axis). Kept
/// small: over 30 episodes 0.5 scores 0.51, 0 scores 0.51, 2 scores 0.46 and 4 scores 0.40 — a
/// strong pull bunches the pushers onto the axis, where fewer of them fit against the ball.
const AXIS_GAIN: f32 = 0.5;
/// Pushball: clearance, in agent radii, of the circle agents go round the ball on.
const ORBIT_CLEARANCE: f32 = 2.0;
/// Pushball: how far (radians) round the ball the next waypoint lies.
const ORBIT_STEP: f32 = 0.8;
/// Pushball: within this distance of the origin the push scales down with the ball's
/// distance, so its momentum (decaying by the damping) does not carry it through the target
/// (0.25 ends 0.05 from it on average; 0.5 eases off too early, 0.1 overshoots).
const PUSH_EASE: f32 = 0.25;
/// Predator–prey: a prey starts turning back at this fraction of the arena half-width, before
/// the boundary penalty starts at 0.9.
const PREY_WALL: f32 = 0.8;
/// Predator–prey: weight of the wall term per unit of fraction beyond `PREY_WALL`.
const PREY_WALL_GAIN: f32 = 20.0;

/// Scripted actions for every env of `world`, in the layout `VecWorld::step` takes:
/// `actions[team]` holds `n_envs * n_agents * 2` f32, env-major, then agent, then `[x, y]`,
/// every value in `[-1, 1]`.
pub fn actions(world: &VecWorld) -> Vec<Vec<f32>> {
    let n = world.n_envs();
    let mut out: Vec<Vec<f32>> = world
        .teams()
        .iter()
        .map(|t| Vec::with_capacity(n * t.n_agents * t.act_dim))
        .collect();
    for e in 0..n {
        for (dst, team) in out.iter_mut().zip(env_actions(world.env(e))) {
            dst.extend(team);
        }
    }
    out
}

/// Scripted actions for one env: `[team]`, `n_agents * 2` f32 each, agent-major `[x, y]`.
pub fn env_actions(world: &World) -> Vec<Vec<f32>> {
    match world.config() {
        ScenarioConfig::Navigation(c) => vec![navigation(c, world)],
        ScenarioConfig::Pushball(c) => vec![pushball(c, world)],
        ScenarioConfig::PredatorPrey(c) => predator_prey(c, world),
    }
}

/// How an action moves one agent in the MPE integrator:
/// `v' = (1 - damping) v + (accel / mass) a dt`, `p' = p + v' dt`.
#[derive(Debug, Clone, Copy)]
struct Motor {
    keep: f32,
    gain: f32,
    dt: f32,
}

impl Motor {
    fn new(phys: &PhysicsConfig, accel: f32, mass: f32) -> Self {
        Self {
            keep: 1.0 - phys.damping,
            gain: accel / mass * phys.dt,
            dt: phys.dt,
        }
    }

    /// The action (in `[-1, 1]^2`, direction kept) that brings the next velocity closest to
    /// `want`: the integrator solved for `a`.
    fn track(&self, v: V2, want: V2) -> V2 {
        if self.gain <= 0.0 {
            return V2::zeros();
        }
        fit((want - v * self.keep) / self.gain)
    }

    /// PD control onto `target`: ask for the velocity that closes `1/tau` of the gap in one
    /// step. Unrolled, `a = kp (target - p) - kd v` with `kp = 1/(gain dt tau)` and
    /// `kd = keep/gain`: the derivative term cancels the carried velocity, so the agent stops on
    /// the target instead of orbiting or overshooting it.
    fn hold(&self, p: V2, v: V2, target: V2, tau: f32) -> V2 {
        self.track(v, (target - p) / (self.dt * tau))
    }
}

/// Scales `a` into `[-1, 1]^2` keeping its direction (the world clips each axis, which would
/// bend a saturated command).
fn fit(a: V2) -> V2 {
    let m = a.x.abs().max(a.y.abs());
    if m > 1.0 { a / m } else { a }
}

/// The strongest action along `dir` (a corner-to-edge point of the unit square).
fn full(dir: V2) -> V2 {
    let m = dir.x.abs().max(dir.y.abs());
    if m > 0.0 { dir / m } else { V2::zeros() }
}

/// The action with the most speed along the unit `u`: each axis flat out at `u`'s sign (the
/// square's corner, `|ux| + |uy|` along `u`, beats `u` scaled to the edge), an axis that `u`
/// does not move along at rest.
fn along(u: V2) -> V2 {
    u.map(|x| if x == 0.0 { 0.0 } else { x.signum() })
}

/// `v / |v|`, or zero for a zero vector.
fn unit(v: V2) -> V2 {
    let n = v.norm();
    if n > 0.0 { v / n } else { V2::zeros() }
}

fn flatten(actions: impl Iterator<Item = V2>) -> Vec<f32> {
    actions.flat_map(|a| [a.x, a.y]).collect()
}

// ---------------------------------------------------------------------------------------------
// Navigation

/// Each agent PD-steers onto the landmark the greedy assignment gives it; an agent left without
/// one (more agents than landmarks) brakes where it is. In the compass variant the blind agents
/// run flat out along the bearing instead ([`along`]), and the scouts share the landmarks among
/// themselves.
fn navigation(c: &NavigationConfig, w: &World) -> Vec<f32> {
    let motor = Motor::new(&c.physics, c.accel, c.agent_mass);
    let (pos, vel) = (w.agent_positions(0), w.agent_velocities(0));
    let steered = match w.compass() {
        Some(_) => c.n_agents - c.blind_agents,
        None => c.n_agents,
    };
    let (pos, vel) = (&pos[..steered], &vel[..steered]);
    let goal = greedy_assignment(pos, w.landmark_positions());
    let mut target: Vec<V2> = goal.iter().zip(pos).map(|(g, &p)| g.unwrap_or(p)).collect();
    spread(&mut target, &goal, c);
    let steer = pos
        .iter()
        .zip(vel)
        .zip(&target)
        .map(|((&p, &v), &t)| motor.hold(p, v, t, NAV_TAU));
    let run = w.compass().map(along).into_iter().cycle();
    flatten(steer.chain(run.take(c.n_agents - steered)))
}

/// Moves apart the targets of landmarks closer than an agent's diameter, so the agents on them
/// would not touch, each target staying within `NAV_SPREAD_KEEP` of the occupy radius of its
/// landmark (so the landmark still counts as occupied):
/// without it, two agents on near landmarks push each other off and come back every few steps,
/// a contact onset (and a collision penalty) each time.
fn spread(target: &mut [V2], goal: &[Option<V2>], c: &NavigationConfig) {
    let want = 2.0 * c.agent_radius * NAV_SPREAD_GAP;
    let reach = c.occupy_radius * NAV_SPREAD_KEEP;
    for _ in 0..NAV_SPREAD_ITERS {
        let mut moved = false;
        for i in 0..target.len() {
            for j in i + 1..target.len() {
                let (Some(li), Some(lj)) = (goal[i], goal[j]) else {
                    continue;
                };
                let d = target[i] - target[j];
                let dist = d.norm();
                if dist >= want {
                    continue;
                }
                let dir = if dist > 0.0 {
                    d / dist
                } else {
                    V2::new(1.0, 0.0)
                };
                let shift = dir * ((want - dist) / 2.0);
                target[i] = clamp_near(target[i] + shift, li, reach);
                target[j] = clamp_near(target[j] - shift, lj, reach);
                moved = true;
            }
        }
        if !moved {
            break;
        }
    }
}

/// `p`, pulled back to within `reach` of `centre`.
fn clamp_near(p: V2, centre: V2, reach: f32) -> V2 {
    let d = p - centre;
    let n = d.norm();
    if n > reach {
        centre + d * (reach / n)
    } else {
        p
    }
}

/// Agent `i`'s landmark: pairs are taken nearest first, each agent and landmark at most once.
/// Greedy rather than Hungarian: at full speed an agent covers 0.2 a step, so even the longest
/// leftover pair of a greedy match (at most the arena's diagonal, 2.8) is reached in about 15 of
/// the episode's 50 steps — the total distance Hungarian saves buys no extra landmark (greedy
/// occupies 100 % in every test episode at N = L = 50) — and greedy is a sort, not an O(n^3)
/// solver. It is recomputed each step, so the script keeps no memory between steps; the cost is
/// a sort of N·L pairs per env and step (about 1e6 at N = L = 1000).
fn greedy_assignment(agents: &[V2], landmarks: &[V2]) -> Vec<Option<V2>> {
    let mut pairs: Vec<(f32, u32, u32)> = Vec::with_capacity(agents.len() * landmarks.len());
    for (i, a) in agents.iter().enumerate() {
        for (l, m) in landmarks.iter().enumerate() {
            pairs.push(((a - m).norm_squared(), i as u32, l as u32));
        }
    }
    pairs.sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    let mut goal = vec![None; agents.len()];
    let mut taken = vec![false; landmarks.len()];
    let mut left = agents.len().min(landmarks.len());
    for (_, i, l) in pairs {
        if left == 0 {
            break;
        }
        let (i, l) = (i as usize, l as usize);
        if goal[i].is_none() && !taken[l] {
            goal[i] = Some(landmarks[l]);
            taken[l] = true;
            left -= 1;
        }
    }
    goal
}

// ---------------------------------------------------------------------------------------------
// Pushball

/// Every agent either pushes (it is on the ball's far side) or goes round the ball to get there.
fn pushball(c: &PushballConfig, w: &World) -> Vec<f32> {
    let motor = Motor::new(&c.physics, c.accel, c.agent_mass);
    let (ball, _) = w.ball().expect("pushball has a ball");
    // The far side: from the origin through the ball (any side when it is on the target).
    let away = if ball.norm() > 0.0 {
        unit(ball)
    } else {
        V2::new(1.0, 0.0)
    };
    let ease = (ball.norm() / PUSH_EASE).min(1.0);
    let geo = BallGeometry {
        centre: ball,
        away,
        orbit: c.ball_radius + c.agent_radius * (1.0 + ORBIT_CLEARANCE),
        push_cos: PUSH_ANGLE_DEG.to_radians().cos(),
    };
    let (pos, vel) = (w.agent_positions(0), w.agent_velocities(0));
    let act = pos.iter().zip(vel).map(|(&p, &v)| {
        let n = unit(p - geo.centre);
        if n.dot(&geo.away) >= geo.push_cos {
            push(n, geo.away) * ease
        } else {
            motor.hold(p, v, geo.waypoint(n), 1.0)
        }
    });
    flatten(act)
}

/// Where the ball is and which side of it the pushers belong on.
struct BallGeometry {
    centre: V2,
    /// Unit vector from the origin through the ball: the pushing side.
    away: V2,
    /// Radius of the circle agents go round on, clear of the ball.
    orbit: f32,
    /// Cosine of `PUSH_ANGLE_DEG`.
    push_cos: f32,
}

impl BallGeometry {
    /// The next point on the orbit from direction `n` (ball to agent) towards the far side,
    /// `ORBIT_STEP` radians on (or the far-side point itself when nearer).
    fn waypoint(&self, n: V2) -> V2 {
        let (cos, sin) = (n.dot(&self.away), cross(n, self.away));
        let angle = sin.atan2(cos); // signed angle from n to away
        let turn = angle.clamp(-ORBIT_STEP, ORBIT_STEP);
        let dir = rotate(if n == V2::zeros() { self.away } else { n }, turn);
        self.centre + dir * self.orbit
    }
}

/// A pushing agent at direction `n` from the ball's centre: full force into the centre (the
/// only force a frictionless contact passes on), plus a sideways term back towards the axis
/// `away`, so pushers gather behind the ball rather than slide round it.
fn push(n: V2, away: V2) -> V2 {
    let to_axis = away - n * n.dot(&away);
    full(-n + to_axis * AXIS_GAIN)
}

/// The z component of `a × b`.
fn cross(a: V2, b: V2) -> f32 {
    a.x * b.y - a.y * b.x
}

fn rotate(v: V2, angle: f32) -> V2 {
    let (s, c) = angle.sin_cos();
    V2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

// ---------------------------------------------------------------------------------------------
// Predator–prey

/// `[predators, prey]`: predators run at the nearest prey, prey run from the nearest predator.
fn predator_prey(c: &PredatorPreyConfig, w: &World) -> Vec<Vec<f32>> {
    let (pred, prey) = (w.agent_positions(0), w.agent_positions(1));
    let chase = pred.iter().map(|&p| match nearest(p, prey) {
        Some(q) => full(q - p),
        None => V2::zeros(),
    });
    let flee = prey.iter().map(|&q| {
        let from = nearest(q, pred).map_or(V2::zeros(), |p| unit(q - p));
        full(from + wall_push(q, c.arena))
    });
    vec![flatten(chase), flatten(flee)]
}

/// The position in `others` nearest `p` (lowest index on ties), if any.
fn nearest(p: V2, others: &[V2]) -> Option<V2> {
    others
        .iter()
        .copied()
        .min_by(|a, b| (a - p).norm_squared().total_cmp(&(b - p).norm_squared()))
}

/// Per axis, a push back towards the centre once a prey is past `PREY_WALL` of the half-width
/// `arena`, growing with the overshoot: it turns before the boundary penalty begins.
fn wall_push(q: V2, arena: f32) -> V2 {
    let axis = |x: f32| {
        let over = x.abs() / arena - PREY_WALL;
        if over > 0.0 {
            -x.signum() * over * PREY_WALL_GAIN
        } else {
            0.0
        }
    };
    V2::new(axis(q.x), axis(q.y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_keeps_direction_and_bounds() {
        let a = fit(V2::new(4.0, -2.0));
        assert_eq!(a, V2::new(1.0, -0.5));
        assert_eq!(fit(V2::new(0.3, 0.2)), V2::new(0.3, 0.2));
        assert_eq!(full(V2::new(0.1, 0.05)), V2::new(1.0, 0.5));
    }

    #[test]
    fn greedy_takes_the_nearest_pair_first_and_every_landmark_once() {
        let agents = [V2::new(0.0, 0.0), V2::new(0.1, 0.0), V2::new(5.0, 5.0)];
        let landmarks = [V2::new(0.05, 0.0), V2::new(1.0, 0.0)];
        let g = greedy_assignment(&agents, &landmarks);
        // Agent 0 and 1 tie for landmark 0; the lower index wins, agent 1 takes the other.
        assert_eq!(g, vec![Some(landmarks[0]), Some(landmarks[1]), None]);
    }

    #[test]
    fn the_pd_controller_stops_on_its_target() {
        let m = Motor::new(&PhysicsConfig::default(), 5.0, 1.0);
        let (mut p, mut v) = (V2::new(-1.0, 0.7), V2::new(0.0, 0.0));
        let target = V2::new(0.6, -0.4);
        for _ in 0..40 {
            let a = m.hold(p, v, target, NAV_TAU);
            v = v * m.keep + a * m.gain;
            p += v * m.dt;
        }
        assert!((p - target).norm() < 1e-3, "ended at {p:?}");
        assert!(v.norm() < 1e-2, "still moving at {v:?}");
    }

    #[test]
    fn waypoints_lead_round_the_ball_to_its_far_side() {
        let geo = BallGeometry {
            centre: V2::new(2.0, 0.0),
            away: V2::new(1.0, 0.0),
            orbit: 1.0,
            push_cos: 0.5,
        };
        // An agent on the near side (towards the origin) is sent round, not through.
        let w = geo.waypoint(V2::new(-1.0, 0.0));
        assert!(((w - geo.centre).norm() - 1.0).abs() < 1e-5);
        assert!(
            w.x < geo.centre.x,
            "first waypoint still on the near half: {w:?}"
        );
        // Near the axis the waypoint is the far-side point itself.
        let w = geo.waypoint(unit(V2::new(1.0, 0.3)));
        assert!((w - V2::new(3.0, 0.0)).norm() < 1e-5, "{w:?}");
    }
}
