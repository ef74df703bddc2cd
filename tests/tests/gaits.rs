//! The scripted gaits walk on both physics engines, and the two engines agree on how far
//! they get (issue 5's sim-to-sim check with a scripted gait).

use tripod_env::{Backend, EnvConfig, TaskKind, TripodEnv};
use tripod_policies::{GaitConfig, GaitKind, ScriptedGait};
use tripod_tests::BACKENDS;

const SECS: f64 = 10.0;

/// The gait's defaults with a fixed step: the walk task samples a command per episode, and
/// these tests compare engines on one plan.
fn fixed_step(kind: GaitKind) -> GaitConfig {
    GaitConfig {
        follow_command: false,
        ..GaitConfig::for_kind(kind)
    }
}

struct Walk {
    x_m: f64,
    y_m: f64,
    max_tilt_rad: f64,
    fell: bool,
}

fn walk(backend: Backend, kind: GaitKind, seed: u64) -> Walk {
    let mut cfg = EnvConfig::default();
    cfg.sim.backend = backend;
    cfg.task.kind = TaskKind::Walk;
    cfg.task.max_episode_steps = 100_000;
    let mut gait = ScriptedGait::new(&cfg, fixed_step(kind)).unwrap();
    let steps = (SECS / cfg.sim.control_dt_secs()).round() as usize;
    let mut env = TripodEnv::new(cfg).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    let mut terms = vec![0.0; env.reward_terms().len()];
    env.reset(Some(seed), &mut obs).unwrap();
    gait.reset();
    let mut max_tilt: f64 = 0.0;
    for _ in 0..steps {
        let out = env
            .step(&gait.act(Some(&obs)), &mut obs, &mut terms)
            .unwrap();
        if let Some(s) = env.state() {
            max_tilt = max_tilt.max(s.tilt_rad());
        }
        if out.terminated {
            let s = env.state();
            return Walk {
                x_m: s.map_or(0.0, |s| s.world_from_base.translation.x),
                y_m: s.map_or(0.0, |s| s.world_from_base.translation.y),
                max_tilt_rad: max_tilt,
                fell: true,
            };
        }
    }
    let t = env.state().unwrap().world_from_base.translation.vector;
    Walk {
        x_m: t.x,
        y_m: t.y,
        max_tilt_rad: max_tilt,
        fell: false,
    }
}

