//! Per-client snapshot streams: each client keeps its own online
//! calibration state ([`rp_planner::OnlineCalibration`]), so one client's
//! traffic changes no other client's answers. A fixed pool, allocated at
//! start-up; a client new to the pool takes a free state, or the one used
//! longest ago (reset first).

use rp_planner::{OnlineCalibration, OnlineParams};
use rp_proto::DaemonStatus;

struct Stream {
    /// The client's iceoryx2 id; `None`: free.
    client: Option<u128>,
    last_used: u64,
    state: Box<OnlineCalibration>,
}

/// The pool of per-client stream states.
pub struct Streams {
    streams: Vec<Stream>,
    clock: u64,
}

impl Streams {
    /// No states (a placeholder while the pool is out of its place).
    pub const fn empty() -> Streams {
        Streams {
            streams: Vec::new(),
            clock: 0,
        }
    }

    /// A pool of `capacity` states (the daemon's `max_clients`).
    pub fn new(capacity: usize) -> Streams {
        Streams {
            streams: (0..capacity.max(1))
                .map(|_| Stream {
                    client: None,
                    last_used: 0,
                    state: Box::new(OnlineCalibration::new()),
                })
                .collect(),
            clock: 0,
        }
    }

    /// The state a request of `client` plans with: `None` while the
    /// calibration is off (`p.enabled`, the engine's default parameters;
    /// a request's own parameters cannot turn it on), and then the pool is
    /// not touched: no state is claimed, none reset, `online_streams`
    /// stays 0.
    pub fn for_request(
        &mut self,
        client: u128,
        p: &OnlineParams,
    ) -> Option<&mut OnlineCalibration> {
        if !p.enabled {
            return None;
        }
        self.of(client)
    }

    /// The state of `client`'s stream (`None` for an empty pool).
    pub fn of(&mut self, client: u128) -> Option<&mut OnlineCalibration> {
        if self.streams.is_empty() {
            return None;
        }
        self.clock += 1;
        let i = match self.streams.iter().position(|s| s.client == Some(client)) {
            Some(i) => i,
            None => {
                let i = self
                    .streams
                    .iter()
                    .position(|s| s.client.is_none())
                    .unwrap_or_else(|| {
                        (0..self.streams.len())
                            .min_by_key(|&i| self.streams[i].last_used)
                            .unwrap_or(0)
                    });
                self.streams[i].client = Some(client);
                self.streams[i].state.reset();
                i
            }
        };
        self.streams[i].last_used = self.clock;
        Some(&mut self.streams[i].state)
    }

    /// Writes the summary over every stream into the status sample.
    pub fn summarise(&self, p: &OnlineParams, s: &mut DaemonStatus) {
        let (mut streams, mut tracks, mut calibrated) = (0u32, 0u32, 0u32);
        let (mut sum, mut updates, mut resets) = (0.0f64, 0u64, 0u64);
        for st in self.streams.iter().filter(|s| s.client.is_some()) {
            let m = st.state.summary(p);
            streams += 1;
            tracks += m.tracks;
            calibrated += m.calibrated;
            if m.calibrated > 0 {
                sum += m.mean_responds as f64 * m.calibrated as f64;
            }
            updates += m.updates;
            resets += m.resets;
        }
        s.online_streams = streams;
        s.online_tracks = tracks;
        s.online_calibrated = calibrated;
        s.online_mean_responds = if calibrated > 0 {
            (sum / calibrated as f64) as f32
        } else {
            f32::NAN
        };
        s.online_updates = updates;
        s.online_resets = resets;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rp_proto::{Agent, AgentClass, PoseSpec, Scene};

    /// A snapshot of one actor (id 7) at scene time `t` s.
    fn snap(t: f64) -> Box<rp_proto::SceneSnapshot> {
        let pose = |x: f32| PoseSpec {
            t: 0.0,
            x,
            y: 0.0,
            heading: 0.0,
            speed: 5.0,
        };
        let agent = |id: u32, x: f32| Agent {
            id,
            class: AgentClass::Vehicle,
            length: 4.5,
            width: 2.0,
            history: vec![pose(x)],
            predictions: vec![],
        };
        let scene = Scene {
            ego: agent(0, 0.0),
            actors: vec![agent(7, 20.0)],
            episode: 1,
            scene_time_ns: (t * 1e9) as u64,
            ..Scene::default()
        };
        let stamp = 1_000_000_000_000 + (t * 1e9) as u64;
        scene.to_snapshot(stamp, stamp + 1_000_000_000).unwrap()
    }

    #[test]
    fn each_client_has_its_own_state_and_a_reclaimed_one_starts_empty() {
        let p = OnlineParams::default();
        let mut streams = Streams::new(2);
        streams.of(1).unwrap().observe(&snap(5.0), &p);
        assert_eq!(streams.of(1).unwrap().summary(&p).tracks, 1);
        assert_eq!(
            streams.of(2).unwrap().summary(&p).tracks,
            0,
            "client 2 sees nothing of 1"
        );
        let mut status = DaemonStatus::default();
        streams.summarise(&p, &mut status);
        assert_eq!((status.online_streams, status.online_tracks), (2, 1));
        // A third client takes the state used longest ago (client 1's),
        // reset first.
        streams.of(2).unwrap();
        assert_eq!(streams.of(3).unwrap().summary(&p).tracks, 0);
        assert_eq!(
            streams.of(1).unwrap().summary(&p).tracks,
            0,
            "client 1 starts anew"
        );
        assert!(Streams::empty().of(1).is_none());
    }

    #[test]
    fn while_the_calibration_is_off_requests_take_no_state() {
        let on = OnlineParams {
            enabled: true,
            ..OnlineParams::default()
        };
        let off = OnlineParams::default();
        assert!(!off.enabled, "off by default");
        // One state: a new client would have to take (and reset) client 1's.
        let mut streams = Streams::new(1);
        streams
            .for_request(1, &on)
            .unwrap()
            .observe(&snap(5.0), &on);
        assert!(streams.for_request(2, &off).is_none());
        assert!(streams.for_request(1, &off).is_none());
        assert_eq!(
            streams.of(1).unwrap().summary(&on).tracks,
            1,
            "client 1's state was neither taken nor reset"
        );
        // A pool no request used reports no streams.
        let mut fresh = Streams::new(4);
        for c in 0..10 {
            assert!(fresh.for_request(c, &off).is_none());
        }
        let mut status = DaemonStatus::default();
        fresh.summarise(&off, &mut status);
        assert_eq!((status.online_streams, status.online_tracks), (0, 0));
    }
}
