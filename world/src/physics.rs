//! MPE particle physics (openai `multiagent/core.py`): soft contacts and damped integration.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::check::{Check, ConfigError};

pub(crate) type V2 = Vector2<f32>;

/// The MPE integration constants (openai `multiagent/core.py`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Time step, 0.1.
    pub dt: f32,
    /// Velocity damping per step, 0.25: `v <- v (1 - damping) + F/m dt`.
    pub damping: f32,
    /// Soft contact stiffness, 100.
    pub contact_force: f32,
    /// Soft contact margin `k`, 1e-3.
    pub contact_margin: f32,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            dt: 0.1,
            damping: 0.25,
            contact_force: 100.0,
            contact_margin: 1e-3,
        }
    }
}

impl PhysicsConfig {
    /// Checks every field; `scope` is the scenario name that prefixes the field in errors.
    pub(crate) fn validate(&self, scope: &str) -> Result<(), ConfigError> {
        let c = Check { scope };
        c.positive("physics.dt", self.dt)?;
        if !(self.damping.is_finite() && (0.0..1.0).contains(&self.damping)) {
            return Err(c.err("physics.damping", self.damping, "finite and in [0, 1)"));
        }
        c.non_negative("physics.contact_force", self.contact_force)?;
        c.positive("physics.contact_margin", self.contact_margin)
    }
}

/// Pairs farther apart than `r_a + r_b + CUTOFF_MARGINS * contact_margin` exert no force: the
/// soft penetration there is below `k * e^-20`, i.e. under 1e-11 of the contact force.
pub const CUTOFF_MARGINS: f32 = 20.0;

/// All entities of one env as struct-of-arrays. Entities `0..n_agents` act, entities
/// `0..n_movable` integrate, the rest are static.
#[derive(Debug, Clone, Default)]
pub(crate) struct Bodies {
    pub(crate) pos: Vec<V2>,
    pub(crate) vel: Vec<V2>,
    pub(crate) force: Vec<V2>,
    pub(crate) radius: Vec<f32>,
    pub(crate) inv_mass: Vec<f32>,
    pub(crate) accel: Vec<f32>,
    /// `f32::INFINITY` where there is no limit.
    pub(crate) max_speed: Vec<f32>,
    pub(crate) n_agents: usize,
    pub(crate) n_movable: usize,
}

impl Bodies {
    pub(crate) fn clear(&mut self) {
        self.pos.clear();
        self.vel.clear();
        self.force.clear();
        self.radius.clear();
        self.inv_mass.clear();
        self.accel.clear();
        self.max_speed.clear();
        self.n_agents = 0;
        self.n_movable = 0;
    }

    /// Appends an entity at rest; `mass = None` makes it static.
    pub(crate) fn push(
        &mut self,
        pos: V2,
        radius: f32,
        mass: Option<f32>,
        accel: f32,
        max_speed: Option<f32>,
    ) {
        self.pos.push(pos);
        self.vel.push(V2::zeros());
        self.force.push(V2::zeros());
        self.radius.push(radius);
        self.inv_mass.push(mass.map_or(0.0, |m| 1.0 / m));
        self.accel.push(accel);
        self.max_speed.push(max_speed.unwrap_or(f32::INFINITY));
    }
}

/// `ln(1 + e^x)`; exact in f32 beyond |x| = 20 where the correction is below an ulp.
#[inline]
pub fn softplus(x: f32) -> f32 {
    if x > 20.0 {
        x
    } else if x < -20.0 {
        x.exp()
    } else {
        x.exp().ln_1p()
    }
}

/// The MPE soft contact force on entity a from entity b (b gets the opposite), or `None` when
/// they are beyond the cutoff: `F_a = contact_force * (p_a - p_b)/d * k ln(1 + e^{-(d - r_a - r_b)/k})`.
/// Coincident centres (d = 0, where MPE divides by zero) push a along +x.
#[inline]
pub fn contact_force(phys: &PhysicsConfig, pa: V2, pb: V2, ra: f32, rb: f32) -> Option<V2> {
    let delta = pa - pb;
    let d2 = delta.x * delta.x + delta.y * delta.y;
    let dmin = ra + rb;
    let k = phys.contact_margin;
    let cutoff = dmin + CUTOFF_MARGINS * k;
    if d2 > cutoff * cutoff {
        return None;
    }
    let d = d2.sqrt();
    let pen = k * softplus(-(d - dmin) / k);
    let dir = if d > 0.0 {
        delta / d
    } else {
        V2::new(1.0, 0.0)
    };
    Some(dir * (phys.contact_force * pen))
}

/// Sets agent forces from actions already clipped to [-1, 1]: `F_i = accel_i * a_i`.
pub(crate) fn apply_actions(bodies: &mut Bodies, actions: impl Iterator<Item = V2>) {
    for (i, a) in actions.enumerate().take(bodies.n_agents) {
        bodies.force[i] = a * bodies.accel[i];
    }
    for f in &mut bodies.force[bodies.n_agents..] {
        *f = V2::zeros();
    }
}

/// Adds the contact force of the pair (a, b) to both (static entities ignore theirs).
#[inline]
pub(crate) fn add_contact(phys: &PhysicsConfig, bodies: &mut Bodies, a: usize, b: usize) {
    if let Some(f) = contact_force(
        phys,
        bodies.pos[a],
        bodies.pos[b],
        bodies.radius[a],
        bodies.radius[b],
    ) {
        bodies.force[a] += f;
        bodies.force[b] -= f;
    }
}

/// One MPE integration step of every movable entity:
/// `v <- v (1 - damping) + F/m dt`, clip `|v|` to `max_speed`, `p <- p + v dt`.
pub(crate) fn integrate(phys: &PhysicsConfig, bodies: &mut Bodies) {
    let keep = 1.0 - phys.damping;
    for i in 0..bodies.n_movable {
        let mut v = bodies.vel[i] * keep + bodies.force[i] * (bodies.inv_mass[i] * phys.dt);
        let max = bodies.max_speed[i];
        if max.is_finite() {
            let s = (v.x * v.x + v.y * v.y).sqrt();
            if s > max {
                v *= max / s;
            }
        }
        bodies.vel[i] = v;
        bodies.pos[i] += v * phys.dt;
    }
}
