//! Per-episode and dataset statistics computed as lerobot computes them
//! (`lerobot.datasets.compute_stats`): min, max, mean, population std and count per dimension;
//! for v3.0 also the q01..q99 quantiles from lerobot's 5000-bin histogram
//! (`RunningQuantileStats`). Images and videos: per channel over a sample of frames
//! (`sample_indices`), downsampled like `auto_downsample_height_width`, scaled to [0, 1].

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};
use serde_json::Value;

/// lerobot's quantiles and their keys.
pub const QUANTILES: [(f64, &str); 5] = [
    (0.01, "q01"),
    (0.10, "q10"),
    (0.50, "q50"),
    (0.90, "q90"),
    (0.99, "q99"),
];
const QUANTILE_BINS: usize = 5000;

/// Statistics of one feature (over one episode, or aggregated).
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureStats {
    /// Per dimension (per channel for images).
    pub min: Vec<f64>,
    /// Per dimension.
    pub max: Vec<f64>,
    /// Per dimension.
    pub mean: Vec<f64>,
    /// Population standard deviation per dimension.
    pub std: Vec<f64>,
    /// Frames counted (sampled frames for images).
    pub count: u64,
    /// `QUANTILES` values per dimension, when computed (v3.0).
    pub quantiles: Option<Vec<Vec<f64>>>,
    /// Image/video stats: serialised with lerobot's `(3, 1, 1)` shape.
    pub image: bool,
}

impl FeatureStats {
    /// Stats of `rows` (row-major, `dim` values each), quantiles when `with_quantiles`.
    pub fn of_rows(values: &[f64], dim: usize, with_quantiles: bool) -> Self {
        let dim = dim.max(1);
        let n = values.len() / dim;
        Self::compute(values, dim, n as u64, with_quantiles)
    }

