//! Pictures for reports, as self-contained SVG: a contact sheet of an episode's key steps (raw
//! view, what the executor was given, the subtask, the graph as a diagram) and a bar chart of
//! success and milestone rates by method.

use crate::error::Result;
use crate::eval::Row;
use crate::record::KeyFrame;
use base64::Engine;
use codegraph_core::{Relation, SemanticGraph};

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn png_href(width: u32, height: u32, rgb: &[u8]) -> Result<String> {
    let png = codegraph_core::encode_png(width, height, codegraph_core::PngColour::Rgb, rgb)?;
    Ok(format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(png)
    ))
}

/// The graph drawn as a small diagram: nodes in a row (hidden ones dashed), `in`/`on` edges as
/// arcs, the held object ringed.
fn graph_diagram(graph: &SemanticGraph, x0: f32, y0: f32, width: f32) -> String {
    let nodes = graph.nodes();
    let n = nodes.len().max(1) as f32;
    let step = width / n;
    let pos = |id: &str| {
        nodes
            .iter()
            .position(|x| x.id.as_str() == id)
            .map(|i| (x0 + step * (i as f32 + 0.5), y0 + 70.0))
    };
    let mut out = String::new();
    // Arcs rise with their span, so nested arcs do not coincide; a label that would land on an
    // earlier one moves up a line.
    let mut labels: Vec<(f32, f32)> = Vec::new();
    for e in graph.edges().iter().filter(|e| e.rel != Relation::Near) {
        if let (Some((ax, ay)), Some((bx, _))) = (pos(e.src.as_str()), pos(e.dst.as_str())) {
            let mid = 0.5 * (ax + bx);
            let colour = if e.rel == Relation::In {
                "#c0392b"
            } else {
                "#2471a3"
            };
            let rise = (24.0 + 0.45 * (bx - ax).abs()).min(110.0);
            let base = ay - 14.0;
            let mut label_y = base - 0.5 * rise - 4.0;
            while labels
                .iter()
                .any(|(x, y)| (x - mid).abs() < 28.0 && (y - label_y).abs() < 11.0)
            {
                label_y -= 12.0;
            }
            labels.push((mid, label_y));
            out.push_str(&format!(
                r#"<path d="M{ax:.0},{base:.0} Q{mid:.0},{:.0} {bx:.0},{base:.0}" fill="none" stroke="{colour}" stroke-width="2" marker-end="url(#arrow)"/><text x="{mid:.0}" y="{label_y:.0}" font-size="11" fill="{colour}" text-anchor="middle">{}</text>"#,
                base - rise,
                e.rel
            ));
        }
    }
    for (i, node) in nodes.iter().enumerate() {
        let (cx, cy) = (x0 + step * (i as f32 + 0.5), y0 + 70.0);
        let fill = match node.attributes.get("color").map(String::as_str) {
            Some("black") => "#333",
            Some("blue") => "#2f55c8",
            Some("red") => "#cc2b2b",
            Some("green") => "#2e9e48",
            Some("yellow") => "#d9c12a",
            Some("pink") => "#e47fb2",
            Some("white") => "#e8e8e2",
            Some("orange") => "#e67e22",
            _ => "#999",
        };
        let dash = if node.visible {
            ""
        } else {
            r#" stroke-dasharray="3,3" fill-opacity="0.35""#
        };
        let held = graph.robot().holding.as_ref() == Some(&node.id);
        out.push_str(&format!(r##"<circle cx="{cx:.0}" cy="{cy:.0}" r="12" fill="{fill}" stroke="#222" stroke-width="1.5"{dash}/>"##));
        if held {
            out.push_str(&format!(r##"<circle cx="{cx:.0}" cy="{cy:.0}" r="17" fill="none" stroke="#e67e22" stroke-width="2.5"/>"##));
        }
        out.push_str(&format!(
            r#"<text x="{cx:.0}" y="{:.0}" font-size="10" text-anchor="middle">{}</text>"#,
            cy + 28.0,
            escape(node.id.as_str())
        ));
    }
    out
}

/// A contact sheet of key frames: one row per key step.
pub fn contact_sheet_svg(title: &str, frames: &[KeyFrame]) -> Result<String> {
    let (img_w, img_h) = (320.0f32, 240.0f32);
    let row_h = img_h + 46.0;
    let width = 2.0 * img_w + 360.0 + 40.0;
    let height = 50.0 + row_h * frames.len() as f32;
    let mut svg = format!(
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" font-family="sans-serif"><defs><marker id="arrow" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="6" markerHeight="6" orient="auto"><path d="M0,0 L10,5 L0,10 z" fill="#444"/></marker></defs><rect width="100%" height="100%" fill="#fafafa"/><text x="16" y="30" font-size="18" font-weight="bold">{}</text>"##,
        escape(title)
    );
    for (k, f) in frames.iter().enumerate() {
        let y = 50.0 + row_h * k as f32;
        let raw = png_href(f.raw.width, f.raw.height, &f.raw.rgb)?;
        svg.push_str(&format!(
            r##"<text x="16" y="{:.0}" font-size="13"><tspan font-weight="bold">step {}</tspan>: {}</text><image x="16" y="{:.0}" width="{img_w:.0}" height="{img_h:.0}" href="{raw}"/><text x="16" y="{:.0}" font-size="10" fill="#666">{}</text>"##,
            y + 14.0,
            f.step,
            escape(&f.subtask),
            y + 20.0,
            y + 32.0 + img_h,
            if f.given.is_some() { "raw shoulder view" } else { "final state (shoulder view)" },
        ));
        if let Some(given) = &f.given {
            let given = png_href(f.raw.width, f.raw.height, given)?;
            svg.push_str(&format!(
                r##"<image x="{:.0}" y="{:.0}" width="{img_w:.0}" height="{img_h:.0}" href="{given}"/><text x="{:.0}" y="{:.0}" font-size="10" fill="#666">what the executor sees</text>"##,
                24.0 + img_w,
                y + 20.0,
                24.0 + img_w,
                y + 32.0 + img_h
            ));
        }
        svg.push_str(&graph_diagram(
            &f.graph,
            40.0 + 2.0 * img_w,
            y + 40.0,
            350.0,
        ));
    }
    svg.push_str("</svg>\n");
    Ok(svg)
}

/// Grouped bars: per task, per method, success (solid, with its Wilson 95 % interval as a
/// whisker) over milestone (pale).
pub fn success_chart_svg(rows: &[Row]) -> String {
    let tasks: Vec<&str> = {
        let mut t: Vec<&str> = rows.iter().map(|r| r.task.as_str()).collect();
        t.dedup();
        t
    };
    let methods = ["codegraph", "markovian", "no-mask"];
    let colours = ["#2e86c1", "#a569bd", "#e67e22"];
    let (bar, gap, plot_h) = (34.0f32, 40.0f32, 220.0f32);
    let group = bar * methods.len() as f32 + gap;
    let width = 80.0 + group * tasks.len() as f32 + 140.0;
    let mut svg = format!(
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="330" font-family="sans-serif"><rect width="100%" height="100%" fill="#fff"/><text x="20" y="24" font-size="16" font-weight="bold">Success (solid, 95 % CI) and milestone (pale) by method</text>"##
    );
    for pct in [0, 25, 50, 75, 100] {
        let y = 40.0 + plot_h * (1.0 - pct as f32 / 100.0);
        svg.push_str(&format!(r##"<line x1="60" x2="{:.0}" y1="{y:.0}" y2="{y:.0}" stroke="#ddd"/><text x="54" y="{:.0}" font-size="10" text-anchor="end">{pct}%</text>"##, width - 130.0, y + 3.0));
    }
    for (t, task) in tasks.iter().enumerate() {
        let gx = 70.0 + group * t as f32;
        for (m, method) in methods.iter().enumerate() {
            let Some(row) = rows.iter().find(|r| r.task == *task && r.method == *method) else {
                continue;
            };
            let x = gx + bar * m as f32;
            let h_m = plot_h * row.milestone_rate as f32;
            let h_s = plot_h * row.success_rate as f32;
            svg.push_str(&format!(
                r#"<rect x="{x:.0}" y="{:.0}" width="{:.0}" height="{h_m:.0}" fill="{}" opacity="0.3"/><rect x="{x:.0}" y="{:.0}" width="{:.0}" height="{h_s:.0}" fill="{}"/><text x="{:.0}" y="{:.0}" font-size="10" text-anchor="middle">{:.0}</text>"#,
                40.0 + plot_h - h_m,
                bar - 4.0,
                colours[m],
                40.0 + plot_h - h_s,
                bar - 4.0,
                colours[m],
                x + 0.5 * (bar - 4.0),
                36.0 + plot_h - h_s,
                100.0 * row.success_rate
            ));
            // The success rate's Wilson 95 % interval as a whisker.
            let [low, high] = row.success_ci95.map(|v| 40.0 + plot_h * (1.0 - v as f32));
            let cx = x + 0.5 * (bar - 4.0);
            svg.push_str(&format!(
                r##"<path d="M{:.1} {high:.1}H{:.1}M{cx:.1} {high:.1}V{low:.1}M{:.1} {low:.1}H{:.1}" stroke="#333" stroke-width="1.2" fill="none"/>"##,
                cx - 4.0,
                cx + 4.0,
                cx - 4.0,
                cx + 4.0
            ));
        }
        svg.push_str(&format!(
            r#"<text x="{:.0}" y="{:.0}" font-size="12" text-anchor="middle">{task}</text>"#,
            gx + 0.5 * (group - gap),
            60.0 + plot_h
        ));
    }
    for (m, method) in methods.iter().enumerate() {
        let y = 50.0 + 20.0 * m as f32;
        svg.push_str(&format!(r#"<rect x="{:.0}" y="{y:.0}" width="12" height="12" fill="{}"/><text x="{:.0}" y="{:.0}" font-size="12">{method}</text>"#, width - 120.0, colours[m], width - 102.0, y + 10.0));
    }
    svg.push_str("</svg>\n");
    svg
}
