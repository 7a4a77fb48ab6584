//! The paper's three sites, shipped as scenario files and compiled in.

use std::path::Path;

use crate::scenario::{self, Scenario, ScenarioError};

/// `(name, file text)` of every built-in site.
pub const BUILTIN: &[(&str, &str)] = &[
    ("storage", include_str!("../../scenarios/storage.toml")),
    ("factory", include_str!("../../scenarios/factory.toml")),
    ("airport", include_str!("../../scenarios/airport.toml")),
];

/// A built-in site by name, or a scenario file by path.
pub fn resolve(name_or_path: &str) -> Result<Scenario, ScenarioError> {
    match BUILTIN.iter().find(|(name, _)| *name == name_or_path) {
        Some((name, text)) => scenario::parse_str(text, &format!("builtin:{name}")),
        None if Path::new(name_or_path).exists() => scenario::load_file(Path::new(name_or_path)),
        None => Err(ScenarioError {
            file: name_or_path.to_string(),
            position: None,
            field: String::new(),
            message: format!(
                "no such scenario file, and not a built-in site ({})",
                BUILTIN
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }),
    }
}
