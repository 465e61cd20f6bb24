//! A self-contained HTML page that shows a plan's arrangements in 3-D, for a browser with no
//! network: the meshes and poses are embedded as JSON and drawn by a small canvas renderer in
//! the page itself (no WebGL, no library, no download).
//!
//! **Owns:** [`ViewerObject`], [`ViewerFrame`], [`viewer_html`]. Why its own renderer: the demo
//! must open offline on a lab machine, and a page that fetches three.js from a CDN does not.

use regrasp::geometry::Pose;
use regrasp::shapes::TriangleMesh;
use serde_json::json;

/// One object of the page: its surface in its own frame and a colour.
pub struct ViewerObject<'a> {
    /// Its id, shown in the legend.
    pub id: &'a str,
    /// Its surface, object frame, m.
    pub mesh: &'a TriangleMesh,
    /// Fill colour, sRGB 0–255.
    pub color: [u8; 3],
}

/// One arrangement: every object's pose (world frame, in the objects' order) and where the hand
/// is, if it matters there.
pub struct ViewerFrame {
    /// What the frame shows (`after step 1: the spoon on the table`).
    pub label: String,
    /// Each object's pose in the world.
    pub poses: Vec<Pose>,
    /// The TCP in the world, drawn as its axes (approach blue).
    pub tcp: Option<Pose>,
}

/// Distinct fill colours for up to six objects, then repeating.
pub const PALETTE: [[u8; 3]; 6] = [
    [214, 118, 62],
    [82, 132, 196],
    [108, 170, 96],
    [190, 160, 70],
    [150, 110, 180],
    [120, 120, 120],
];

