//! The fast validator and the fused copy-and-validate against the detailed
//! checks alone (the pre-fast-path validator, item by item): identical verdicts,
//! including reason, field and index, on systematically and randomly
//! corrupted snapshots; and every fast predicate agrees with its detailed
//! check (otherwise a refusal would silently fall to the slow path).

use super::*;
use crate::testscene::{dense_scene, highway_scene};
use crate::{GoalSpec, FILE_STAMP_NS};
use proptest::prelude::*;
use std::sync::OnceLock;

const SIZE: usize = std::mem::size_of::<SceneSnapshot>();

/// A valid snapshot to corrupt, with its live slots grouped by the field
/// the detailed check names: the 4-aligned offsets where a NaN, and the bytes
/// where 0x00 or 0xff, make it reject. The live corruptions pick a field
/// first, so rare fields (goal count, lane speed limit) get hit as often as
/// the 650 actor poses.
struct Base {
    snap: Box<SceneSnapshot>,
    live_floats: Vec<Vec<usize>>,
    live_bytes: Vec<Vec<usize>>,
}

/// Offsets grouped by field code, in field order.
fn by_field(hits: impl Iterator<Item = (u16, usize)>) -> Vec<Vec<usize>> {
    let mut groups = std::collections::BTreeMap::<u16, Vec<usize>>::new();
    for (f, o) in hits {
        groups.entry(f).or_default().push(o);
    }
    groups.into_values().collect()
}

/// Dense scenes of several sizes, the sparse highway scene (5-pose
/// histories, 2-point lanes, no obstacles or previous plan) and a point goal.
fn bases() -> &'static [Base] {
    static BASES: OnceLock<Vec<Base>> = OnceLock::new();
    BASES.get_or_init(|| {
        let mut scenes = vec![
            dense_scene(0, 1),
            dense_scene(1, 2),
            dense_scene(3, 3),
            dense_scene(8, 4),
            dense_scene(64, 5),
            highway_scene(5, 6),
        ];
        let mut point = dense_scene(2, 7);
        point.goal = GoalSpec::Point { x: 300.0, y: 3.7 };
        scenes.push(point);
        scenes.push(map_scene());
        scenes
            .iter()
            .map(|s| {
                let snap = s
                    .to_snapshot(FILE_STAMP_NS, FILE_STAMP_NS + 50_000_000)
                    .unwrap();
                let field_of = |off: usize, bytes: &[u8]| {
                    let mut t = snap.clone();
                    bytes_mut(&mut t)[off..off + bytes.len()].copy_from_slice(bytes);
                    super::validate_detailed(&t).err().map(|r| (r.field, off))
                };
                let nan = f32::NAN.to_ne_bytes();
                let live_floats = by_field((0..SIZE).step_by(4).filter_map(|o| field_of(o, &nan)));
                let live_bytes = by_field(
                    (0..SIZE).filter_map(|o| field_of(o, &[0x00]).or_else(|| field_of(o, &[0xff]))),
                );
                Base {
                    snap,
                    live_floats,
                    live_bytes,
                }
            })
            .collect()
    })
}

/// A map: linked lanes, one yielding to the other behind a red light, a
/// route goal, an open road edge and a closed island, a stamped previous
/// plan, and two predicted modes for an actor.
fn map_scene() -> crate::Scene {
    use crate::{BoundaryKind, BoundarySpec};
    let mut s = dense_scene(3, 8);
    let n = s.lanes.len();
    assert!(n >= 2);
    s.lanes[0].successors = vec![1];
    s.lanes[1].predecessors = vec![0];
    s.lanes[1].width = 3.2;
    s.lanes[1].yield_to = vec![0];
    s.lanes[1].stop_line = Some(crate::StopLineSpec {
        kind: crate::StopKind::Signal,
        s: Some(1.0),
        signal: Some(crate::SignalState::Red),
        signal_t: -0.5,
    });
    s.actors[0].predictions = vec![
        crate::ModeSpec {
            probability: 0.6,
            dt: 0.1,
            points: (1..=20).map(|k| [k as f32, 0.0]).collect(),
            std: (1..=20).map(|k| 0.1 * k as f32).collect(),
        },
        crate::ModeSpec {
            probability: 0.3,
            dt: 0.2,
            points: (1..=10).map(|k| [k as f32, 0.5 * k as f32]).collect(),
            std: vec![],
        },
    ];
    s.route = vec![0, 1];
    s.goal = GoalSpec::Route;
    s.boundaries = vec![
        BoundarySpec {
            kind: BoundaryKind::RoadEdge,
            closed: false,
            points: vec![[-100.0, -6.0], [0.0, -6.0], [300.0, -6.5]],
        },
        BoundarySpec {
            kind: BoundaryKind::Island,
            closed: true,
            points: vec![[50.0, 20.0], [60.0, 20.0], [55.0, 28.0]],
        },
    ];
    s.prev_plan = (1..=5)
        .map(|k| crate::Waypoint {
            t: 0.1 * k as f32,
            x: k as f32,
            speed: 10.0,
            ..Default::default()
        })
        .collect();
    s.prev_plan_t = -0.1;
    s
}