fn walks_forward_without_falling_on_both_engines(kind: GaitKind) {
    let planned = ScriptedGait::new(&EnvConfig::default(), fixed_step(kind))
        .unwrap()
        .planned_speed_m_per_s()
        * (SECS - 0.5);
    let mut x = Vec::new();
    for backend in BACKENDS {
        for seed in [0, 1, 2] {
            let w = walk(backend, kind, seed);
            println!(
                "{kind:?} {backend:?} seed {seed}: x {:.3} m, y {:.3} m (planned x {planned:.3}), max tilt {:.3} rad, fell {}",
                w.x_m, w.y_m, w.max_tilt_rad, w.fell
            );
            assert!(!w.fell, "{kind:?} {backend:?} seed {seed} fell");
            // Open loop on a real contact model: feet slip and lag, so the robot covers less
            // than the plan, but at least half of it, in the planned direction.
            assert!(
                w.x_m > 0.5 * planned,
                "{kind:?} {backend:?} seed {seed}: only {:.3} m",
                w.x_m
            );
            x.push((backend, w.x_m, w.x_m.hypot(w.y_m)));
        }
    }
    let mean = |b: Backend, f: fn(&(Backend, f64, f64)) -> f64| {
        let v: Vec<f64> = x.iter().filter(|e| e.0 == b).map(f).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (r, p) = (
        mean(Backend::Reduced, |e| e.1),
        mean(Backend::Rapier, |e| e.1),
    );
    let (rn, pn) = (
        mean(Backend::Reduced, |e| e.2),
        mean(Backend::Rapier, |e| e.2),
    );
    println!(
        "{kind:?} mean over {SECS} s: forward reduced {r:.3} m, rapier {p:.3} m (ratio {:.3}); distance reduced {rn:.3} m, rapier {pn:.3} m (ratio {:.3})",
        p / r,
        pn / rn
    );
    // The engines agree on a scripted gait's displacement over 10 s. Measured (2026-12):
    // shift-and-lift 1.8% apart, kick-and-swing 8.8% (rapier further). Shift-and-lift keeps
    // three feet or a statically stable two down, so the bound is 5%. Kick-and-swing rolls
    // the robot over its support line with the swing foot planted, near the friction limit,
    // where the engines differ by construction (rapier's friction is 8-15% weaker than
    // Coulomb's, see physics_validation, and its rotor inertia sits in the links): its bound
    // stays the original 10%, and is not tightened to the measurement.
    let bound = match kind {
        GaitKind::ShiftAndLift => 0.05,
        GaitKind::KickAndSwing => 0.10,
    };
    assert!(
        (p / r - 1.0).abs() < bound,
        "{kind:?} forward: reduced {r:.3} m, rapier {p:.3} m"
    );
    assert!(
        (pn / rn - 1.0).abs() < bound,
        "{kind:?} distance: reduced {rn:.3} m, rapier {pn:.3} m"
    );
}

#[test]
fn shift_and_lift_walks_forward_without_falling_on_both_engines() {
    // Measured engine gap: about 2%.
    walks_forward_without_falling_on_both_engines(GaitKind::ShiftAndLift);
}

#[test]
fn kick_and_swing_walks_forward_without_falling_on_both_engines() {
    // Measured engine gap: about 9% (a dynamic gait feels the engines' friction more).
    walks_forward_without_falling_on_both_engines(GaitKind::KickAndSwing);
}

/// Walk's `leg_odometry_velocity` block, the estimate the policy tracks with, follows the
/// low-passed true velocity the reward scores, on both engines, with the default (noisy,
/// quantised) sensors: the scripted gait plants its feet, which the estimator assumes.
#[test]
fn leg_odometry_tracks_the_filtered_velocity_of_a_scripted_walk() {
    for backend in BACKENDS {
        let mut cfg = EnvConfig::default();
        cfg.sim.backend = backend;
        cfg.task.kind = TaskKind::Walk;
        cfg.task.max_episode_steps = 100_000;
        let mut gait = ScriptedGait::new(&cfg, fixed_step(GaitKind::ShiftAndLift)).unwrap();
        let steps = (SECS / cfg.sim.control_dt_secs()).round() as usize;
        let mut env = TripodEnv::new(cfg).unwrap();
        let block = env
            .observation_layout()
            .block("leg_odometry_velocity")
            .unwrap()
            .offset;
        let mut obs = vec![0.0; env.observation_dim()];
        let mut terms = vec![0.0; env.reward_terms().len()];
        env.reset(Some(5), &mut obs).unwrap();
        gait.reset();
        let (mut err2, mut true_sum, mut est_sum, mut n) = ([0.0; 3], 0.0, 0.0, 0.0);
        for t in 0..steps {
            let out = env
                .step(&gait.act(Some(&obs)), &mut obs, &mut terms)
                .unwrap();
            assert!(!out.terminated, "{backend:?}");
            // After the filter's start-up (2 s, four time constants).
            if t >= steps / 5 {
                let truth = env.task_state().filtered_velocity;
                for k in 0..3 {
                    err2[k] += (f64::from(obs[block + k]) - truth[k]).powi(2);
                }
                true_sum += truth[0];
                est_sum += f64::from(obs[block]);
                n += 1.0;
            }
        }
        let rms = err2.map(|e| (e / n).sqrt());
        let (v_true, v_est) = (true_sum / n, est_sum / n);
        assert!(v_true > 0.02, "{backend:?}: the gait walks ({v_true} m/s)");
        // Within 15% of the mean speed; the yaw rate to the gyro's noise.
        assert!(
            (v_est - v_true).abs() < 0.15 * v_true && rms[0] < 0.3 * v_true,
            "{backend:?}: forward {v_est:.4} against {v_true:.4} m/s, rms {rms:?}"
        );
        assert!(rms[1] < 0.3 * v_true, "{backend:?}: lateral rms {rms:?}");
        assert!(rms[2] < 0.01, "{backend:?}: yaw-rate rms {rms:?}");
    }
}
