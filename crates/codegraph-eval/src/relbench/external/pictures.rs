//! A picture of each disagreement: the scene's views side by side, the subject tinted red and
//! the support (or container) blue, everything else dimmed; and `index.md` listing them with
//! the edge, its class and the conditions that got it wrong.

use super::{Disagreement, ExternalBenchReport, ExternalScene};
use crate::error::{EvalError, Result};
use codegraph_core::{encode_png, PngColour};
use std::fmt::Write as _;
use std::path::Path;

const SUBJECT_RGB: [u8; 3] = [230, 40, 40];
const SUPPORT_RGB: [u8; 3] = [40, 110, 240];
/// Gap between views, pixels.
const GAP_PX: u32 = 4;

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> EvalError + '_ {
    move |source| EvalError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// The views of `scene` side by side with `subject` and `support` marked (instance ids).
fn draw(scene: &ExternalScene, subject: Option<u32>, support: Option<u32>) -> Result<Vec<u8>> {
    let width = (scene.views.iter().map(|v| v.size.0 + GAP_PX).sum::<u32>())
        .saturating_sub(GAP_PX)
        .max(1);
    let height = scene.views.iter().map(|v| v.size.1).max().unwrap_or(1);
    let mut out = vec![255u8; width as usize * height as usize * 3];
    let mut x0 = 0u32;
    for view in &scene.views {
        let (w, h) = view.size;
        let mask_of = |id: Option<u32>| id.and_then(|i| view.masks.get(&i));
        let (a, b) = (mask_of(subject), mask_of(support));
        for y in 0..h {
            for x in 0..w {
                let i = (y as usize * w as usize + x as usize) * 3;
                let px = [view.rgb[i], view.rgb[i + 1], view.rgb[i + 2]];
                let tint = if a.is_some_and(|m| m.get(x, y)) {
                    Some(SUBJECT_RGB)
                } else if b.is_some_and(|m| m.get(x, y)) {
                    Some(SUPPORT_RGB)
                } else {
                    None
                };
                let shown = match tint {
                    Some(t) => {
                        [0, 1, 2].map(|c| ((u16::from(px[c]) + 2 * u16::from(t[c])) / 3) as u8)
                    }
                    None => px.map(|v| (u16::from(v) * 2 / 5) as u8),
                };
                let o = (y as usize * width as usize + (x0 + x) as usize) * 3;
                out[o..o + 3].copy_from_slice(&shown);
            }
        }
        x0 += w + GAP_PX;
    }
    Ok(encode_png(width, height, PngColour::Rgb, &out)?)
}

fn file_name(d: &Disagreement) -> String {
    let safe = |s: &str| {
        s.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                    c
                } else {
                    '_'
                }
            })
            .collect::<String>()
    };
    format!(
        "{}__{}_{}_{}__{}.png",
        safe(&d.scene),
        safe(d.edge.src.as_str()),
        d.edge.rel,
        safe(d.edge.dst.as_str()),
        if d.false_positive { "wrong" } else { "missed" }
    )
}

/// Writes a picture of every disagreement of `report` into `dir` and `dir/index.md`; returns
/// how many pictures it wrote.
pub fn write_pictures(
    scenes: &[ExternalScene],
    report: &ExternalBenchReport,
    dir: &Path,
) -> Result<usize> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut index = String::from(
        "# Relation disagreements\n\nRed: the subject; blue: the support or container. \
         \"wrong\": said but false; \"missed\": true but not said.\n\n\
         | scene | edge | | class | conditions | picture |\n|---|---|---|---|---|---|\n",
    );
    let mut written = 0;
    for d in &report.disagreements {
        let Some(scene) = scenes.iter().find(|s| s.name() == d.scene) else {
            continue;
        };
        let instance = |name: &str| scene.object(name).map(|o| o.instance);
        let png = draw(
            scene,
            instance(d.edge.src.as_str()),
            instance(d.edge.dst.as_str()),
        )?;
        let name = file_name(d);
        let path = dir.join(&name);
        std::fs::write(&path, png).map_err(io(&path))?;
        written += 1;
        let _ = writeln!(
            index,
            "| {} | {} {} {} | {} | {} | {} | ![]({name}) |",
            d.scene,
            d.edge.src,
            d.edge.rel,
            d.edge.dst,
            if d.false_positive { "wrong" } else { "missed" },
            d.class.name(),
            d.conditions.join("; ")
        );
    }
    let path = dir.join("index.md");
    std::fs::write(&path, index).map_err(io(&path))?;
    Ok(written)
}
