//! Hand-written SVG: an episode strip like the paper's figures (ego green
//! with its plan, actors blue with their predicted reactions, goal cyan) and
//! the λ trade-off plot of `planner-sim sweep`.

use crate::episode::Frame;
use crate::geom::{Obb, V2};
use crate::scenario::GoalDef;
use crate::world::World;
use std::fmt::Write as _;

/// Pixels per metre in the strip.
const SCALE: f64 = 5.0;
/// Panel size in metres.
const VIEW: (f64, f64) = (90.0, 60.0);

struct Panel {
    center: V2,
    ox: f64,
}

impl Panel {
    fn px(&self, p: V2) -> (f64, f64) {
        (
            self.ox + (p.x - self.center.x + VIEW.0 / 2.0) * SCALE,
            (VIEW.1 / 2.0 - (p.y - self.center.y)) * SCALE + 20.0,
        )
    }
    fn path(&self, pts: &[V2]) -> String {
        let mut d = String::new();
        for (i, p) in pts.iter().enumerate() {
            let (x, y) = self.px(*p);
            let _ = write!(d, "{}{x:.1},{y:.1} ", if i == 0 { "M" } else { "L" });
        }
        d
    }
    fn poly(&self, b: &Obb) -> String {
        b.corners()
            .iter()
            .map(|c| {
                let (x, y) = self.px(*c);
                format!("{x:.1},{y:.1}")
            })
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// An SVG strip of `frames` at the given times (s): one panel per time,
/// each centred on the ego.
pub fn strip(
    title: &str,
    world: &World,
    goal: &GoalDef,
    frames: &[Frame],
    times: &[f64],
) -> String {
    let (lanes, obstacles) = (&world.lanes, &world.obstacles);
    let pw = VIEW.0 * SCALE;
    let ph = VIEW.1 * SCALE + 20.0;
    let total_w = pw * times.len() as f64 + 10.0 * (times.len().saturating_sub(1)) as f64;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{total_w:.0}" height="{:.0}" font-family="sans-serif" font-size="12">"#,
        ph + 20.0
    );
    let _ = writeln!(
        s,
        r#"<text x="4" y="{:.0}">{}</text>"#,
        ph + 14.0,
        xml(title)
    );
    for (k, &t) in times.iter().enumerate() {
        let Some(f) = frames.iter().find(|f| f.t + 1e-6 >= t).or(frames.last()) else {
            continue;
        };
        let p = Panel {
            center: f.ego.center,
            ox: k as f64 * (pw + 10.0),
        };
        let _ = writeln!(
            s,
            r##"<svg x="{:.0}" y="0" width="{pw:.0}" height="{ph:.0}"><rect x="0" y="0" width="{pw:.0}" height="{ph:.0}" fill="#f4f4f0"/>"##,
            p.ox
        );
        let p = Panel { ox: 0.0, ..p };
        for l in lanes {
            let d = p.path(l.line.points());
            let _ = writeln!(
                s,
                r##"<path d="{d}" fill="none" stroke="#d6d6d6" stroke-width="{:.1}" stroke-linejoin="round"/><path d="{d}" fill="none" stroke="#ffffff" stroke-width="1" stroke-dasharray="6 6"/>"##,
                2.0 * l.half_width * SCALE
            );
        }
        match goal {
            GoalDef::Point { x, y, radius_m } => {
                let (cx, cy) = p.px(V2::new(*x, *y));
                let _ = writeln!(
                    s,
                    r##"<circle cx="{cx:.1}" cy="{cy:.1}" r="{:.1}" fill="#00cccc" fill-opacity="0.35" stroke="#00aaaa"/>"##,
                    radius_m * SCALE
                );
            }
            GoalDef::Lane { lane, .. } => {
                if let Some(l) = lanes.iter().find(|l| &l.name == lane) {
                    let _ = writeln!(
                        s,
                        r##"<path d="{}" fill="none" stroke="#00cccc" stroke-width="3" stroke-opacity="0.8"/>"##,
                        p.path(l.line.points())
                    );
                }
            }
            GoalDef::Route { from_s, .. } => {
                let last = world.route.last();
                if let Some(l) = lanes.iter().find(|l| Some(&l.name) == last) {
                    let pts = l.line.offset_points(0.0, *from_s, f64::INFINITY);
                    let _ = writeln!(
                        s,
                        r##"<path d="{}" fill="none" stroke="#00cccc" stroke-width="3" stroke-opacity="0.8"/>"##,
                        p.path(&pts)
                    );
                }
            }
        }
        for b in &world.boundaries {
            let mut pts = b.points.clone();
            if b.closed {
                pts.push(b.points[0]);
            }
            let _ = writeln!(
                s,
                r##"<path d="{}" fill="none" stroke="#c03020" stroke-width="2"/>"##,
                p.path(&pts)
            );
        }
        for o in obstacles {
            let _ = writeln!(s, r##"<polygon points="{}" fill="#555"/>"##, p.poly(o));
        }
        for (_, prob, pts) in &f.predictions {
            let _ = writeln!(
                s,
                r##"<path d="{}" fill="none" stroke="#2060ff" stroke-width="1.5" stroke-opacity="{:.2}"/>"##,
                p.path(pts),
                0.25 + 0.75 * prob.clamp(0.0, 1.0)
            );
        }
        for (_, b) in &f.actors {
            let _ = writeln!(
                s,
                r##"<polygon points="{}" fill="#3070e0" stroke="#103080"/>"##,
                p.poly(b)
            );
        }
        if !f.plan.is_empty() {
            let mut pts = vec![f.ego.center];
            pts.extend_from_slice(&f.plan);
            let _ = writeln!(
                s,
                r##"<path d="{}" fill="none" stroke="#10a010" stroke-width="2.5"/>"##,
                p.path(&pts)
            );
        }
        let _ = writeln!(
            s,
            r##"<polygon points="{}" fill="#30c030" stroke="#106010"/>"##,
            p.poly(&f.ego)
        );
        let _ = writeln!(s, r#"<text x="6" y="14">t = {:.1} s</text></svg>"#, f.t);
    }
    s.push_str("</svg>\n");
    s
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// One line of the trade-off plot: (label, [(x, y, point label)]).
pub type Series = (String, Vec<(f64, f64, String)>);

/// A scatter-with-lines plot per panel; each panel is (title, x label,
/// y label, series).
pub fn tradeoff_plot(panels: &[(String, String, String, Vec<Series>)]) -> String {
    let (w, h, m) = (420.0, 320.0, 50.0);
    let colors = [
        "#10a010", "#e07010", "#3070e0", "#a030c0", "#c03030", "#707070",
    ];
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{h:.0}" font-family="sans-serif" font-size="11">"#,
        w * panels.len() as f64
    );
    for (k, (title, xl, yl, series)) in panels.iter().enumerate() {
        let ox = k as f64 * w;
        let pts = series.iter().flat_map(|(_, p)| p.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (0.0f64, 1.0f64, 0.0f64, 1.0f64);
        for (x, y, _) in pts {
            x1 = x1.max(*x);
            y1 = y1.max(*y);
            x0 = x0.min(*x);
            y0 = y0.min(*y);
        }
        x1 *= 1.1;
        y1 = (y1 * 1.1).min(105.0).max(y1);
        let px = |x: f64| ox + m + (x - x0) / (x1 - x0) * (w - 2.0 * m);
        let py = |y: f64| h - m - (y - y0) / (y1 - y0) * (h - 2.0 * m);
        let _ = writeln!(
            s,
            r##"<rect x="{:.0}" y="{m:.0}" width="{:.0}" height="{:.0}" fill="none" stroke="#999"/><text x="{:.0}" y="20">{}</text><text x="{:.0}" y="{:.0}">{}</text><text x="{:.0}" y="{:.0}" transform="rotate(-90 {:.0} {:.0})">{}</text>"##,
            ox + m,
            w - 2.0 * m,
            h - 2.0 * m,
            ox + m,
            xml(title),
            ox + w / 2.0 - 40.0,
            h - 12.0,
            xml(xl),
            ox + 14.0,
            h / 2.0 + 40.0,
            ox + 14.0,
            h / 2.0 + 40.0,
            xml(yl)
        );
        for i in 0..=4 {
            let (xv, yv) = (
                x0 + (x1 - x0) * i as f64 / 4.0,
                y0 + (y1 - y0) * i as f64 / 4.0,
            );
            let _ = writeln!(
                s,
                r##"<text x="{:.0}" y="{:.0}" fill="#666">{xv:.1}</text><text x="{:.0}" y="{:.0}" fill="#666">{yv:.0}</text>"##,
                px(xv) - 8.0,
                h - m + 14.0,
                ox + m - 28.0,
                py(yv) + 4.0
            );
        }
        for (j, (name, p)) in series.iter().enumerate() {
            let c = colors[j % colors.len()];
            let d: Vec<String> = p
                .iter()
                .enumerate()
                .map(|(i, (x, y, _))| {
                    format!(
                        "{}{:.1},{:.1}",
                        if i == 0 { "M" } else { "L" },
                        px(*x),
                        py(*y)
                    )
                })
                .collect();
            let _ = writeln!(
                s,
                r##"<path d="{}" fill="none" stroke="{c}" stroke-width="1.5"/><text x="{:.0}" y="{:.0}" fill="{c}">{}</text>"##,
                d.join(" "),
                ox + w - m - 90.0,
                m + 14.0 + 14.0 * j as f64,
                xml(name)
            );
            for (x, y, label) in p {
                let _ = writeln!(
                    s,
                    r##"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{c}"/><text x="{:.1}" y="{:.1}" fill="{c}" font-size="9">{}</text>"##,
                    px(*x),
                    py(*y),
                    px(*x) + 4.0,
                    py(*y) - 4.0,
                    xml(label)
                );
            }
        }
    }
    s.push_str("</svg>\n");
    s
}
