//! What turns a subtask and the (masked) views into an action chunk: the [`Executor`] trait and
//! the built-in scripted executor. The remote VLA over openpi is in `openpi.rs`.

use crate::error::Result;
use codegraph_core::ImageRef;
use codegraph_sim::{Action, Camera, ExecutorView, Proprio, ScriptedExecutor};

/// One view as the executor is given it: the (masked) image and the camera that took it.
#[derive(Clone, Copy, Debug)]
pub struct ExecutorInput<'a> {
    /// The image (black outside the relevant objects, or raw for `no-mask`).
    pub image: ImageRef<'a>,
    /// Its camera.
    pub camera: Camera,
}

/// Chooses the next action chunk; one call per planner step.
pub trait Executor: Send {
    /// The chunk for `subtask`, given the views (shoulder first, then wrist) and the arm state.
    fn act(
        &mut self,
        subtask: &str,
        views: &[ExecutorInput<'_>],
        proprio: &Proprio,
    ) -> Result<Vec<Action>>;

    /// The chunk for a step the planner could not plan (it raised on a graph that may still
    /// be incomplete; `codegraph_planner::RaiseStreak`): where the executor can move its
    /// cameras on its own, it looks from elsewhere, so the next observation can complete the
    /// graph. By default it holds (no actions): a VLA is only ever given subtasks.
    fn look(&mut self, views: &[ExecutorInput<'_>], proprio: &Proprio) -> Result<Vec<Action>> {
        let _ = (views, proprio);
        Ok(Vec::new())
    }
}

/// The simulator's scripted executor, in process.
#[derive(Clone, Copy, Debug, Default)]
pub struct Scripted;

impl Executor for Scripted {
    fn act(
        &mut self,
        subtask: &str,
        views: &[ExecutorInput<'_>],
        proprio: &Proprio,
    ) -> Result<Vec<Action>> {
        fn view<'a>(v: &ExecutorInput<'a>) -> ExecutorView<'a> {
            ExecutorView {
                rgb: v.image.rgb(),
                camera: v.camera,
            }
        }
        let Some(shoulder) = views.first().map(view) else {
            return Ok(Vec::new());
        };
        let wrist = views.get(1).map(view);
        Ok(ScriptedExecutor.act(subtask, &shoulder, wrist.as_ref(), proprio)?)
    }

    fn look(&mut self, views: &[ExecutorInput<'_>], proprio: &Proprio) -> Result<Vec<Action>> {
        Ok(ScriptedExecutor.look(views.get(1).map(|v| &v.camera), proprio))
    }
}
