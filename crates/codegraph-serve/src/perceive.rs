//! Serve's own perception: a segmenter for requests that carry no `codegraph/segmentation`
//! (robot-sent segmentation still wins where present), and relevance by a VLM over
//! Set-of-Mark views at the first request of each task.

use crate::error::Result;
use codegraph_core::{ImageRef, Observation, ViewId};
use codegraph_perception::{
    apply_selection, mark_ids, InstructionRelevance, MarkedView, Relevance, SegmentInput,
    Segmented, Segmenter, VlmRelevance,
};
use codegraph_planner::{Endpoint, HttpChat};
use std::path::PathBuf;
use std::sync::Mutex;

/// Where serve asks a VLM which objects matter.
#[derive(Clone, Debug)]
pub struct VlmSettings {
    /// The OpenAI-compatible endpoint (a vision model).
    pub endpoint: Endpoint,
    /// Answers are cached here.
    pub cache_dir: Option<PathBuf>,
}

/// Serve's segmenter and VLM, shared by every connection (one model in memory; runs are
/// serialized by a lock).
#[derive(Default)]
pub struct ServePerception {
    segmenter: Option<Mutex<Box<dyn Segmenter>>>,
    vlm: Option<VlmSettings>,
}

impl std::fmt::Debug for ServePerception {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServePerception")
            .field("segmenter", &self.segmenter.is_some())
            .field("vlm", &self.vlm)
            .finish()
    }
}

impl ServePerception {
    /// Segments requests without `codegraph/segmentation` with `segmenter`.
    #[must_use]
    pub fn with_segmenter(mut self, segmenter: Box<dyn Segmenter>) -> Self {
        self.segmenter = Some(Mutex::new(segmenter));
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
        self.segmenter.is_some()
    }

    /// Segments one view with the configured segmenter (`None` when there is none).
    pub(crate) fn segment(&self, view: &ViewId, image: ImageRef<'_>) -> Option<Result<Segmented>> {
        let segmenter = self.segmenter.as_ref()?;
        let input = SegmentInput {
            view,
            image,
            step: 0,
            given: None,
        };
        Some(match segmenter.lock() {
            Ok(mut s) => s.segment(&input).map_err(Into::into),
            Err(_) => Err(crate::error::ServeError::Invalid(
                "the segmenter panicked on an earlier request".into(),
            )),
        })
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
