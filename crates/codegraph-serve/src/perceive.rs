//! Serve's own perception: a segmenter for requests that carry no `codegraph/segmentation`
//! (robot-sent segmentation still wins where present), and relevance by a VLM over
//! Set-of-Mark views at the first request of each task.

use crate::error::{Result, ServeError};
use crate::pool::Pool;
use codegraph_core::{ImageRef, Mask, Observation, ViewId};
use codegraph_perception::{
    apply_selection, mark_ids, InstructionRelevance, MarkedView, Relevance, SegmentInput,
    Segmented, Segmenter, VlmRelevance,
};
use codegraph_planner::{Endpoint, HttpChat};
use std::path::PathBuf;

/// Where serve asks a VLM which objects matter.
#[derive(Clone, Debug)]
pub struct VlmSettings {
    /// The OpenAI-compatible endpoint (a vision model).
    pub endpoint: Endpoint,
    /// Answers are cached here.
    pub cache_dir: Option<PathBuf>,
}

/// Serve's segmenters and VLM, shared by every connection: a pool of segmenter sessions
/// leased first come, first served ([`crate::pool`]), each request's views spread over up to
/// [`ServePerception::with_parallel_views`] of them.
#[derive(Default)]
pub struct ServePerception {
    segmenters: Option<Pool<Box<dyn Segmenter>>>,
    parallel_views: usize,
    vlm: Option<VlmSettings>,
}

impl std::fmt::Debug for ServePerception {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServePerception")
            .field("segmenters", &self.segmenters.as_ref().map_or(0, Pool::len))
            .field("parallel_views", &self.parallel_views)
            .field("vlm", &self.vlm)
            .finish()
    }
}

const PANICKED: &str = "the segmenter panicked on an earlier request";

impl ServePerception {
    /// Segments requests without `codegraph/segmentation` with `segmenter`.
    #[must_use]
    pub fn with_segmenter(self, segmenter: Box<dyn Segmenter>) -> Self {
        self.with_segmenters(vec![segmenter])
    }

    /// Segments requests without `codegraph/segmentation` with a pool of `segmenters` (loaded
    /// alike): requests of different connections run on different sessions at once. An empty
    /// list configures none.
    #[must_use]
    pub fn with_segmenters(mut self, segmenters: Vec<Box<dyn Segmenter>>) -> Self {
        self.segmenters = (!segmenters.is_empty()).then(|| Pool::new(segmenters));
        self
    }

    /// Spreads one request's views over up to `n` sessions of the pool at once (default 1:
    /// a request's views run in turn on one session, whose runtime threads already share the
    /// cores, and other robots' requests use the other sessions).
    #[must_use]
    pub fn with_parallel_views(mut self, n: usize) -> Self {
        self.parallel_views = n.max(1);
        self
    }

    /// Picks each task's relevant objects with a VLM (else the instruction rule).
    #[must_use]
    pub fn with_vlm(mut self, vlm: VlmSettings) -> Self {
        self.vlm = Some(vlm);
        self
    }

    /// Whether a segmenter is configured.
    pub fn has_segmenter(&self) -> bool {
        self.segmenters.is_some()
    }