/// Floats at and around every bound the validator uses, plus the specials.
fn interesting_f32() -> Vec<f32> {
    let mut v = vec![
        f32::NAN,
        -f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MAX,
        f32::MIN,
        0.0,
        -0.0,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE,
        1e-45,
        -1e-45,
        1.0,
        -1.0,
        5.0,
    ];
    for b in [10.0f32, 30.0, 60.0, 100.0, 200.0, 1.0e4] {
        for x in [b, b.next_up(), b.next_down()] {
            v.push(x);
            v.push(-x);
        }
    }
    v
}

/// Counts and codes at and around every capacity and code range.
const SMALL: [u16; 26] = [
    0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 16, 17, 31, 32, 33, 49, 50, 51, 63, 64, 65, 128, 129, 255,
    0xffff,
];

fn bytes_mut(s: &mut SceneSnapshot) -> &mut [u8] {
    // SAFETY: SceneSnapshot is repr(C) plain data (integers and floats);
    // every byte pattern is a valid value and the slice covers exactly it.
    unsafe { std::slice::from_raw_parts_mut((s as *mut SceneSnapshot).cast::<u8>(), SIZE) }
}

/// The bytes of one value (plain data, see [`bytes_mut`]).
fn bytes_of<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: T is one of the wire types, repr(C) plain data whose every
    // byte is initialised; the slice covers exactly `v`.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// Whether `a` and `b` agree bitwise on everything a validated snapshot's
/// readers read: the fixed parts and the counted prefixes.
fn counted_parts_equal(a: &SceneSnapshot, b: &SceneSnapshot) -> bool {
    let (na, nl) = (a.header.num_actors as usize, a.header.num_lanes as usize);
    let nw = a.prev_plan.num_waypoints as usize;
    let nb = a.header.num_boundaries as usize;
    bytes_of(&a.header) == bytes_of(&b.header)
        && bytes_of(&a.params) == bytes_of(&b.params)
        && bytes_of(&a.ego) == bytes_of(&b.ego)
        && a.actors[..na]
            .iter()
            .zip(&b.actors[..na])
            .all(|(x, y)| bytes_of(x) == bytes_of(y))
        && bytes_of(&a.goal) == bytes_of(&b.goal)
        && a.lanes[..nl]
            .iter()
            .zip(&b.lanes[..nl])
            .all(|(x, y)| bytes_of(x) == bytes_of(y))
        && bytes_of(&a.obstacles) == bytes_of(&b.obstacles)
        && a.boundaries[..nb]
            .iter()
            .zip(&b.boundaries[..nb])
            .all(|(x, y)| bytes_of(x) == bytes_of(y))
        && bytes_of(&a.route) == bytes_of(&b.route)
        && a.prev_plan.stamp_ns == b.prev_plan.stamp_ns
        && a.prev_plan.num_waypoints == b.prev_plan.num_waypoints
        && a.prev_plan.waypoints[..nw]
            .iter()
            .zip(&b.prev_plan.waypoints[..nw])
            .all(|(x, y)| bytes_of(x) == bytes_of(y))
        && a.modes()
            .iter()
            .zip(b.modes())
            .all(|(x, y)| bytes_of(x) == bytes_of(y))
}

