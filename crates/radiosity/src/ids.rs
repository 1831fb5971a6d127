//! Typed indices: elements, surfaces, objects and materials are never bare `usize`s.

use serde::{Deserialize, Serialize};

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        pub struct $name(pub u32);

        impl $name {
            /// The index as a `usize`, for indexing the flat arrays.
            #[inline]
            pub fn index(self) -> usize {
                self.0 as usize
            }
        }

        impl From<usize> for $name {
            #[inline]
            fn from(i: usize) -> Self {
                Self(i as u32)
            }
        }
    };
}

id_type!(
    /// One element of the mesh (the unknowns of the radiosity system).
    ElementId
);
id_type!(
    /// One planar surface (polygon) of the scene, before meshing.
    SurfaceId
);
id_type!(
    /// One named object of the scene (an OBJ `o`/`g` group).
    ObjectId
);
id_type!(
    /// One material of the scene.
    MaterialId
);
