//! Scene sections a plugin owns (`mapping`, `mission`): the engine keeps the RON value as
//! written and the plugin that reads it parses and validates it into its own settings type,
//! as policies do with `policy`. Errors stay located: a parse error inside the value is
//! reported at its line and column in the scene file.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize};

use super::error::{display_file, message_and_fix};
use super::locate::{locate, parse_path};
use super::{Scene, SceneError};

/// How sections are read and written: as the rest of the scene, `Some` may be left out.
fn options() -> ron::Options {
    ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
}

/// The RON value of a section, e.g. `(voxel: 0.04, carve: true)`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PluginSection {
    /// The value's text, trimmed.
    pub ron: String,
}

impl PluginSection {
    /// The section of a settings value built in code (e.g. a command-line override).
    pub fn of<T: Serialize>(settings: &T) -> Self {
        Self {
            ron: options()
                .to_string(settings)
                .expect("settings types serialise to RON"),
        }
    }

    /// Parses the section into the plugin's settings type `T`; `field` is the section's name
    /// in the scene (`mapping`), so a parse error names the file, line and column inside it.
    pub fn parse<T: DeserializeOwned>(&self, scene: &Scene, field: &str) -> Result<T, SceneError> {
        options().from_str(&self.ron).map_err(|e| {
            let (message, fix) = message_and_fix(&e.code);
            // Where the value starts in the scene's text (nothing to point at in a scene built
            // in code, or one whose field was replaced after loading).
            let text = &scene.source.text;
            let (line, col) = if text.is_empty() {
                (0, 0)
            } else {
                let (l0, c0) = locate(text, &parse_path(field));
                match e.span.start.line {
                    1 => (l0, c0 + e.span.start.col.saturating_sub(1)),
                    l => (l0 + l - 1, e.span.start.col),
                }
            };
            SceneError::Invalid {
                file: display_file(scene.source.path.as_deref()),
                line,
                col,
                field: field.to_string(),
                message,
                fix,
            }
        })
    }
}

impl<'de> Deserialize<'de> for PluginSection {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let raw: Box<ron::value::RawValue> = Deserialize::deserialize(d)?;
        Ok(Self {
            ron: raw.get_ron().trim().to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Settings {
        voxel: f32,
    }

    fn scene(text: &str) -> Scene {
        Scene::from_ron(text, Some("s.ron".into())).unwrap()
    }

    const BASE: &str = "Scene(name: \"s\", map: Ascii([\"..\"]), agents: Explicit([(start: (0, 0), goal: (0, 1))]), policy: Greedy(),\n";

    #[test]
    fn a_section_parses_into_the_plugins_type() {
        let s = scene(&format!("{BASE}    mapping: (voxel: 0.05),\n)"));
        let m: Settings = s.mapping.as_ref().unwrap().parse(&s, "mapping").unwrap();
        assert_eq!(m, Settings { voxel: 0.05 });
    }

    #[test]
    fn an_error_inside_a_section_points_into_the_file() {
        let s = scene(&format!("{BASE}    mapping: (\n        voxle: 0.05),\n)"));
        let e = s
            .mapping
            .as_ref()
            .unwrap()
            .parse::<Settings>(&s, "mapping")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("s.ron:3:"), "{e}");
        assert!(e.contains("voxle") && e.contains("voxel"), "{e}");
    }

    #[test]
    fn settings_written_in_code_read_back() {
        #[derive(Serialize)]
        struct Out {
            voxel: f32,
        }
        let section = PluginSection::of(&Out { voxel: 0.02 });
        let s = scene(&format!("{BASE})"));
        let m: Settings = section.parse(&s, "mapping").unwrap();
        assert_eq!(m.voxel, 0.02);
    }
}