thread_local! {
    /// The private copy [`copy_validated`] writes, as a daemon queue slot:
    /// 0xff garbage at first, then whatever the previous check left.
    static SLOT: std::cell::RefCell<Box<SceneSnapshot>> = std::cell::RefCell::new({
        let mut d = SceneSnapshot::new_boxed();
        bytes_mut(&mut d).fill(0xff);
        d
    });
}

/// The fast validator, the fused copy-and-validate, the detailed checks and
/// the fast predicates agree; an accepted copy equals the source on
/// everything counted.
fn check(s: &SceneSnapshot) -> Result<(), TestCaseError> {
    let new = validate(s);
    let old = super::validate_detailed(s);
    prop_assert_eq!(new, old);
    let (copied, equal) = SLOT.with(|d| {
        let mut d = d.borrow_mut();
        let v = copy_validated(s, &mut d);
        (v, v.is_err() || counted_parts_equal(s, &d))
    });
    prop_assert_eq!(copied, old);
    prop_assert!(equal, "accepted copy differs from its source");
    predicates_agree(s)
}

/// Every fast predicate says yes exactly when its detailed check passes.
fn predicates_agree(s: &SceneSnapshot) -> Result<(), TestCaseError> {
    let stamp = s.header.stamp_ns;
    prop_assert_eq!(
        agent_accepted(&s.ego, stamp),
        agent_ok(&s.ego, stamp, &EGO_FIELDS).is_ok()
    );
    for (i, a) in s.actors.iter().enumerate() {
        prop_assert_eq!(
            agent_accepted(a, stamp),
            agent_ok(a, stamp, &actor_fields(i)).is_ok(),
            "actor {}",
            i
        );
    }
    let rl = s.route.num_lanes;
    prop_assert_eq!(goal_accepted(&s.goal, rl), goal_ok(&s.goal, rl).is_ok());
    let nl = (s.header.num_lanes as usize).min(MAX_LANES);
    for (i, l) in s.lanes.iter().enumerate() {
        prop_assert_eq!(
            lane_accepted(l, i, nl),
            lane_ok(l, i, nl).is_ok(),
            "lane {}",
            i
        );
    }
    for (i, b) in s.boundaries.iter().enumerate() {
        prop_assert_eq!(
            boundary_accepted(b),
            boundary_ok(b, i).is_ok(),
            "boundary {}",
            i
        );
    }
    prop_assert_eq!(route_accepted(&s.route, nl), route_ok(&s.route, nl).is_ok());
    for (i, o) in s.obstacles.iter().enumerate() {
        let one = std::slice::from_ref(o);
        prop_assert_eq!(obstacles_accepted(one), obstacle_ok(o, i).is_ok());
    }
    prop_assert_eq!(
        prev_plan_accepted(&s.prev_plan, stamp),
        prev_plan_ok(&s.prev_plan, stamp).is_ok()
    );
    Ok(())
}

/// The SSE and the portable `Within4` agree on rows of boundary values and
/// random bit patterns, against the pose and waypoint bounds.
#[cfg(all(target_arch = "x86_64", target_feature = "sse"))]
#[test]
fn sse_and_portable_lanes_agree() {
    use super::lanes::{Portable4, Sse4};
    let floats = interesting_f32();
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let bounds = [
        (POSE_LO, POSE_HI),
        (WAYPOINT_LO[0], WAYPOINT_HI[0]),
        (WAYPOINT_LO[1], WAYPOINT_HI[1]),
    ];
    for _ in 0..20_000 {
        let (lo, hi) = bounds[next() as usize % bounds.len()];
        let (mut sse, mut portable) = (Sse4::new(), Portable4::new());
        for _ in 0..1 + next() % 4 {
            let v: [f32; 4] = std::array::from_fn(|_| {
                let r = next();
                if r % 2 == 0 {
                    floats[(r >> 1) as usize % floats.len()]
                } else {
                    f32::from_bits((r >> 32) as u32)
                }
            });
            sse = sse.row(v, lo, hi);
            portable = portable.row(v, lo, hi);
            assert_eq!(sse.all(), portable.all(), "{v:?} in {lo:?}..{hi:?}");
        }
    }
}

