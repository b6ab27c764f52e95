//! Typed ids of experiences and local views, so that the two (and link or frame indices) cannot be
//! mixed up. Each serialises as its bare number, so saved states and maps read and write as before.

use serde::{Deserialize, Serialize};

/// Which experience of a map (its index there), typed so it cannot be mixed up with a view, link or frame index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ExperienceId(pub usize);

/// Which local view (template; its index among the stored views), typed so it cannot be mixed up with an experience.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ViewId(pub usize);

macro_rules! index_id {
    ($id:ident) => {
        impl $id {
            /// The id of the element at `index`.
            pub const fn new(index: usize) -> Self {
                Self(index)
            }

            /// The position this id names, for indexing.
            pub const fn index(self) -> usize {
                self.0
            }
        }

        impl From<usize> for $id {
            fn from(index: usize) -> Self {
                Self(index)
            }
        }

        impl From<$id> for usize {
            fn from(id: $id) -> usize {
                id.0
            }
        }

        /// The bare number, as messages and tables have always shown it.
        impl std::fmt::Display for $id {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                std::fmt::Display::fmt(&self.0, f)
            }
        }
    };
}

index_id!(ExperienceId);
index_id!(ViewId);
