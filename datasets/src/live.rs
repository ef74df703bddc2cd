//! The live view: running envs streamed over Foxglove's WebSocket protocol on the channels a
//! recording draws them with (`/env{i}/transforms`, `/env{i}/scene`: `foxglove.FrameTransforms`
//! and `foxglove.SceneUpdate`), so the Foxglove app (Open connection, `ws://localhost:8765`)
//! shows the robot as it is simulated. The server is the `foxglove` crate's, on its own
//! threads; publishing with no client connected costs the messages' construction only.

use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

use foxglove::messages::{FrameTransforms, SceneUpdate};
use foxglove::{Channel, ChannelBuilder, Context, WebSocketServer, WebSocketServerHandle};

use crate::error::{Error, Result};
use crate::recorder::convert::{scene_of, transforms_of};
use crate::recorder::{RecordSource, HEAVY_ENV_SPACING_M};
use crate::schema;

/// Default port of the live view (Foxglove's own default).
pub const DEFAULT_PORT: u16 = 8765;

/// Publishes resend the scene (the robot's shapes) this often, so a client that connects
/// later sees the robot too.
const SCENE_EVERY_PUBLISHES: u64 = 50;

/// A WebSocket server streaming some envs of a batch; stops when dropped.
pub struct LiveView {
    server: Option<WebSocketServerHandle>,
    /// Holds the channels' registry: the server and channels only refer to it.
    _context: Arc<Context>,
    envs: Vec<usize>,
    transforms: Vec<Channel<FrameTransforms>>,
    scenes: Vec<Channel<SceneUpdate>>,
    publishes: u64,
}

impl LiveView {
    /// Starts the server on `host:port` (`port` 0: any free port, see [`LiveView::port`]) for
    /// the envs `envs` of the batch it will be given.
    pub fn start(host: &str, port: u16, envs: Vec<usize>) -> Result<Self> {
        let ctx = Context::new();
        let server = WebSocketServer::new()
            .name("tripod-gym")
            .bind(host, port)
            .context(&ctx)
            .start_blocking()
            .map_err(|e| Error::Invalid {
                name: "live view",
                value: format!("{host}:{port}"),
                reason: format!(
                    "could not start the WebSocket server: {e} (another live view on this \
                     port? port 0 takes a free one)"
                ),
            })?;
        let channel = |topic: String| ChannelBuilder::new(topic).context(&ctx);
        Ok(Self {
            transforms: envs
                .iter()
                .map(|&i| channel(schema::topic_transforms(i)).build())
                .collect(),
            scenes: envs
                .iter()
                .map(|&i| channel(schema::topic_scene(i)).build())
                .collect(),
            server: Some(server),
            _context: ctx,
            envs,
            publishes: 0,
        })
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, |s| s.port())
    }

    /// Clients connected now.
    pub fn client_count(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    /// Publishes the current state of the viewed envs of `src`, stamped with the wall clock
    /// (a live view's timeline is the viewer's time, not each episode's).
    pub fn publish(&mut self, src: &impl RecordSource) -> Result<()> {
        if let Some(&i) = self.envs.iter().find(|&&i| i >= src.num_envs()) {
            return Err(Error::Invalid {
                name: "live view env",
                value: i.to_string(),
                reason: format!("the batch has {} envs", src.num_envs()),
            });
        }
        let t = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        let scene_due = self.publishes.is_multiple_of(SCENE_EVERY_PUBLISHES);
        for (k, &i) in self.envs.iter().enumerate() {
            let Some(env) = src.env(i) else { continue };
            let Some(state) = env.state() else { continue }; // a physics fault: nothing to draw
            if scene_due {
                self.scenes[k].log_with_time(&scene_of(env, i, t), t);
            }
            let transforms = transforms_of(state, i, k as f64 * HEAVY_ENV_SPACING_M, t);
            self.transforms[k].log_with_time(&transforms, t);
        }
        self.publishes += 1;
        Ok(())
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            // Wait for the server's tasks to end, so the port is free when this returns.
            server.stop().wait_blocking();
        }
    }
}
