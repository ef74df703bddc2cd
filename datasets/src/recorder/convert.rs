//! Conversion to Foxglove's schemas: timestamps, frames, poses and the robot's scene.

use super::*;

pub(super) fn timestamp(t_ns: u64) -> Timestamp {
    Timestamp::new((t_ns / 1_000_000_000) as u32, (t_ns % 1_000_000_000) as u32)
}

pub(super) fn frame_name(env: usize, link: &str) -> String {
    format!("env{env}/{link}")
}

pub(super) fn vec3(p: &Isometry3<f64>) -> Vector3 {
    let t = p.translation.vector;
    Vector3 {
        x: t.x,
        y: t.y,
        z: t.z,
    }
}

pub(super) fn quat(p: &Isometry3<f64>) -> Quaternion {
    let q = p.rotation.quaternion();
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

pub(super) fn pose_at(x: f64) -> Pose {
    Pose {
        position: Some(Vector3 { x, y: 0.0, z: 0.0 }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

/// Env `i`'s link frames at `t`: `env{i}/world` placed `offset_y_m` along the shared
/// `world`'s y (every env simulates its own world around the same origin; side by side the
/// drawn envs stand in a row instead of on top of each other), and each link in it.
pub(crate) fn transforms_of(
    state: &RobotState,
    i: usize,
    offset_y_m: f64,
    t: u64,
) -> FrameTransforms {
    let ts = Some(timestamp(t));
    let origin = FrameTransform {
        timestamp: ts,
        parent_frame_id: "world".into(),
        child_frame_id: frame_name(i, "world"),
        translation: Some(Vector3 {
            x: 0.0,
            y: offset_y_m,
            z: 0.0,
        }),
        rotation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    };
    let links = state
        .world_from_links
        .iter()
        .zip(LINK_NAMES)
        .map(|(pose, name)| FrameTransform {
            timestamp: ts,
            parent_frame_id: frame_name(i, "world"),
            child_frame_id: frame_name(i, name),
            translation: Some(vec3(pose)),
            rotation: Some(quat(pose)),
        });
    FrameTransforms {
        transforms: std::iter::once(origin).chain(links).collect(),
    }
}

/// The robot's collision shapes as scene entities locked to the link frames.
pub(crate) fn scene_of(env: &TripodEnv, i: usize, t: u64) -> SceneUpdate {
    let r = &env.episode_params().config.robot;
    let color = |r, g, b| Some(Color { r, g, b, a: 1.0 });
    let w = r.link_width_m;
    let mut entities = vec![SceneEntity {
        timestamp: Some(timestamp(t)),
        frame_id: frame_name(i, LINK_NAMES[0]),
        id: format!("env{i}/platform"),
        frame_locked: true,
        cylinders: vec![CylinderPrimitive {
            pose: Some(pose_at(0.0)),
            size: Some(Vector3 {
                x: 2.0 * r.platform_radius_m,
                y: 2.0 * r.platform_radius_m,
                z: r.platform_thickness_m,
            }),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: color(0.3, 0.5, 0.8),
        }],
        ..Default::default()
    }];
    let lengths = [r.hip_length_m, r.thigh_length_m, r.shank_length_m];
    for leg in 0..NUM_LEGS {
        for (k, len) in lengths.iter().enumerate() {
            let link = LINK_NAMES[1 + 3 * leg + k];
            let mut e = SceneEntity {
                timestamp: Some(timestamp(t)),
                frame_id: frame_name(i, link),
                id: format!("env{i}/{link}"),
                frame_locked: true,
                cubes: vec![CubePrimitive {
                    pose: Some(pose_at(len / 2.0)),
                    size: Some(Vector3 {
                        x: *len,
                        y: w,
                        z: w,
                    }),
                    color: color(0.8, 0.8, 0.8),
                }],
                ..Default::default()
            };
            if k == 2 {
                let d = 2.0 * r.foot_radius_m;
                e.spheres.push(SpherePrimitive {
                    pose: Some(pose_at(*len)),
                    size: Some(Vector3 { x: d, y: d, z: d }),
                    color: color(0.9, 0.3, 0.2),
                });
            }
            entities.push(e);
        }
    }
    SceneUpdate {
        deletions: vec![],
        entities,
    }
}
