//! Where the recorded true futures leave "their lane" as the out-of-lane
//! feature sees it. At each of the three lane probes of every actor's true
//! future, the squared distance beyond the lane's edge of the nearest lane
//! segment running the actor's way, among all the scene's lanes, measured
//! two ways:
//!
//! * `to segment`: the distance to the nearest segment, uncapped (the
//!   feature before lane ends were told apart: past a lane's clipped end
//!   this is the distance to its end point);
//! * `feature`: as `out_of_lane` measures it now — a lane continued
//!   straight past its first and last points, nothing charged where that
//!   continuation is the nearest lane, the distance capped at
//!   `LANE_OFFSET_CAP_M`.
//!
//! Split by cause: whether the probe lies past a lane's end (the nearest
//! lane is such a continuation), and whether the actor at the present is
//! on a lane of its way (within its edge), past a lane's end, or off every
//! lane. Means are over all probes, m² (the feature is the mean of three
//! probes, so the same mean per actor).
//!
//! ```sh
//! cargo run --release -p rp-train --example lane_truths -- rec/eval [EVERY]
//! ```

use glam::Vec2;
use rp_planner::details::energy::{
    beyond_lane_end, lane_probes, LaneSeg, LANE_DIRECTION_COS, LANE_EDGE_SLACK_M, LANE_OFFSET_CAP_M,
};
use rp_planner::details::geometry::point_segment_distance_sq;
use rp_planner::{Engine, EngineConfig};
use rp_proto::record::{recording_files, RecordReader};

/// The nearest lane of the way `dir`: (distance to the nearest segment,
/// its half width, the feature's distance, its half width, whether that
/// is a lane continued past an end).
fn nearest_same(
    lanes: &[(Vec<Vec2>, f32)],
    p: Vec2,
    dir: Vec2,
) -> Option<(f32, f32, f32, f32, bool)> {
    let (mut seg_d2, mut seg_hw) = (f32::INFINITY, 0.0);
    let (mut ool, mut ool_hw, mut ool_open) = (f32::INFINITY, 0.0, false);
    for (pts, hw) in lanes {
        let n = pts.len();
        for (i, w) in pts.windows(2).enumerate() {
            let seg = w[1] - w[0];
            let dot = seg.dot(dir);
            let c2 = LANE_DIRECTION_COS * LANE_DIRECTION_COS;
            if dot < 0.0 || dot * dot < c2 * seg.length_squared() {
                continue;
            }
            let d2 = point_segment_distance_sq(p, w[0], w[1]);
            if d2 < seg_d2 {
                (seg_d2, seg_hw) = (d2, *hw);
            }
            let sg = LaneSeg {
                a: w[0],
                b: w[1],
                half_width: *hw,
                first: i == 0,
                last: i + 2 == n,
                ..LaneSeg::default()
            };
            let (e2, open) = match beyond_lane_end(p, &sg) {
                Some(l2) => (l2, true),
                None => (d2, false),
            };
            if e2 < ool {
                (ool, ool_hw, ool_open) = (e2, *hw, open);
            }
        }
    }
    seg_d2
        .is_finite()
        .then(|| (seg_d2.sqrt(), seg_hw, ool.sqrt(), ool_hw, ool_open))
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let dir = args
        .next()
        .ok_or_else(|| anyhow::anyhow!("usage: lane_truths DIR [EVERY]"))?;
    let every: usize = args.next().map_or(Ok(64), |s| s.parse())?;
    let mut eng = Engine::new(EngineConfig::default())?;
    let names = [
        "on a lane, probe on it",
        "on a lane, probe past an end",
        "starts past a lane's end",
        "starts off its lanes",
        "no lane of its way",
    ];
    let mut count = [0usize; 5];
    let mut old = [0.0f64; 5];
    let mut new = [0.0f64; 5];
    let mut probes = 0usize;
    for f in recording_files(std::path::Path::new(&dir))? {
        for fr in RecordReader::open(&f)?
            .read_all()?
            .into_iter()
            .step_by(every.max(1))
        {
            let Ok(inp) = eng.scene_inputs(&fr.scene) else {
                continue;
            };
            let t = inp.params.model.horizon as usize;
            if fr.min_future_len() < t {
                continue;
            }
            let m = inp.map;
            let lanes: Vec<(Vec<Vec2>, f32)> = (0..m.lanes.len())
                .map(|i| (m.lane(i).to_vec(), m.lanes[i].half_width))
                .collect();
            if lanes.is_empty() {
                continue;
            }
            let tf = inp.frame;
            for init in inp.inits.iter().skip(1) {
                let Some(fut) = fr.futures.iter().find(|a| a.id == init.id) else {
                    continue;
                };
                let hw = 0.5 * init.width;
                let edge_of = |half: f32| (half - hw).max(0.0) + LANE_EDGE_SLACK_M;
                let p0 = Vec2::new(init.x, init.y);
                let h0 = Vec2::new(init.heading.cos(), init.heading.sin());
                let start = match nearest_same(&lanes, p0, h0) {
                    Some((_, _, d, half, open)) if open || d > edge_of(half) => {
                        if open {
                            2
                        } else {
                            3
                        }
                    }
                    Some(_) => 0,
                    None => 4,
                };
                for step in lane_probes(t) {
                    let q = &fut.poses[step];
                    let p = tf.to_local(Vec2::new(q.x, q.y));
                    let h = q.heading - tf.heading;
                    probes += 1;
                    let Some((ds, hs, d, half, open)) =
                        nearest_same(&lanes, p, Vec2::new(h.cos(), h.sin()))
                    else {
                        count[4] += 1;
                        continue;
                    };
                    let c = match start {
                        0 if open => 1,
                        s => s,
                    };
                    let e_old = (ds - edge_of(hs)).max(0.0);
                    let e_new = if open {
                        0.0
                    } else {
                        (d.min(LANE_OFFSET_CAP_M) - edge_of(half)).max(0.0)
                    };
                    count[c] += 1;
                    old[c] += (e_old * e_old) as f64;
                    new[c] += (e_new * e_new) as f64;
                }
            }
        }
    }
    let n = probes.max(1) as f64;
    println!("{probes} probes of actors' true futures; mean squared excess, m²");
    println!(
        "{:<30} {:>8} {:>12} {:>10}",
        "cause", "probes", "to segment", "feature"
    );
    for c in 0..5 {
        println!(
            "{:<30} {:>8} {:>12.3} {:>10.3}",
            names[c],
            count[c],
            old[c] / n,
            new[c] / n
        );
    }
    println!(
        "{:<30} {:>8} {:>12.3} {:>10.3}",
        "all",
        probes,
        old.iter().sum::<f64>() / n,
        new.iter().sum::<f64>() / n
    );
    Ok(())
}
