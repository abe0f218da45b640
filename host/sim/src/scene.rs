//! MJCF assembly: the committed arm scene (`assets/base.xml`) plus object fragments
//! (`assets/objects/*.xml`) whose `$NAME` placeholders are filled per episode.

use anyhow::{Result, bail};

/// The arm, table, lights and cameras.
pub const BASE_XML: &str = include_str!("../assets/base.xml");
const OBJECTS_MARKER: &str = "<!-- @OBJECTS@ -->";

/// Object fragments, by file stem.
pub mod objects {
    /// Button on top of a box.
    pub const BUTTON_TOP: &str = include_str!("../assets/objects/button_top.xml");
    /// Button on the front face of a box.
    pub const BUTTON_FRONT: &str = include_str!("../assets/objects/button_front.xml");
    /// Puck and target disc.
    pub const PUCK: &str = include_str!("../assets/objects/puck.xml");
    /// A 4 cm cube.
    pub const BLOCK: &str = include_str!("../assets/objects/block.xml");
    /// A round bowl.
    pub const BOWL: &str = include_str!("../assets/objects/bowl.xml");
    /// A rectangular tray.
    pub const TRAY: &str = include_str!("../assets/objects/tray.xml");
    /// Cabinet with a hinged door.
    pub const DOOR: &str = include_str!("../assets/objects/door.xml");
    /// Chest with a sliding drawer.
    pub const DRAWER: &str = include_str!("../assets/objects/drawer.xml");
    /// Faucet with a turning lever.
    pub const FAUCET: &str = include_str!("../assets/objects/faucet.xml");
}

/// A placeholder value: a number (written with full precision, so the same seed gives the
/// same model bit for bit) or text.
#[derive(Debug, Clone, Copy)]
pub enum Value<'a> {
    /// A number.
    Num(f64),
    /// Text, inserted verbatim.
    Text(&'a str),
}

/// Replaces every `$KEY` of `template` (keys are upper-case letters, digits and `_`) with its
/// value; a key without a value is an error.
pub fn fill(template: &str, values: &[(&str, Value<'_>)]) -> Result<String> {
    let mut out = String::with_capacity(template.len() + 64);
    let mut rest = template;
    while let Some(at) = rest.find('$') {
        out.push_str(&rest[..at]);
        let after = &rest[at + 1..];
        let end =
            after.find(|c: char| !(c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')).unwrap_or(after.len());
        let key = &after[..end];
        match values.iter().find(|(k, _)| *k == key) {
            Some((_, Value::Num(v))) => out.push_str(&format!("{v:?}")),
            Some((_, Value::Text(t))) => out.push_str(t),
            None => bail!("no value for placeholder ${key}"),
        }
        rest = &after[end..];
    }
    out.push_str(rest);
    Ok(out)
}

/// The full scene MJCF with `objects` inserted into the world body.
pub fn compose(objects: &str) -> Result<String> {
    if !BASE_XML.contains(OBJECTS_MARKER) {
        bail!("assets/base.xml lost its {OBJECTS_MARKER} marker");
    }
    Ok(BASE_XML.replacen(OBJECTS_MARKER, objects, 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_replaces_and_rejects_unknown_keys() {
        let s = fill("a $X b $NAME_2.", &[("X", Value::Num(0.5)), ("NAME_2", Value::Text("n"))]).unwrap();
        assert_eq!(s, "a 0.5 b n.");
        assert!(fill("$Y", &[]).unwrap_err().to_string().contains("$Y"));
        assert!(compose("<body/>").unwrap().contains("<body/>"));
    }
}