    fn compute(values: &[f64], dim: usize, count: u64, with_quantiles: bool) -> Self {
        let n = values.len() / dim;
        let mut min = vec![f64::INFINITY; dim];
        let mut max = vec![f64::NEG_INFINITY; dim];
        let mut sum = vec![0.0; dim];
        let mut sum_sq = vec![0.0; dim];
        for row in values.chunks_exact(dim) {
            for (d, &x) in row.iter().enumerate() {
                min[d] = min[d].min(x);
                max[d] = max[d].max(x);
                sum[d] += x;
                sum_sq[d] += x * x;
            }
        }
        let nf = n.max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / nf).collect();
        let std: Vec<f64> = if n < 2 {
            // np.std of one row.
            vec![0.0; dim]
        } else {
            sum_sq
                .iter()
                .zip(&mean)
                .map(|(sq, m)| (sq / nf - m * m).max(0.0).sqrt())
                .collect()
        };
        let quantiles = with_quantiles.then(|| {
            if n < 2 {
                // lerobot's `_compute_basic_stats`: every quantile is the mean.
                QUANTILES.iter().map(|_| mean.clone()).collect()
            } else {
                histogram_quantiles(values, dim, &min, &max)
            }
        });
        Self {
            min,
            max,
            mean,
            std,
            count,
            quantiles,
            image: false,
        }
    }

    /// Per-channel stats of RGB frames (`h * w * 3` bytes each, all the same size), over the
    /// frames lerobot samples, scaled to [0, 1].
    pub fn of_frames(frames: &[&[u8]], height: usize, width: usize, with_quantiles: bool) -> Self {
        let picked = sample_indices(frames.len());
        let step = downsample_factor(height, width);
        let mut values = Vec::new();
        for &i in &picked {
            let Some(frame) = frames.get(i) else { continue };
            for y in (0..height).step_by(step) {
                for x in (0..width).step_by(step) {
                    let o = (y * width + x) * 3;
                    if let Some(px) = frame.get(o..o + 3) {
                        values.extend(px.iter().map(|&v| v as f64));
                    }
                }
            }
        }
        let mut stats = Self::compute(&values, 3, picked.len() as u64, with_quantiles);
        let scale = |v: &mut Vec<f64>| v.iter_mut().for_each(|x| *x /= 255.0);
        scale(&mut stats.min);
        scale(&mut stats.max);
        scale(&mut stats.mean);
        scale(&mut stats.std);
        if let Some(q) = &mut stats.quantiles {
            q.iter_mut().for_each(scale);
        }
        stats.image = true;
        stats
    }

    /// Aggregates episodes' stats as lerobot 0.6 does (`aggregate_feature_stats`): min of
    /// mins, max of maxes, count-weighted mean, pooled variance, count-weighted quantiles.
    pub fn aggregate(parts: &[&FeatureStats]) -> Option<Self> {
        let first = parts.first()?;
        let dim = first.mean.len();
        let total: u64 = parts.iter().map(|p| p.count).sum();
        let t = total.max(1) as f64;
        let mut mean = vec![0.0; dim];
        for p in parts {
            for (m, pm) in mean.iter_mut().zip(&p.mean) {
                *m += pm * p.count as f64;
            }
        }
        for m in &mut mean {
            *m /= t;
        }
        let mut var = vec![0.0; dim];
        for p in parts {
            // Stats read from a file may be short: missing entries count as nothing.
            for (d, (m, s)) in p.mean.iter().zip(&p.std).take(dim).enumerate() {
                let delta = m - mean[d];
                var[d] += (s * s + delta * delta) * p.count as f64;
            }
        }
        let fold = |f: fn(&FeatureStats) -> &Vec<f64>, pick: fn(f64, f64) -> f64| -> Vec<f64> {
            (0..dim)
                .map(|d| {
                    parts
                        .iter()
                        .filter_map(|p| f(p).get(d).copied())
                        .fold(f64::NAN, |a, b| if a.is_nan() { b } else { pick(a, b) })
                })
                .collect()
        };
        let quantiles = parts.iter().all(|p| p.quantiles.is_some()).then(|| {
            (0..QUANTILES.len())
                .map(|qi| {
                    (0..dim)
                        .map(|d| {
                            parts
                                .iter()
                                .filter_map(|p| {
                                    p.quantiles
                                        .as_ref()?
                                        .get(qi)?
                                        .get(d)
                                        .map(|v| v * p.count as f64)
                                })
                                .sum::<f64>()
                                / t
                        })
                        .collect()
                })
                .collect()
        });
        Some(Self {
            min: fold(|p| &p.min, f64::min),
            max: fold(|p| &p.max, f64::max),
            mean,
            std: var.iter().map(|v| (v / t).max(0.0).sqrt()).collect(),
            count: total,
            quantiles,
            image: first.image,
        })
    }

    /// Reads lerobot's JSON form (`{"min": [...], ...}`, images nested `[[[v]], ...]`).
    pub fn from_json(v: &Value) -> Option<Self> {
        let get = |k: &str| v.get(k).map(flatten);
        let image = matches!(v.get("mean").and_then(|m| m.get(0)), Some(Value::Array(_)));
        let quantiles: Option<Vec<Vec<f64>>> = QUANTILES.iter().map(|(_, k)| get(k)).collect();
        Some(Self {
            min: get("min")?,
            max: get("max")?,
            mean: get("mean")?,
            std: get("std")?,
            count: get("count")?.first().copied()? as u64,
            quantiles,
            image,
        })
    }

    fn values(&self, v: &[f64]) -> Value {
        if self.image {
            Value::Array(v.iter().map(|x| serde_json::json!([[x]])).collect())
        } else {
            serde_json::json!(v)
        }
    }

    /// `(key, value)` pairs in lerobot's order: min, max, mean, std, count, quantiles.
    pub fn fields(&self) -> Vec<(&'static str, Value)> {
        let mut out = vec![
            ("min", self.values(&self.min)),
            ("max", self.values(&self.max)),
            ("mean", self.values(&self.mean)),
            ("std", self.values(&self.std)),
            ("count", serde_json::json!([self.count])),
        ];
        if let Some(q) = &self.quantiles {
            for ((_, key), values) in QUANTILES.iter().zip(q) {
                out.push((key, self.values(values)));
            }
        }
        out
    }

    /// The same stats without quantiles (v2.1's form).
    #[must_use]
    pub fn without_quantiles(mut self) -> Self {
        self.quantiles = None;
        self
    }
}