#[test]
fn bases_are_valid() {
    for b in bases() {
        assert_eq!(validate(&b.snap), Ok(()));
        check(&b.snap).unwrap();
        assert!(b.live_floats.len() >= 8 && b.live_bytes.len() >= 20);
    }
}

/// One interesting value at a time in every float slot, and one small count
/// or code in every byte and 16-bit slot, of a dense scene, the point-goal
/// scene and the sparse highway scene.
#[test]
fn every_slot_with_every_boundary_value_agrees() {
    let floats = interesting_f32();
    let mut rejected = 0usize;
    // Past the fourth predicted mode the bytes are unread by construction.
    let swept =
        std::mem::offset_of!(SceneSnapshot, modes) + 4 * std::mem::size_of::<PredictedMode>();
    for base in [2, 6, 5, 7].map(|i| &bases()[i].snap) {
        let mut s = base.clone();
        for off in (0..swept).step_by(4) {
            let saved: [u8; 4] = bytes_mut(&mut s)[off..off + 4].try_into().unwrap();
            for &v in &floats {
                bytes_mut(&mut s)[off..off + 4].copy_from_slice(&v.to_ne_bytes());
                check(&s).unwrap_or_else(|e| panic!("float {v} at {off}: {e}"));
                rejected += validate(&s).is_err() as usize;
            }
            bytes_mut(&mut s)[off..off + 4].copy_from_slice(&saved);
        }
        for off in 0..swept {
            for &v in &SMALL {
                let saved = bytes_mut(&mut s)[off..(off + 2).min(SIZE)].to_vec();
                bytes_mut(&mut s)[off] = v as u8;
                check(&s).unwrap_or_else(|e| panic!("byte {v} at {off}: {e}"));
                if off % 2 == 0 {
                    bytes_mut(&mut s)[off..off + 2].copy_from_slice(&v.to_ne_bytes());
                    check(&s).unwrap_or_else(|e| panic!("u16 {v} at {off}: {e}"));
                }
                bytes_mut(&mut s)[off..off + saved.len()].copy_from_slice(&saved);
            }
        }
        assert_eq!(*s, **base);
    }
    assert!(
        rejected > 10_000,
        "the sweep must actually hit fields: {rejected}"
    );
}

/// One corruption of a snapshot.
#[derive(Debug, Clone)]
enum Corruption {
    /// An interesting float (index into [`interesting_f32`]) at a 4-aligned offset.
    Float(usize, usize),
    /// A small count or code in one byte.
    Byte(usize, u16),
    /// A small count or code in a 16-bit slot.
    Half(usize, u16),
    /// Any byte anywhere.
    Raw(usize, u8),
    /// An interesting float in a live float slot: (field group, slot in
    /// it, both taken modulo the lengths; value index).
    LiveFloat(usize, usize, usize),
    /// A small count or code in a live byte (field group, byte in it).
    LiveByte(usize, usize, u16),
    /// A history stamp of agent (0 = ego, 1.. = actor) and pose, rewritten
    /// relative to its neighbour or the snapshot stamp.
    Stamp(usize, usize, u8),
}

fn corruption() -> impl Strategy<Value = Corruption> {
    let nf = interesting_f32().len();
    let small = proptest::sample::select(SMALL.to_vec());
    prop_oneof![
        3 => (0..SIZE / 4, 0..nf).prop_map(|(o, v)| Corruption::Float(o * 4, v)),
        1 => (0..SIZE, small.clone()).prop_map(|(o, v)| Corruption::Byte(o, v)),
        1 => (0..SIZE / 2, small.clone()).prop_map(|(o, v)| Corruption::Half(o * 2, v)),
        1 => (0..SIZE, any::<u8>()).prop_map(|(o, v)| Corruption::Raw(o, v)),
        3 => (any::<usize>(), any::<usize>(), 0..nf).prop_map(|(f, i, v)| Corruption::LiveFloat(f, i, v)),
        2 => (any::<usize>(), any::<usize>(), small.clone()).prop_map(|(f, i, v)| Corruption::LiveByte(f, i, v)),
        2 => (0..=MAX_ACTORS, 0..MAX_HISTORY, 0u8..8).prop_map(|(a, j, op)| Corruption::Stamp(a, j, op)),
    ]
}

