//! Worlds shipped inside the crate (worlds/data/*.toml, embedded at compile time), and the mesh files
//! they import.

use crate::error::WorldError;
use crate::World;

/// (name, TOML text) of every bundled world.
const BUNDLED: &[(&str, &str)] = &[
    ("office", include_str!("../data/office.toml")),
    ("lab", include_str!("../data/lab.toml")),
    ("corridor-loop", include_str!("../data/corridor-loop.toml")),
    ("arena", include_str!("../data/arena.toml")),
    ("hall", include_str!("../data/hall.toml")),
];

/// Mesh files the bundled worlds import, by the path they use.
const BUNDLED_MESHES: &[(&str, &[u8])] = &[("meshes/lathe.obj", include_bytes!("../data/meshes/lathe.obj"))];

const NAMES: [&str; 5] = ["office", "lab", "corridor-loop", "arena", "hall"];

/// Names of the bundled worlds, for [`World::bundled`].
pub fn bundled_names() -> &'static [&'static str] {
    &NAMES
}

/// The TOML text of bundled world `name`.
pub(crate) fn bundled_text(name: &str) -> Option<&'static str> {
    BUNDLED.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

pub(crate) fn build_bundled(name: &str) -> Result<World, WorldError> {
    let text = bundled_text(name)
        .ok_or_else(|| WorldError::UnknownBundled { name: name.to_string(), available: NAMES.join(", ") })?;
    let source = format!("bundled:{name}.toml");
    let spec = crate::WorldSpec::from_toml_str(text, &source)?;
    let loader = |path: &str| {
        BUNDLED_MESHES
            .iter()
            .find(|(p, _)| *p == path)
            .map(|(p, b)| (format!("bundled:{p}"), b.to_vec()))
            .ok_or_else(|| (format!("bundled:{path}"), "no such bundled mesh".to_string()))
    };
    crate::build::build_world(&spec, &source, &loader)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_list_matches_table() {
        assert_eq!(NAMES.len(), BUNDLED.len());
        for (n, (m, _)) in NAMES.iter().zip(BUNDLED) {
            assert_eq!(n, m);
        }
    }
}