impl Serialize for FeatureStats {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let fields = self.fields();
        let mut map = s.serialize_map(Some(fields.len()))?;
        for (k, v) in &fields {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}

/// Stats of every feature of an episode or dataset, in feature order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DatasetStats(pub Vec<(String, FeatureStats)>);

impl DatasetStats {
    /// The stats of `key`.
    pub fn get(&self, key: &str) -> Option<&FeatureStats> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, s)| s)
    }

    /// Aggregates episodes' stats per feature (the order of the first).
    pub fn aggregate(episodes: &[&DatasetStats]) -> Self {
        let Some(first) = episodes.first() else {
            return Self::default();
        };
        Self(
            first
                .0
                .iter()
                .filter_map(|(key, _)| {
                    let parts: Vec<&FeatureStats> =
                        episodes.iter().filter_map(|e| e.get(key)).collect();
                    Some((key.clone(), FeatureStats::aggregate(&parts)?))
                })
                .collect(),
        )
    }

    /// Reads `{feature: {min: ...}}`.
    pub fn from_json(v: &Value) -> Option<Self> {
        let map = v.as_object()?;
        Some(Self(
            map.iter()
                .filter_map(|(k, s)| Some((k.clone(), FeatureStats::from_json(s)?)))
                .collect(),
        ))
    }
}

impl Serialize for DatasetStats {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}

fn flatten(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(items) => items.iter().flat_map(flatten).collect(),
        other => other.as_f64().into_iter().collect(),
    }
}

/// lerobot's `estimate_num_samples`.
fn estimate_num_samples(len: usize) -> usize {
    let min = 100.min(len);
    ((len as f64).powf(0.75) as usize).clamp(0, 10_000).max(min)
}

/// lerobot's `sample_indices`: `round(linspace(0, len - 1, n))` (numpy rounds half to even).
pub fn sample_indices(len: usize) -> Vec<usize> {
    let n = estimate_num_samples(len);
    if n == 0 {
        return Vec::new();
    }
    if n == 1 {
        return vec![0];
    }
    let step = (len - 1) as f64 / (n - 1) as f64;
    (0..n)
        .map(|i| {
            let x = if i == n - 1 {
                (len - 1) as f64
            } else {
                i as f64 * step
            };
            x.round_ties_even() as usize
        })
        .collect()
}

/// A frame reduced by lerobot's stats stride (`auto_downsample_height_width`), with its
/// `(height, width)`: what `of_frames` reads of it, so a writer keeps only this per frame
/// (the stride of the result is 1, so the stats are the same).
pub(crate) fn stats_thumbnail(rgb: &[u8], height: usize, width: usize) -> (Vec<u8>, usize, usize) {
    let step = downsample_factor(height, width);
    if step == 1 {
        return (rgb.to_vec(), height, width);
    }
    let mut out = Vec::with_capacity(rgb.len() / (step * step) + 3);
    for y in (0..height).step_by(step) {
        for x in (0..width).step_by(step) {
            let o = (y * width + x) * 3;
            out.extend_from_slice(rgb.get(o..o + 3).unwrap_or(&[0, 0, 0]));
        }
    }
    let (h, w) = thumbnail_size(height, width);
    (out, h, w)
}

/// The `(height, width)` of [`stats_thumbnail`]'s result.
pub(crate) fn thumbnail_size(height: usize, width: usize) -> (usize, usize) {
    let step = downsample_factor(height, width);
    (height.div_ceil(step), width.div_ceil(step))
}

/// lerobot's `auto_downsample_height_width` stride (1 below 300 px).
fn downsample_factor(height: usize, width: usize) -> usize {
    if height.max(width) < 300 {
        return 1;
    }
    let f = if width > height {
        width / 150
    } else {
        height / 150
    };
    f.max(1)
}