fn apply(s: &mut SceneSnapshot, base: &Base, c: &Corruption) {
    match *c {
        Corruption::LiveFloat(f, i, v) => {
            let group = &base.live_floats[f % base.live_floats.len()];
            apply(s, base, &Corruption::Float(group[i % group.len()], v));
        }
        Corruption::LiveByte(f, i, v) => {
            let group = &base.live_bytes[f % base.live_bytes.len()];
            bytes_mut(s)[group[i % group.len()]] = v as u8;
        }
        Corruption::Float(o, v) => {
            let v = interesting_f32()[v];
            bytes_mut(s)[o..o + 4].copy_from_slice(&v.to_ne_bytes());
        }
        Corruption::Byte(o, v) => bytes_mut(s)[o] = v as u8,
        Corruption::Half(o, v) => bytes_mut(s)[o..o + 2].copy_from_slice(&v.to_ne_bytes()),
        Corruption::Raw(o, v) => bytes_mut(s)[o] = v,
        Corruption::Stamp(a, j, op) => {
            let stamp = s.header.stamp_ns;
            let agent = if a == 0 {
                &mut s.ego
            } else {
                &mut s.actors[a - 1]
            };
            let prev = if j > 0 {
                agent.history[j - 1].stamp_ns
            } else {
                0
            };
            let here = &mut agent.history[j].stamp_ns;
            *here = match op {
                0 => prev,
                1 => prev.wrapping_sub(1),
                2 => prev.wrapping_add(1),
                3 => stamp,
                4 => stamp + 1,
                5 => 0,
                6 => u64::MAX,
                _ => here.wrapping_add(1),
            };
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10_000))]

    /// 1–4 random corruptions of a random base, about half aimed at live
    /// slots: same verdict, reason, field and index from both validators
    /// (several corruptions test which problem counts as the first).
    #[test]
    fn random_corruptions_agree_with_detailed(
        base in 0..7usize,
        cs in proptest::collection::vec(corruption(), 1..5),
    ) {
        let base = &bases()[base];
        let mut s = base.snap.clone();
        for c in &cs {
            apply(&mut s, base, c);
        }
        check(&s)?;
    }
}

/// The daemon's copy of a real request into a slot full of garbage from
/// earlier requests: accepted, and the same scene on everything read.
#[test]
fn copy_into_a_stale_slot_is_the_request() {
    for n in [0usize, 8, 64] {
        let mut scene = dense_scene(n, 7);
        scene.prev_plan = vec![crate::Waypoint::default(); 3];
        let src = scene.to_snapshot(FILE_STAMP_NS, FILE_STAMP_NS + 1).unwrap();
        let mut dst = SceneSnapshot::new_boxed();
        bytes_mut(&mut dst).fill(0xff);
        assert_eq!(copy_validated(&src, &mut dst), Ok(()), "n = {n}");
        assert_eq!(
            crate::Scene::from_snapshot(&dst).unwrap(),
            crate::Scene::from_snapshot(&src).unwrap()
        );
    }
}

/// Counts far past capacity are refused on the header, before anything
/// counted is read.
#[test]
fn copy_refuses_hostile_counts() {
    let base = highway_scene(2, 1)
        .to_snapshot(FILE_STAMP_NS, FILE_STAMP_NS + 1)
        .unwrap();
    for f in [
        |s: &mut SceneSnapshot| s.header.num_actors = u16::MAX,
        |s: &mut SceneSnapshot| s.header.num_lanes = u8::MAX,
        |s: &mut SceneSnapshot| s.prev_plan.num_waypoints = u16::MAX,
    ] {
        let mut src = base.clone();
        f(&mut src);
        let mut dst = SceneSnapshot::new_boxed();
        let v = copy_validated(&src, &mut dst);
        assert!(v.is_err());
        assert_eq!(v, validate_detailed(&src));
    }
}
