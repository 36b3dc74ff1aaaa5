//! The table-plane homography between two views that the most candidate correspondences agree
//! on, found by hypothesis and test (RANSAC-like, deterministic). Candidates are the anchors
//! (objects told apart by their looks) and every pairing of identical objects that their
//! labels allow: with only three or four anchors in both views (half the cluttered scenes) no
//! robust fit to the anchors alone exists, but the right pairing of the identical cups fits
//! one plane with the anchors and the wrong ones do not.

use super::homography::{fit, Homography, MIN_HOMOGRAPHY_ANCHORS};
use crate::mask::PixelPoint;

/// One candidate correspondence: a point in each view and who it pairs (an id per view, so a
/// consistent set uses each at most once).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Candidate {
    /// The point in the first view.
    pub(crate) src: PixelPoint,
    /// The point in the second view.
    pub(crate) dst: PixelPoint,
    /// Who the point in the first view is (a cluster).
    pub(crate) src_id: usize,
    /// Who the point in the second view is (a detection).
    pub(crate) dst_id: usize,
}

/// Most 4-point hypotheses tried: every one up to this many, else this many drawn (seeded, so
/// the same input gives the same map). 16 candidates give 1820.
pub(crate) const MAX_HYPOTHESES: usize = 2000;

/// Candidates considered at most (the first ones: anchors come first); bounds the work on
/// pathological inputs.
const MAX_CANDIDATES: usize = 64;

/// The homography most candidates agree on within `tolerance_px`, one-to-one, refitted to
/// them; `None` unless at least [`MIN_HOMOGRAPHY_ANCHORS`] agree.
pub(crate) fn fit_consensus(candidates: &[Candidate], tolerance_px: f64) -> Option<Homography> {
    let candidates = &candidates[..candidates.len().min(MAX_CANDIDATES)];
    let n = candidates.len();
    if n < MIN_HOMOGRAPHY_ANCHORS {
        return None;
    }
    let mut best: Option<(Score, Homography)> = None;
    let mut consider = |quad: [usize; 4]| {
        let picked = quad.map(|i| candidates[i]);
        for a in 0..4 {
            for b in a + 1..4 {
                if picked[a].src_id == picked[b].src_id || picked[a].dst_id == picked[b].dst_id {
                    return;
                }
            }
        }
        let (src, dst): (Vec<_>, Vec<_>) = picked.iter().map(|c| (c.src, c.dst)).unzip();
        let Some(h) = fit(&src, &dst) else {
            return;
        };
        let (score, _) = agreement(&h, candidates, tolerance_px);
        if best.as_ref().is_none_or(|(s, _)| score.better_than(s)) {
            best = Some((score, h));
        }
    };
    if binomial4(n) <= MAX_HYPOTHESES {
        for a in 0..n {
            for b in a + 1..n {
                for c in b + 1..n {
                    for d in c + 1..n {
                        consider([a, b, c, d]);
                    }
                }
            }
        }
    } else {
        let mut rng = SplitMix(n as u64);
        for _ in 0..MAX_HYPOTHESES {
            let mut quad = [0usize; 4];
            for q in &mut quad {
                *q = (rng.next() % n as u64) as usize;
            }
            consider(quad);
        }
    }
    let (score, h) = best?;
    if score.inliers < MIN_HOMOGRAPHY_ANCHORS {
        return None;
    }
    // Refit to everything that agreed; keep the refit only if at least as many agree with it.
    let (_, inliers) = agreement(&h, candidates, tolerance_px);
    let (src, dst): (Vec<_>, Vec<_>) = inliers
        .iter()
        .map(|&i| (candidates[i].src, candidates[i].dst))
        .unzip();
    match fit(&src, &dst) {
        Some(refit) if !score.better_than(&agreement(&refit, candidates, tolerance_px).0) => {
            Some(refit)
        }
        _ => Some(h),
    }
}

/// How well a map fits: candidates agreeing one-to-one, then their summed residual.
#[derive(Clone, Copy, Debug)]
struct Score {
    inliers: usize,
    residual_px: f64,
}

impl Score {
    fn better_than(&self, other: &Score) -> bool {
        self.inliers > other.inliers
            || (self.inliers == other.inliers && self.residual_px < other.residual_px)
    }
}

/// The candidates `h` maps within `tolerance_px`, taken one-to-one greedily by residual.
fn agreement(h: &Homography, candidates: &[Candidate], tolerance_px: f64) -> (Score, Vec<usize>) {
    let mut within: Vec<(f64, usize)> = candidates
        .iter()
        .enumerate()
        .filter_map(|(i, c)| {
            let r = h.residual(c.src, c.dst)?;
            (r <= tolerance_px).then_some((r, i))
        })
        .collect();
    within.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let (mut used_src, mut used_dst) = (Vec::new(), Vec::new());
    let mut kept = Vec::new();
    let mut residual_px = 0.0;
    for (r, i) in within {
        let c = &candidates[i];
        if used_src.contains(&c.src_id) || used_dst.contains(&c.dst_id) {
            continue;
        }
        used_src.push(c.src_id);
        used_dst.push(c.dst_id);
        residual_px += r;
        kept.push(i);
    }
    (
        Score {
            inliers: kept.len(),
            residual_px,
        },
        kept,
    )
}

