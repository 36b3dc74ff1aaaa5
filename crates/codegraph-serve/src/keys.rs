//! The request keys CodeGraph reads (and strips before forwarding) and the camera keys.

use crate::error::{Result, ServeError};
use codegraph_core::ViewId;
use codegraph_policy::Value;

/// Request key of the per-image instance segmentation (see the module docs).
pub const SEGMENTATION_KEY: &str = "codegraph/segmentation";
/// Request key of per-image depth, `{image key: (H, W) uint16 mm or float32 m}` (optional; see
/// the `geometry` module).
pub const DEPTH_KEY: &str = "codegraph/depth";
/// Request key of per-image cameras, `{image key: {intrinsics, world_from_camera, top_down}}`
/// (optional; see the `geometry` module).
pub const CAMERAS_KEY: &str = "codegraph/cameras";
/// Request key of the gripper state (bool): closed on an object (a gripper closed on nothing, as
/// its finger gap tells, is `false`: nothing can be held).
pub const GRIPPER_KEY: &str = "codegraph/gripper_closed";
/// Request key of an episode id (str or int): a new value starts a new task, and a connection
/// whose first request repeats the id of an unfinished task whose connection dropped resumes it.
pub const EPISODE_KEY: &str = "codegraph/episode";
/// Request key (bool): `true` starts a new task from this frame.
pub const RESET_KEY: &str = "codegraph/reset";
/// Response key of CodeGraph's report (subtask, relevant ids, step timings).
pub const ENTRY_KEY: &str = "codegraph";

/// Which request keys hold which camera view, and the prompt.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ViewKeys {
    /// `(view, image key)`, the first view being the fixed over-shoulder camera.
    pub views: Vec<(ViewId, String)>,
    /// The language key.
    pub prompt: String,
}

impl ViewKeys {
    /// LIBERO / UR-style keys: `observation/image`, `observation/wrist_image`.
    pub fn libero() -> Self {
        Self::of(&[
            ("shoulder", "observation/image"),
            ("wrist", "observation/wrist_image"),
        ])
    }

    /// DROID keys: `observation/exterior_image_1_left`, `observation/wrist_image_left`.
    pub fn droid() -> Self {
        Self::of(&[
            ("shoulder", "observation/exterior_image_1_left"),
            ("wrist", "observation/wrist_image_left"),
        ])
    }

    fn of(pairs: &[(&str, &str)]) -> Self {
        Self {
            views: pairs
                .iter()
                .map(|(v, k)| (ViewId::new(*v), (*k).to_owned()))
                .collect(),
            prompt: "prompt".into(),
        }
    }

    /// `libero`, `droid`, or `view=key,view=key,...`.
    pub fn parse(spec: &str) -> Result<Self> {
        match spec {
            "libero" => Ok(Self::libero()),
            "droid" => Ok(Self::droid()),
            custom => {
                let views = custom
                    .split(',')
                    .map(|pair| {
                        pair.split_once('=')
                            .filter(|(v, k)| !v.is_empty() && !k.is_empty())
                            .map(|(v, k)| (ViewId::new(v.trim()), k.trim().to_owned()))
                            .ok_or_else(|| {
                                ServeError::Invalid(format!(
                                    "view keys `{custom}`: expected libero, droid or view=key,view=key"
                                ))
                            })
                    })
                    .collect::<Result<Vec<_>>>()?;
                Ok(Self {
                    views,
                    prompt: "prompt".into(),
                })
            }
        }
    }

    /// The preset whose first image key the request has.
    pub(crate) fn detect(request: &Value) -> Option<Self> {
        [Self::libero(), Self::droid()]
            .into_iter()
            .find(|k| request.get(&k.views[0].1).is_some())
    }
}
