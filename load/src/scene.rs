//! Request templates: a validated snapshot built once, copied per request.

use rp_proto::{flags, Rejection, Scene, SceneSnapshot, FILE_STAMP_NS, MAX_ACTORS};

/// A validated snapshot of a scene stamped at a fixed time. [`Template::fill`]
/// copies it into a (loaned) snapshot and shifts every time stamp to "now",
/// which is what `Scene::write_snapshot` would produce, without its
/// per-request conversion and validation work and without allocating.
pub struct Template {
    snap: Box<SceneSnapshot>,
    stamp_ns: u64,
}

impl std::fmt::Debug for Template {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Template")
            .field("num_actors", &self.snap.header.num_actors)
            .field("flags", &self.snap.header.flags)
            .finish_non_exhaustive()
    }
}

impl Template {
    /// Builds the template; `echo` sets [`flags::ECHO`] in every request.
    /// Fails (never panics) when the scene does not fit the wire format.
    pub fn new(scene: &Scene, echo: bool) -> Result<Template, Rejection> {
        let stamp_ns = FILE_STAMP_NS;
        let mut snap = scene.to_snapshot(stamp_ns, stamp_ns + 1)?;
        if echo {
            snap.header.flags |= flags::ECHO;
        }
        Ok(Template { snap, stamp_ns })
    }

    /// The snapshot as built (stamped at [`FILE_STAMP_NS`]).
    pub fn snapshot(&self) -> &SceneSnapshot {
        &self.snap
    }

    /// Number of actors in the scene.
    pub fn num_actors(&self) -> usize {
        self.snap.header.num_actors as usize
    }

    /// Writes the template into `dst` stamped at `stamp_ns` with the absolute
    /// deadline `deadline_ns` (history stamps are shifted by the same
    /// amount). Copies the whole 20.8 KB snapshot; allocates nothing.
    pub fn fill(&self, dst: &mut SceneSnapshot, stamp_ns: u64, deadline_ns: u64) {
        *dst = *self.snap;
        let shift = stamp_ns.wrapping_sub(self.stamp_ns);
        dst.header.stamp_ns = stamp_ns;
        dst.header.deadline_ns = deadline_ns;
        let n = (dst.header.num_actors as usize).min(MAX_ACTORS);
        for a in std::iter::once(&mut dst.ego).chain(dst.actors[..n].iter_mut()) {
            let h = (a.history_len as usize).min(a.history.len());
            for p in &mut a.history[..h] {
                p.stamp_ns = p.stamp_ns.wrapping_add(shift);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rp_testkit::scene::highway_scene;

    #[test]
    fn fill_equals_write_snapshot() {
        let scene = highway_scene(8, 3);
        let t = Template::new(&scene, false).unwrap();
        let stamp = 5_000_000_000_000;
        let want = scene.to_snapshot(stamp, stamp + 77).unwrap();
        let mut got = SceneSnapshot::new_boxed();
        t.fill(&mut got, stamp, stamp + 77);
        assert_eq!(*got, *want);
        assert!(rp_proto::validate(&got).is_ok());
    }

    #[test]
    fn echo_sets_the_flag() {
        let t = Template::new(&highway_scene(0, 1), true).unwrap();
        assert_eq!(t.snapshot().header.flags & flags::ECHO, flags::ECHO);
    }
}