fn binomial4(n: usize) -> usize {
    if n < 4 {
        return 0;
    }
    n * (n - 1) / 2 * (n - 2) / 3 * (n - 3) / 4
}

/// splitmix64: a few lines of seeded, portable randomness for drawing hypotheses (no
/// dependency for it).
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A projective map of the plane (an oblique view of a grid).
    fn project(p: (f32, f32)) -> PixelPoint {
        let (x, y) = (f64::from(p.0), f64::from(p.1));
        let w = 0.001 * y + 1.0;
        PixelPoint::new(
            ((0.9 * x + 0.2 * y + 10.0) / w) as f32,
            ((0.5 * y + 30.0) / w) as f32,
        )
    }

    fn candidate(p: (f32, f32), q: (f32, f32), src_id: usize, dst_id: usize) -> Candidate {
        Candidate {
            src: PixelPoint::new(p.0, p.1),
            dst: project(q),
            src_id,
            dst_id,
        }
    }

    #[test]
    fn three_anchors_and_two_pairs_of_identical_objects_give_the_right_pairing() {
        let anchors = [(20.0, 30.0), (200.0, 40.0), (120.0, 180.0)];
        // Two identical cups at A and B: each may be either detection in the other view.
        let (a, b) = ((60.0, 120.0), (160.0, 110.0));
        let (c, d) = ((90.0, 60.0), (250.0, 170.0));
        let mut cands: Vec<Candidate> = anchors
            .iter()
            .enumerate()
            .map(|(i, p)| candidate(*p, *p, i, i))
            .collect();
        // Cups: clusters 10, 11 (at a, b); detections 10 (of a), 11 (of b). Also a second
        // identical pair (clusters 12, 13 at c, d).
        for (ci, p) in [(10, a), (11, b)] {
            for (di, q) in [(10, a), (11, b)] {
                cands.push(candidate(p, q, ci, di));
            }
        }
        for (ci, p) in [(12, c), (13, d)] {
            for (di, q) in [(12, c), (13, d)] {
                cands.push(candidate(p, q, ci, di));
            }
        }
        let h = fit_consensus(&cands, 3.0).expect("a consistent map");
        for (p, q) in [(a, a), (b, b), (c, c), (d, d)] {
            let r = h.residual(PixelPoint::new(p.0, p.1), project(q)).unwrap();
            assert!(r < 0.5, "right pairing maps within {r}");
        }
        let wrong = h.residual(PixelPoint::new(a.0, a.1), project(b)).unwrap();
        assert!(wrong > 20.0);
    }

    #[test]
    fn too_few_agreeing_candidates_give_no_map() {
        let cands: Vec<Candidate> = [(20.0, 30.0), (200.0, 40.0), (120.0, 180.0), (60.0, 90.0)]
            .iter()
            .enumerate()
            .map(|(i, p)| candidate(*p, *p, i, i))
            .collect();
        assert!(fit_consensus(&cands, 3.0).is_none());
    }

    #[test]
    fn many_candidates_draw_a_bounded_number_of_hypotheses_deterministically() {
        let pts: Vec<(f32, f32)> = (0..40)
            .map(|i| ((i * 37 % 300) as f32, (i * 53 % 200) as f32))
            .collect();
        let cands: Vec<Candidate> = pts
            .iter()
            .enumerate()
            .map(|(i, p)| candidate(*p, *p, i, i))
            .collect();
        assert!(binomial4(cands.len()) > MAX_HYPOTHESES);
        let h1 = fit_consensus(&cands, 2.0).unwrap();
        let h2 = fit_consensus(&cands, 2.0).unwrap();
        assert_eq!(h1, h2);
        for c in &cands {
            assert!(h1.residual(c.src, c.dst).unwrap() < 0.5);
        }
    }

    proptest::proptest! {
        #[test]
        fn never_panics(raw in proptest::collection::vec(
            (-1e4f32..1e4, -1e4f32..1e4, -1e4f32..1e4, -1e4f32..1e4, 0usize..6, 0usize..6), 0..24)
        ) {
            let cands: Vec<Candidate> = raw.iter().map(|&(a, b, c, d, s, t)| Candidate {
                src: PixelPoint::new(a, b), dst: PixelPoint::new(c, d), src_id: s, dst_id: t,
            }).collect();
            let _ = fit_consensus(&cands, 5.0);
        }
    }
}