    /// Segments `views` (in order) with the configured segmenters; `None` when there are none.
    /// Waits for its turn at the pool, then runs the views on the leased sessions, in parallel
    /// when it leased more than one.
    pub(crate) fn segment_views(
        &self,
        views: &[(&ViewId, ImageRef<'_>)],
    ) -> Option<Result<Vec<Segmented>>> {
        let pool = self.segmenters.as_ref()?;
        if views.is_empty() {
            return Some(Ok(Vec::new()));
        }
        let lease = pool.lease(self.parallel_views.max(1).min(views.len()));
        let sessions: Vec<_> = lease.sessions().collect();
        let run = |session: &std::sync::Mutex<Box<dyn Segmenter>>, mine: &[usize]| {
            let mut segmenter = session
                .lock()
                .map_err(|_| ServeError::Invalid(PANICKED.into()))?;
            let inputs: Vec<SegmentInput<'_>> = mine
                .iter()
                .map(|&i| SegmentInput {
                    view: views[i].0,
                    image: views[i].1,
                    step: 0,
                    given: None,
                })
                .collect();
            // One run for all of them where the model takes a batch.
            let segmented = segmenter.segment_many(&inputs)?;
            Ok::<_, ServeError>(mine.iter().copied().zip(segmented).collect::<Vec<_>>())
        };
        // View i runs on session i mod k.
        let k = sessions.len();
        let shares: Vec<Vec<usize>> = (0..k)
            .map(|s| (s..views.len()).step_by(k).collect())
            .collect();
        let results: Vec<Result<Vec<(usize, Segmented)>>> = if k == 1 {
            vec![run(sessions[0], &shares[0])]
        } else {
            std::thread::scope(|scope| {
                let handles: Vec<_> = sessions
                    .iter()
                    .zip(&shares)
                    .skip(1)
                    .map(|(session, share)| scope.spawn(|| run(session, share)))
                    .collect();
                let mut results = vec![run(sessions[0], &shares[0])];
                results.extend(handles.into_iter().map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err(ServeError::Invalid(PANICKED.into())))
                }));
                results
            })
        };
        let mut segmented: Vec<Option<Segmented>> = (0..views.len()).map(|_| None).collect();
        for result in results {
            match result {
                Ok(done) => {
                    for (i, s) in done {
                        segmented[i] = Some(s);
                    }
                }
                Err(e) => return Some(Err(e)),
            }
        }
        Some(
            segmented
                .into_iter()
                .map(|s| {
                    s.ok_or_else(|| ServeError::Invalid("internal: a view not segmented".into()))
                })
                .collect(),
        )
    }

    /// Gives the detections `wanted` marks (per view, per detection) an appearance embedding
    /// from the pool's image encoder, one batched run for all views; nothing when the
    /// segmenters have no on-demand encoder or nothing is wanted. Only views `served` marks
    /// (segmented by serve) are embedded: a view the robot segmented keeps the appearance it
    /// came with, so one view's embeddings never mix two encoders.
    pub(crate) fn add_appearance(
        &self,
        obs: &mut Observation,
        images: &[ImageRef<'_>],
        wanted: &[Vec<bool>],
        served: &[bool],
    ) -> Result<()> {
        let Some(pool) = &self.segmenters else {
            return Ok(());
        };
        let mut at = Vec::new();
        for (v, (view, image)) in obs.views.iter().zip(images).enumerate() {
            if !served.get(v).copied().unwrap_or(false) {
                continue;
            }
            for (d, det) in view.detections.iter().enumerate() {
                if wanted
                    .get(v)
                    .and_then(|w| w.get(d))
                    .copied()
                    .unwrap_or(false)
                {
                    at.push((v, d, *image, &det.mask));
                }
            }
        }
        if at.is_empty() {
            return Ok(());
        }
        let crops: Vec<(ImageRef<'_>, &Mask)> = at.iter().map(|&(_, _, i, m)| (i, m)).collect();
        let lease = pool.lease(1);
        let Some(session) = lease.sessions().next() else {
            return Ok(());
        };
        let embedded = session
            .lock()
            .map_err(|_| ServeError::Invalid(PANICKED.into()))?
            .embed(&crops);
        drop(lease);
        let Some(embeddings) = embedded.transpose()? else {
            return Ok(());
        };
        let places: Vec<(usize, usize)> = at.iter().map(|&(v, d, _, _)| (v, d)).collect();
        for ((v, d), e) in places.into_iter().zip(embeddings) {
            obs.views[v].detections[d].embedding = Some(e);
        }
        Ok(())
    }

    /// The relevance rule of a new task. With a VLM: every view's detections are marked, the
    /// VLM picks the task's objects, `obs` keeps only those (with the attributes it read) and
    /// later frames keep their kinds; else the instruction rule.
    pub(crate) fn relevance(
        &self,
        instruction: &str,
        obs: &mut Observation,
        images: &[ImageRef<'_>],
    ) -> Result<Relevance> {
        let Some(vlm) = &self.vlm else {
            // The labels of this first frame tell which synonyms the segmenter tells apart.
            let labels: Vec<&str> = obs
                .views
                .iter()
                .flat_map(|v| v.detections.iter().map(|d| d.label.as_str()))
                .collect();
            return Ok(Relevance::Instruction(
                InstructionRelevance::new(instruction).distinguishing(labels),
            ));
        };
        let ids = mark_ids(&obs.views);
        let marked = obs
            .views
            .iter()
            .zip(&ids)
            .zip(images)
            .map(|((view, ids), image)| MarkedView::draw(view, ids, *image))
            .collect::<codegraph_perception::Result<Vec<_>>>()?;
        let chat = HttpChat::new(vlm.endpoint.clone());
        let picked =
            VlmRelevance::new(&chat, vlm.cache_dir.clone()).select(instruction, &marked)?;
        tracing::info!(
            "VLM picked marks {:?} for {instruction:?}",
            picked
                .iter()
                .map(|o| (o.id, o.name.as_str()))
                .collect::<Vec<_>>()
        );
        Ok(Relevance::Selected(apply_selection(
            &mut obs.views,
            &ids,
            &picked,
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use codegraph_core::{Detection, ViewDetections};
    use codegraph_perception::SegmentInput;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;
    use std::time::Duration;

    /// A segmenter that finds one `cup` over the whole image, counting runs at once and crops
    /// embedded.
    struct Counting {
        running: Arc<AtomicUsize>,
        most_at_once: Arc<AtomicUsize>,
        embedded: Arc<AtomicUsize>,
    }

    impl Segmenter for Counting {
        fn segment(&mut self, input: &SegmentInput<'_>) -> codegraph_perception::Result<Segmented> {
            let now = self.running.fetch_add(1, Ordering::SeqCst) + 1;
            self.most_at_once.fetch_max(now, Ordering::SeqCst);
            std::thread::sleep(Duration::from_millis(30));
            self.running.fetch_sub(1, Ordering::SeqCst);
            let (w, h) = (input.image.width(), input.image.height());
            Ok(Segmented {
                detections: ViewDetections {
                    view: input.view.clone(),
                    detections: vec![Detection::new("cup", Mask::from_fn(w, h, |_, _| true)?)],
                    gripper: None,
                    geometry: codegraph_core::ViewGeometry::default(),
                },
                robot: Mask::new(w, h)?,
            })
        }

        fn embed(
            &mut self,
            crops: &[(ImageRef<'_>, &Mask)],
        ) -> Option<codegraph_perception::Result<Vec<Vec<f32>>>> {
            self.embedded.fetch_add(crops.len(), Ordering::SeqCst);
            Some(Ok(crops.iter().map(|_| vec![1.0, 0.0]).collect()))
        }
    }

    struct Counters {
        most_at_once: Arc<AtomicUsize>,
        embedded: Arc<AtomicUsize>,
    }

    fn perception(sessions: usize, parallel_views: usize) -> (ServePerception, Counters) {
        let running = Arc::new(AtomicUsize::new(0));
        let most_at_once = Arc::new(AtomicUsize::new(0));
        let embedded = Arc::new(AtomicUsize::new(0));
        let segmenters = (0..sessions)
            .map(|_| {
                Box::new(Counting {
                    running: Arc::clone(&running),
                    most_at_once: Arc::clone(&most_at_once),
                    embedded: Arc::clone(&embedded),
                }) as Box<dyn Segmenter>
            })
            .collect();
        let p = ServePerception::default()
            .with_segmenters(segmenters)
            .with_parallel_views(parallel_views);
        (
            p,
            Counters {
                most_at_once,
                embedded,
            },
        )
    }

    fn views() -> (Vec<ViewId>, Vec<u8>) {
        let views = ["agent", "wrist", "side"].map(ViewId::new).to_vec();
        (views, vec![0u8; 8 * 8 * 3])
    }

    #[test]
    fn a_request_spreads_its_views_over_the_sessions_it_leased_in_order() {
        let (names, rgb) = views();
        let image = ImageRef::new(8, 8, &rgb).unwrap_or_else(|e| panic!("{e}"));
        let request: Vec<(&ViewId, ImageRef<'_>)> = names.iter().map(|v| (v, image)).collect();
        for (parallel, at_once) in [(1, 1), (2, 2), (3, 3)] {
            let (p, counters) = perception(3, parallel);
            let out = p
                .segment_views(&request)
                .unwrap_or_else(|| panic!("a segmenter is configured"))
                .unwrap_or_else(|e| panic!("{e}"));
            let order: Vec<&str> = out.iter().map(|s| s.detections.view.as_str()).collect();
            assert_eq!(order, ["agent", "wrist", "side"], "views keep their order");
            assert_eq!(counters.most_at_once.load(Ordering::SeqCst), at_once);
        }
    }

    #[test]
    fn requests_of_two_robots_segment_at_once_on_two_sessions() {
        let (names, rgb) = views();
        for (sessions, at_once) in [(1, 1), (2, 2)] {
            let (p, counters) = perception(sessions, 1);
            std::thread::scope(|scope| {
                for _ in 0..2 {
                    scope.spawn(|| {
                        let image = ImageRef::new(8, 8, &rgb).unwrap_or_else(|e| panic!("{e}"));
                        let request: Vec<(&ViewId, ImageRef<'_>)> =
                            names.iter().map(|v| (v, image)).collect();
                        p.segment_views(&request)
                            .unwrap_or_else(|| panic!("configured"))
                            .unwrap_or_else(|e| panic!("{e}"));
                    });
                }
            });
            assert_eq!(counters.most_at_once.load(Ordering::SeqCst), at_once);
        }
    }

    #[test]
    fn appearance_is_added_only_where_wanted_in_one_run() {
        let (names, rgb) = views();
        let image = ImageRef::new(8, 8, &rgb).unwrap_or_else(|e| panic!("{e}"));
        let request: Vec<(&ViewId, ImageRef<'_>)> = names.iter().map(|v| (v, image)).collect();
        let (p, counters) = perception(1, 1);
        let segmented = p
            .segment_views(&request)
            .unwrap_or_else(|| panic!("configured"))
            .unwrap_or_else(|e| panic!("{e}"));
        let mut obs = Observation {
            views: segmented.into_iter().map(|s| s.detections).collect(),
            gripper_closed: false,
        };
        let wanted = vec![vec![true], vec![false], vec![true]];
        p.add_appearance(&mut obs, &[image; 3], &wanted, &[true; 3])
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(counters.embedded.load(Ordering::SeqCst), 2);
        let has: Vec<bool> = obs
            .views
            .iter()
            .map(|v| v.detections[0].embedding.is_some())
            .collect();
        assert_eq!(has, [true, false, true]);
        // Nothing wanted: the encoder does not run.
        p.add_appearance(&mut obs, &[image; 3], &vec![vec![false]; 3], &[true; 3])
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(counters.embedded.load(Ordering::SeqCst), 2);
        // A view the robot segmented keeps its own appearance even where wanted.
        for view in &mut obs.views {
            view.detections[0].embedding = Some(vec![0.5; 4]);
        }
        p.add_appearance(
            &mut obs,
            &[image; 3],
            &vec![vec![true]; 3],
            &[true, false, true],
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(counters.embedded.load(Ordering::SeqCst), 4);
        let lengths: Vec<usize> = obs
            .views
            .iter()
            .map(|v| v.detections[0].embedding.as_ref().map_or(0, Vec::len))
            .collect();
        assert_eq!(lengths, [2, 4, 2]);
    }
}
