//! Which gait, and its parameters.

use serde::{Deserialize, Serialize};
use tripod_env::validate;
use tripod_env::{Error, Result};

/// Which scripted gait.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GaitKind {
    /// Shift the centre of pressure towards the support line, then lift and swing.
    ShiftAndLift,
    /// Kick off with the swing leg, swing it during the two-leg stance's rise and fall.
    KickAndSwing,
}

impl GaitKind {
    /// Every gait.
    pub const ALL: [GaitKind; 2] = [GaitKind::ShiftAndLift, GaitKind::KickAndSwing];

    /// The gait's name on command lines (`shift-and-lift`, `kick-and-swing`).
    pub fn name(self) -> &'static str {
        match self {
            GaitKind::ShiftAndLift => "shift-and-lift",
            GaitKind::KickAndSwing => "kick-and-swing",
        }
    }

    /// The gait called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// Parameters of a [`super::ScriptedGait`]. `kind` names the gait and picks the defaults; what
/// runs follows the fields (a `kick_secs` > 0 kicks whatever the kind). Defaults depend on
/// the gait: [`GaitConfig::for_kind`]
/// (the `(default: X)` below are shift-and-lift's; kick-and-swing's differ where noted);
/// [`GaitConfig::from_toml_str`] applies overrides over the chosen gait's defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaitConfig {
    /// Which gait (default: shift-and-lift).
    pub kind: GaitKind,
    /// Body displacement per cycle without a command, m (default: 0.06; kick-and-swing 0.08).
    pub step_length_m: f64,
    /// Direction of that displacement in the body frame, rad (default: 0, forward, towards
    /// leg a).
    pub heading_rad: f64,
    /// Body rotation per cycle without a command, rad, counter-clockwise (default: 0).
    pub turn_step_rad: f64,
    /// Read the walk task's velocity command from the observation (forward, lateral, yaw
    /// rate) and step to track it, clamped to the limits below; tasks without a command
    /// use the configured step (default: true).
    pub follow_command: bool,
    /// Largest body displacement per cycle a command can ask for, m (default: 0.08).
    pub max_step_length_m: f64,
    /// Largest body rotation per cycle a command can ask for, rad (default: 0.3).
    pub max_turn_step_rad: f64,
    /// Foot clearance at mid-swing, m (default: 0.03).
    pub lift_height_m: f64,
    /// Fraction of the way from the feet's centroid to the stance feet's midpoint the
    /// platform moves before a swing, 0..1 (default: 0.5; kick-and-swing 0.3).
    pub shift_fraction: f64,
    /// Duration of each three-leg platform move, s (default: 0.3; kick-and-swing 0.25).
    pub shift_secs: f64,
    /// Duration of the kick before lift-off, s; 0 for none (default: 0; kick-and-swing
    /// 0.12).
    pub kick_secs: f64,
    /// Duration of each swing, lift-off to touchdown, s (default: 0.16; kick-and-swing
    /// 0.25).
    pub swing_secs: f64,
    /// How far the platform sinks at the start, m (default: 0.03).
    pub lower_m: f64,
    /// Duration of the initial lowering, s (default: 0.5).
    pub settle_secs: f64,
}

impl Default for GaitConfig {
    fn default() -> Self {
        Self::shift_and_lift()
    }
}

impl GaitConfig {
    /// The shift-and-lift gait's defaults.
    pub fn shift_and_lift() -> Self {
        Self {
            kind: GaitKind::ShiftAndLift,
            step_length_m: 0.06,
            heading_rad: 0.0,
            turn_step_rad: 0.0,
            follow_command: true,
            max_step_length_m: 0.08,
            max_turn_step_rad: 0.3,
            lift_height_m: 0.03,
            shift_fraction: 0.5,
            shift_secs: 0.3,
            kick_secs: 0.0,
            swing_secs: 0.16,
            lower_m: 0.03,
            settle_secs: 0.5,
        }
    }

    /// The kick-and-swing gait's defaults.
    pub fn kick_and_swing() -> Self {
        Self {
            kind: GaitKind::KickAndSwing,
            step_length_m: 0.08,
            shift_fraction: 0.3,
            shift_secs: 0.25,
            kick_secs: 0.12,
            swing_secs: 0.25,
            ..Self::shift_and_lift()
        }
    }

    /// The defaults of gait `kind`.
    pub fn for_kind(kind: GaitKind) -> Self {
        match kind {
            GaitKind::ShiftAndLift => Self::shift_and_lift(),
            GaitKind::KickAndSwing => Self::kick_and_swing(),
        }
    }

    /// Parses TOML overrides (`GaitConfig` fields) over the defaults of the gait named by
    /// its `kind` key, else of `kind`, and validates the result.
    pub fn from_toml_str(kind: GaitKind, text: &str) -> Result<Self> {
        let parse_err = |message: String| Error::ConfigParse {
            origin: None,
            message,
        };
        let overrides: toml::Table =
            toml::from_str(text).map_err(|e| parse_err(format!("gait: {e}")))?;
        let kind = match overrides.get("kind") {
            None => kind,
            Some(v) => v.as_str().and_then(GaitKind::from_name).ok_or_else(|| {
                parse_err(format!(
                    "gait.kind = {v}: one of shift-and-lift, kick-and-swing"
                ))
            })?,
        };
        let mut table = toml::Table::try_from(Self::for_kind(kind))
            .expect("every gait field is representable in TOML");
        table.extend(overrides);
        let cfg: Self = table
            .try_into()
            .map_err(|e: toml::de::Error| parse_err(format!("gait: {e}")))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        let p = "gait";
        validate::positive(p, "shift_secs", self.shift_secs)?;
        validate::positive(p, "swing_secs", self.swing_secs)?;
        validate::positive(p, "settle_secs", self.settle_secs)?;
        validate::non_negative(p, "step_length_m", self.step_length_m)?;
        validate::non_negative(p, "lift_height_m", self.lift_height_m)?;
        validate::non_negative(p, "lower_m", self.lower_m)?;
        validate::non_negative(p, "kick_secs", self.kick_secs)?;
        validate::non_negative(p, "max_step_length_m", self.max_step_length_m)?;
        validate::non_negative(p, "max_turn_step_rad", self.max_turn_step_rad)?;
        validate::in_range(p, "shift_fraction", self.shift_fraction, 0.0, 1.0)?;
        validate::finite(p, "heading_rad", self.heading_rad)?;
        validate::finite(p, "turn_step_rad", self.turn_step_rad)
    }
}
