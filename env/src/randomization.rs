//! Domain randomisation: a per-episode [`Perturbation`] sampled at reset from the env's
//! seeded generator (off by default); the env applies it to its config.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::validate;

/// Ranges of every randomised parameter. Each `[low, high]` is sampled uniformly per episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizationConfig {
    /// Master switch (default: false).
    pub enabled: bool,
    /// Factor on each link type's mass and inertia (platform, hip, thigh, shank), sampled per
    /// type (default: [0.85, 1.15]).
    pub link_mass_scale: [f64; 2],
    /// Platform centre-of-mass offset, each horizontal component uniform in +-this, m
    /// (default: 0.01).
    pub platform_com_offset_m: f64,
    /// Foot-ground friction coefficient (default: [0.6, 1.2]).
    pub friction_coefficient: [f64; 2],
    /// Coefficient of restitution (default: [0.0, 0.2]).
    pub restitution: [f64; 2],
    /// Factor on every motor's torque (default: [0.85, 1.1]).
    pub motor_strength_scale: [f64; 2],
    /// Actuation latency, physics steps, inclusive range (default: [0, 3]).
    pub latency_steps: [usize; 2],
    /// Factor on every sensor noise std (default: [0.5, 2.0]).
    pub sensor_noise_scale: [f64; 2],
    /// Mean time between random pushes on the platform, s; 0 means no pushes (default: 4.0).
    pub push_interval_secs: f64,
    /// Largest horizontal velocity change of a push, m/s (default: 0.3).
    pub push_velocity_m_per_s: f64,
    /// Share of episodes simulated by the rapier backend instead of `sim.backend`, 0 to 1,
    /// with `enabled` only: sim-to-sim randomisation, so that a policy does not learn one
    /// engine's contact model (a rapier step costs ~14x a reduced one) (default: 0).
    pub rapier_episode_share: f64,
}

impl Default for RandomizationConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            link_mass_scale: [0.85, 1.15],
            platform_com_offset_m: 0.01,
            friction_coefficient: [0.6, 1.2],
            restitution: [0.0, 0.2],
            motor_strength_scale: [0.85, 1.1],
            latency_steps: [0, 3],
            sensor_noise_scale: [0.5, 2.0],
            push_interval_secs: 4.0,
            push_velocity_m_per_s: 0.3,
            rapier_episode_share: 0.0,
        }
    }
}

impl RandomizationConfig {
    pub(crate) fn validate(&self, prefix: &str) -> Result<()> {
        validate::interval(prefix, "link_mass_scale", self.link_mass_scale, 0.05, 20.0)?;
        validate::in_range(
            prefix,
            "platform_com_offset_m",
            self.platform_com_offset_m,
            0.0,
            0.1,
        )?;
        validate::interval(
            prefix,
            "friction_coefficient",
            self.friction_coefficient,
            0.0,
            10.0,
        )?;
        validate::interval(prefix, "restitution", self.restitution, 0.0, 1.0)?;
        validate::interval(
            prefix,
            "motor_strength_scale",
            self.motor_strength_scale,
            0.0,
            10.0,
        )?;
        if self.latency_steps[0] > self.latency_steps[1] || self.latency_steps[1] > 1000 {
            return Err(Error::invalid(
                validate::path(prefix, "latency_steps"),
                format!("{:?}", self.latency_steps),
                "must be [low, high] with low <= high <= 1000",
            ));
        }
        validate::interval(
            prefix,
            "sensor_noise_scale",
            self.sensor_noise_scale,
            0.0,
            100.0,
        )?;
        validate::non_negative(prefix, "push_interval_secs", self.push_interval_secs)?;
        validate::non_negative(prefix, "push_velocity_m_per_s", self.push_velocity_m_per_s)?;
        validate::in_range(
            prefix,
            "rapier_episode_share",
            self.rapier_episode_share,
            0.0,
            1.0,
        )
    }
}

/// One episode's deviation from the configured robot and world, which the env applies.
#[derive(Clone, Debug, PartialEq)]
pub struct Perturbation {
    /// Factor on the mass and inertia of each link type: platform, hip, thigh, shank.
    pub link_mass_scale: [f64; 4],
    /// Added to the platform's centre of mass, x and y in the platform frame, m.
    pub platform_com_offset_m: [f64; 2],
    /// Foot-ground friction coefficient.
    pub friction_coefficient: f64,
    /// Coefficient of restitution.
    pub restitution: f64,
    /// Factor on every motor's torque.
    pub motor_strength_scale: f64,
    /// Actuation latency, physics steps.
    pub latency_steps: usize,
    /// Factor on every sensor noise std.
    pub sensor_noise_scale: f64,
    /// The episode runs on the rapier backend ([`RandomizationConfig::rapier_episode_share`]).
    pub on_rapier: bool,
}

fn uniform<R: Rng>(rng: &mut R, r: [f64; 2]) -> f64 {
    if r[0] < r[1] {
        rng.random_range(r[0]..=r[1])
    } else {
        r[0]
    }
}

impl RandomizationConfig {
    /// Samples an episode's perturbation; `None` when randomisation is off (the generator is
    /// then not advanced, so switching it on changes nothing else).
    pub fn sample<R: Rng>(&self, rng: &mut R) -> Option<Perturbation> {
        if !self.enabled {
            return None;
        }
        let link_mass_scale = [(); 4].map(|_| uniform(rng, self.link_mass_scale));
        let off = self.platform_com_offset_m;
        let platform_com_offset_m = [(); 2].map(|_| uniform(rng, [-off, off]));
        Some(Perturbation {
            link_mass_scale,
            platform_com_offset_m,
            friction_coefficient: uniform(rng, self.friction_coefficient),
            restitution: uniform(rng, self.restitution),
            motor_strength_scale: uniform(rng, self.motor_strength_scale),
            latency_steps: rng.random_range(self.latency_steps[0]..=self.latency_steps[1]),
            sensor_noise_scale: uniform(rng, self.sensor_noise_scale),
            // Drawn last, and only when asked for: a share of 0 changes no draw, and with a
            // share the episode's other parameters keep their values (what is drawn after
            // the perturbation, the command, noise and pushes, moves by one draw).
            on_rapier: self.rapier_episode_share > 0.0
                && rng.random::<f64>() < self.rapier_episode_share,
        })
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn a_share_of_episodes_runs_on_rapier_and_the_other_draws_keep_their_values() {
        let mut cfg = RandomizationConfig {
            enabled: true,
            ..RandomizationConfig::default()
        };
        let mut plain = ChaCha8Rng::seed_from_u64(3);
        let without: Vec<_> = (0..400).map(|_| cfg.sample(&mut plain).unwrap()).collect();
        assert!(without.iter().all(|p| !p.on_rapier));
        cfg.rapier_episode_share = 0.25;
        let mut mixed = ChaCha8Rng::seed_from_u64(3);
        let first = cfg.sample(&mut mixed).unwrap();
        // The share's draw comes last: an episode's other parameters do not move.
        assert_eq!(
            Perturbation {
                on_rapier: false,
                ..first
            },
            without[0]
        );
        let on = (1..400)
            .filter(|_| cfg.sample(&mut mixed).unwrap().on_rapier)
            .count();
        assert!(
            (60..140).contains(&on),
            "{on} of 399 on rapier at a share of 0.25"
        );
        cfg.rapier_episode_share = 1.5;
        assert!(cfg.validate("randomization").is_err());
    }
}
