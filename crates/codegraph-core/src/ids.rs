//! Newtype identifiers: objects, views and steps never mix.

use serde::{Deserialize, Serialize};
use std::fmt;

macro_rules! string_id {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        #[serde(transparent)]
        pub struct $name(String);

        impl $name {
            /// Wraps a string.
            pub fn new(id: impl Into<String>) -> Self {
                Self(id.into())
            }
            /// The id as text.
            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl From<&str> for $name {
            fn from(s: &str) -> Self {
                Self(s.to_owned())
            }
        }

        impl From<String> for $name {
            fn from(s: String) -> Self {
                Self(s)
            }
        }

        impl std::borrow::Borrow<str> for $name {
            fn borrow(&self) -> &str {
                &self.0
            }
        }
    };
}

string_id!(
    /// Stable id of a graph node for the life of an episode, e.g. `cup_1`.
    ObjectId
);
string_id!(
    /// Name of a camera view, e.g. `shoulder` or `wrist`.
    ViewId
);

impl ViewId {
    /// The name of the camera on the gripper, in eval, `serve` and `perceive` alike.
    pub const WRIST: &'static str = "wrist";

    /// Whether this is the camera on the gripper (the view named [`ViewId::WRIST`]): what its
    /// detections' geometry says (`ViewGeometry::wrist`) and which objects its prompt shows.
    pub fn is_wrist(&self) -> bool {
        self.0 == Self::WRIST
    }
}

/// A replanning step (one action chunk) since the start of the episode.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct StepIndex(pub u64);

impl StepIndex {
    /// The step after this one.
    #[must_use]
    pub fn next(self) -> Self {
        Self(self.0 + 1)
    }
}

impl fmt::Display for StepIndex {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}