/// `RunningQuantileStats` over one batch: a 5000-bin histogram per dimension on
/// `linspace(min - 1e-10, max + 1e-10)`, quantiles interpolated within their bin.
fn histogram_quantiles(values: &[f64], dim: usize, min: &[f64], max: &[f64]) -> Vec<Vec<f64>> {
    let n = values.len() / dim;
    let mut out = vec![vec![0.0; dim]; QUANTILES.len()];
    for d in 0..dim {
        let (lo, hi) = (min[d] - 1e-10, max[d] + 1e-10);
        let step = (hi - lo) / QUANTILE_BINS as f64;
        let edges: Vec<f64> = (0..=QUANTILE_BINS)
            .map(|i| {
                if i == QUANTILE_BINS {
                    hi
                } else {
                    lo + i as f64 * step
                }
            })
            .collect();
        let mut hist = vec![0u64; QUANTILE_BINS];
        for row in values.chunks_exact(dim) {
            let x = row[d];
            // np.histogram: bins are [e_i, e_i+1), the last one closed.
            let i = edges.partition_point(|&e| e <= x);
            if i == 0 || (i > QUANTILE_BINS && x > hi) {
                continue;
            }
            hist[(i - 1).min(QUANTILE_BINS - 1)] += 1;
        }
        let mut cumsum = Vec::with_capacity(QUANTILE_BINS);
        let mut acc = 0u64;
        for h in &hist {
            acc += h;
            cumsum.push(acc as f64);
        }
        for (qi, (q, _)) in QUANTILES.iter().enumerate() {
            let target = q * n as f64;
            let idx = cumsum.partition_point(|&c| c < target);
            out[qi][d] = if idx == 0 {
                edges[0]
            } else if idx >= cumsum.len() {
                edges[QUANTILE_BINS]
            } else {
                let before = cumsum[idx - 1];
                let in_bin = cumsum[idx] - before;
                if in_bin == 0.0 {
                    edges[idx]
                } else {
                    edges[idx] + (target - before) / in_bin * (edges[idx + 1] - edges[idx])
                }
            };
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_indices_match_lerobot() {
        // np.round(np.linspace(0, 4, 5)) and the 100-sample regime.
        assert_eq!(sample_indices(5), vec![0, 1, 2, 3, 4]);
        let s = sample_indices(1000);
        assert_eq!(s.len(), 177);
        assert_eq!((s[0], s[176]), (0, 999));
        assert_eq!(sample_indices(0), Vec::<usize>::new());
    }

    #[test]
    fn stats_of_thumbnails_equal_stats_of_the_frames() {
        let (h, w) = (480, 640);
        let frames: Vec<Vec<u8>> = (0..3u32)
            .map(|k| {
                (0..h * w * 3)
                    .map(|i| ((i as u32 * 7 + k * 13) % 251) as u8)
                    .collect()
            })
            .collect();
        let full: Vec<&[u8]> = frames.iter().map(Vec::as_slice).collect();
        let thumbs: Vec<Vec<u8>> = frames.iter().map(|f| stats_thumbnail(f, h, w).0).collect();
        let (th, tw) = thumbnail_size(h, w);
        assert_eq!(thumbs[0].len(), th * tw * 3);
        let small: Vec<&[u8]> = thumbs.iter().map(Vec::as_slice).collect();
        assert_eq!(
            FeatureStats::of_frames(&full, h, w, true),
            FeatureStats::of_frames(&small, th, tw, true)
        );
    }

    #[test]
    fn one_row_has_mean_quantiles_and_zero_std() {
        let s = FeatureStats::of_rows(&[1.0, 2.0], 2, true);
        assert_eq!(s.std, vec![0.0, 0.0]);
        assert_eq!(
            s.quantiles.as_ref().map(|q| q[2].clone()),
            Some(vec![1.0, 2.0])
        );
    }

    #[test]
    fn timestamps_quantiles_match_the_fixture_values() {
        // The v3.0 fixture's episode 0: timestamps 0.0..0.4, q01 -1e-10, q50 0.20004.
        let ts: Vec<f64> = (0..5).map(|i| f64::from(i as f32 * 0.1_f32)).collect();
        let s = FeatureStats::of_rows(&ts, 1, true);
        let q = s.quantiles.unwrap_or_default();
        assert!((q[0][0] + 1e-10).abs() < 1e-15, "{q:?}");
        assert!((q[2][0] - 0.200_040_000_000_02).abs() < 1e-6, "{q:?}");
        assert!((q[3][0] - 0.399_960_000_099_98).abs() < 1e-6, "{q:?}");
    }
}