/// The page: `title`, the `objects`, and one view per frame (buttons and ←/→ step through them;
/// drag turns the view, the wheel zooms).
pub fn viewer_html(title: &str, objects: &[ViewerObject<'_>], frames: &[ViewerFrame]) -> String {
    // 0.1 mm is finer than any mesh here and keeps the page small.
    let round = |x: f64| (x * 1e4).round() / 1e4;
    let matrix = |p: &Pose| -> Vec<f64> {
        let m = p.to_homogeneous();
        (0..4)
            .flat_map(|r| (0..4).map(move |c| (r, c)))
            .map(|(r, c)| (m[(r, c)] * 1e6).round() / 1e6)
            .collect()
    };
    let data = json!({
        "title": title,
        "objects": objects.iter().map(|o| json!({
            "id": o.id,
            "color": o.color,
            "vertices": o.mesh.vertices.iter().flat_map(|v| [round(v.x), round(v.y), round(v.z)]).collect::<Vec<_>>(),
            "faces": o.mesh.faces.iter().flatten().collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "frames": frames.iter().map(|f| json!({
            "label": f.label,
            "poses": f.poses.iter().map(matrix).collect::<Vec<_>>(),
            "tcp": f.tcp.as_ref().map(matrix),
        })).collect::<Vec<_>>(),
    });
    // `</` would end the script element early; `<\/` is the same JSON string.
    let data = data.to_string().replace("</", "<\\/");
    PAGE.replace("__TITLE__", &escape_html(title))
        .replace("__DATA__", &data)
}

fn escape_html(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

const PAGE: &str = r##"<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>__TITLE__</title>
<style>
  body { margin: 0; font: 14px sans-serif; background: #f4f4f2; color: #222; }
  header { padding: 8px 12px; display: flex; gap: 12px; align-items: center; flex-wrap: wrap; }
  #label { font-weight: bold; }
  #legend span { margin-right: 10px; }
  canvas { display: block; width: 100vw; height: calc(100vh - 48px); cursor: grab; }
</style>
</head>
<body>
<header>
  <button id="prev">&larr;</button><button id="next">&rarr;</button>
  <span id="count"></span><span id="label"></span><span id="legend"></span>
  <span style="color:#777">drag: turn · wheel: zoom · world frame, table z = 0 · hand: x red, y green, approach blue</span>
</header>
<canvas id="view"></canvas>
<script id="data" type="application/json">__DATA__</script>
<script>
"use strict";
const data = JSON.parse(document.getElementById("data").textContent);
const canvas = document.getElementById("view");
const ctx = canvas.getContext("2d");
let frame = 0, yaw = -0.9, pitch = 0.45, dist = 0.9;
const apply = (m, x, y, z) => [m[0]*x + m[1]*y + m[2]*z + m[3], m[4]*x + m[5]*y + m[6]*z + m[7], m[8]*x + m[9]*y + m[10]*z + m[11]];
// The view turns about the centre of the first arrangement.
const centre = (() => {
  let s = [0, 0, 0], n = 0;
  data.objects.forEach((o, k) => {
    const m = data.frames[0].poses[k];
    for (let i = 0; i < o.vertices.length; i += 3) {
      const p = apply(m, o.vertices[i], o.vertices[i + 1], o.vertices[i + 2]);
      s[0] += p[0]; s[1] += p[1]; s[2] += p[2]; n++;
    }
  });
  return n ? s.map(v => v / n) : s;
})();
document.getElementById("legend").innerHTML = data.objects
  .map(o => `<span style="color:rgb(${o.color})">&#9632; ${o.id}</span>`).join("");
function draw() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  ctx.fillStyle = "#f4f4f2"; ctx.fillRect(0, 0, w, h);
  const d = [Math.cos(pitch) * Math.cos(yaw), Math.cos(pitch) * Math.sin(yaw), Math.sin(pitch)];
  const r = [Math.sin(yaw), -Math.cos(yaw), 0];
  const u = [r[1]*d[2] - r[2]*d[1], r[2]*d[0] - r[0]*d[2], r[0]*d[1] - r[1]*d[0]];
  const f = 1.2 * h;
  const project = p => {
    const q = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
    const z = dist - (q[0]*d[0] + q[1]*d[1] + q[2]*d[2]);
    return [w / 2 + f * (q[0]*r[0] + q[1]*r[1] + q[2]*r[2]) / z, h / 2 - f * (q[0]*u[0] + q[1]*u[1] + q[2]*u[2]) / z, z];
  };
  const line = (a, b, colour) => {
    const pa = project(a), pb = project(b);
    if (pa[2] <= 0.01 || pb[2] <= 0.01) return;
    ctx.strokeStyle = colour; ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); ctx.stroke();
  };
  // The table: a 1 m grid every 5 cm.
  ctx.lineWidth = 1;
  for (let i = -10; i <= 10; i++) {
    const c = i === 0 ? "#b8b8b0" : "#dcdcd4";
    line([i * 0.05, -0.5, 0], [i * 0.05, 0.5, 0], c);
    line([-0.5, i * 0.05, 0], [0.5, i * 0.05, 0], c);
  }
  const light = [0.3, -0.4, 0.87];
  const tris = [];
  const fr = data.frames[frame];
  data.objects.forEach((o, k) => {
    const m = fr.poses[k];
    const world = [], screen = [];
    for (let i = 0; i < o.vertices.length; i += 3) {
      const p = apply(m, o.vertices[i], o.vertices[i + 1], o.vertices[i + 2]);
      world.push(p); screen.push(project(p));
    }
    for (let i = 0; i < o.faces.length; i += 3) {
      const a = o.faces[i], b = o.faces[i + 1], c = o.faces[i + 2];
      const sa = screen[a], sb = screen[b], sc = screen[c];
      if (sa[2] <= 0.01 || sb[2] <= 0.01 || sc[2] <= 0.01) continue;
      const pa = world[a], pb = world[b], pc = world[c];
      const e1 = [pb[0]-pa[0], pb[1]-pa[1], pb[2]-pa[2]], e2 = [pc[0]-pa[0], pc[1]-pa[1], pc[2]-pa[2]];
      const n = [e1[1]*e2[2] - e1[2]*e2[1], e1[2]*e2[0] - e1[0]*e2[2], e1[0]*e2[1] - e1[1]*e2[0]];
      const len = Math.hypot(n[0], n[1], n[2]) || 1;
      const shade = 0.35 + 0.65 * Math.abs((n[0]*light[0] + n[1]*light[1] + n[2]*light[2]) / len);
      const col = o.color.map(v => Math.round(v * shade));
      tris.push([(sa[2] + sb[2] + sc[2]) / 3, sa, sb, sc, `rgb(${col})`]);
    }
  });
  // Painter's order: far triangles first.
  tris.sort((x, y) => y[0] - x[0]);
  for (const [, a, b, c, col] of tris) {
    ctx.fillStyle = col; ctx.strokeStyle = col;
    ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.lineTo(c[0], c[1]); ctx.closePath();
    ctx.fill(); ctx.stroke();
  }
  if (fr.tcp) {
    const t = fr.tcp, o = [t[3], t[7], t[11]];
    ctx.lineWidth = 3;
    [["#d03030", 0], ["#30a030", 1], ["#3050d0", 2]].forEach(([c, j]) =>
      line(o, [o[0] + 0.06 * t[j], o[1] + 0.06 * t[4 + j], o[2] + 0.06 * t[8 + j]], c));
    ctx.lineWidth = 1;
  }
  document.getElementById("count").textContent = `${frame + 1} / ${data.frames.length}`;
  document.getElementById("label").textContent = fr.label;
}
const step = k => { frame = Math.max(0, Math.min(data.frames.length - 1, frame + k)); draw(); };
document.getElementById("prev").onclick = () => step(-1);
document.getElementById("next").onclick = () => step(1);
document.addEventListener("keydown", e => { if (e.key === "ArrowLeft") step(-1); if (e.key === "ArrowRight") step(1); });
let drag = null;
canvas.addEventListener("mousedown", e => { drag = [e.clientX, e.clientY]; });
window.addEventListener("mouseup", () => { drag = null; });
window.addEventListener("mousemove", e => {
  if (!drag) return;
  yaw -= (e.clientX - drag[0]) * 0.01;
  pitch = Math.max(-0.2, Math.min(1.5, pitch + (e.clientY - drag[1]) * 0.01));
  drag = [e.clientX, e.clientY]; draw();
});
canvas.addEventListener("wheel", e => { e.preventDefault(); dist = Math.max(0.2, Math.min(4, dist * Math.exp(e.deltaY * 0.001))); draw(); }, { passive: false });
window.addEventListener("resize", draw);
draw();
</script>
</body>
</html>
"##;

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn the_page_embeds_every_frame_and_needs_no_network() {
        let mesh = TriangleMesh {
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(0.1, 0.0, 0.0),
                Point3::new(0.0, 0.1, 0.0),
            ],
            faces: vec![[0, 1, 2]],
        };
        let objects = [ViewerObject {
            id: "spoon</script>",
            mesh: &mesh,
            color: PALETTE[0],
        }];
        let frames = [
            ViewerFrame {
                label: "start".into(),
                poses: vec![Pose::translation(0.0, 0.0, 0.15)],
                tcp: Some(Pose::translation(0.0, 0.0, 0.2)),
            },
            ViewerFrame {
                label: "after step 1".into(),
                poses: vec![Pose::identity()],
                tcp: None,
            },
        ];
        let html = viewer_html("demo <seed 0>", &objects, &frames);
        // Offline: nothing is fetched.
        for external in ["http://", "https://", "src=", "<link"] {
            assert!(!html.contains(external), "the page refers to `{external}`");
        }
        assert!(html.contains("<title>demo &lt;seed 0&gt;</title>"));
        // The data block parses back, whole, even with `</script>` inside a name.
        let start = html.find(r#"type="application/json">"#).unwrap() + r#"type="application/json">"#.len();
        let end = start + html[start..].find("</script>").unwrap();
        let data: serde_json::Value = serde_json::from_str(&html[start..end]).unwrap();
        assert_eq!(data["objects"][0]["id"], "spoon</script>");
        assert_eq!(data["objects"][0]["faces"].as_array().map(Vec::len), Some(3));
        assert_eq!(data["frames"].as_array().map(Vec::len), Some(2));
        // Row-major 4 × 4: the translation's z is element 11.
        assert_eq!(data["frames"][0]["poses"][0][11], 0.15);
        assert_eq!(data["frames"][0]["tcp"][11], 0.2);
        assert!(data["frames"][1]["tcp"].is_null());
    }
}
