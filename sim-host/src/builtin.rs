//! The paper's three sites, shipped as scenario files and compiled in: the
//! registry of built-in sites. A new built-in site is one entry of
//! [`SITES`] (and its file under `scenarios/`); everything that runs on
//! every site (the CLI's `scenarios`, the trainer's predictor and imitation
//! data, the invariant tests, the benches) reads this table.
//!
//! ```
//! let names: Vec<_> = sim_host::builtin::names().collect();
//! assert_eq!(names, ["storage", "factory", "airport"]);
//! let airport = sim_host::builtin::resolve("airport").unwrap();
//! assert_eq!(airport.name, "airport");
//! ```

use std::path::Path;

use crate::scenario::{self, Scenario, ScenarioError};

/// A built-in site.
#[derive(Clone, Copy, Debug)]
pub struct BuiltinSite {
    /// The name `--scenario` takes.
    pub name: &'static str,
    /// The scenario file's text.
    pub text: &'static str,
    /// The site's place in the trainer's per-site seed ranges: fixed per
    /// site (not its position in this table), so adding, removing or
    /// reordering sites changes no other site's training data. Distinct,
    /// and below [`SEED_SLOTS`].
    pub seed_slot: u64,
}

/// Seed slots a site may take (the trainer's per-site seed ranges leave
/// room for this many sites).
pub const SEED_SLOTS: u64 = 10;

/// Every built-in site.
pub const SITES: &[BuiltinSite] = &[
    BuiltinSite {
        name: "storage",
        text: include_str!("../../scenarios/storage.toml"),
        seed_slot: 0,
    },
    BuiltinSite {
        name: "factory",
        text: include_str!("../../scenarios/factory.toml"),
        seed_slot: 1,
    },
    BuiltinSite {
        name: "airport",
        text: include_str!("../../scenarios/airport.toml"),
        seed_slot: 2,
    },
];

// Seed slots are distinct and in range.
const _: () = {
    let mut i = 0;
    while i < SITES.len() {
        assert!(SITES[i].seed_slot < SEED_SLOTS);
        let mut j = 0;
        while j < i {
            assert!(SITES[i].seed_slot != SITES[j].seed_slot);
            j += 1;
        }
        i += 1;
    }
};

/// The built-in site called `name`.
pub fn find(name: &str) -> Option<&'static BuiltinSite> {
    SITES.iter().find(|s| s.name == name)
}

/// The names of the built-in sites, in table order.
pub fn names() -> impl Iterator<Item = &'static str> {
    SITES.iter().map(|s| s.name)
}

impl BuiltinSite {
    /// The site's scenario, parsed.
    pub fn scenario(&self) -> Result<Scenario, ScenarioError> {
        scenario::parse_str(self.text, &format!("builtin:{}", self.name))
    }
}

/// Every built-in site's scenario, in table order.
pub fn all() -> Result<Vec<Scenario>, ScenarioError> {
    SITES.iter().map(BuiltinSite::scenario).collect()
}

/// A built-in site by name, or a scenario file by path.
pub fn resolve(name_or_path: &str) -> Result<Scenario, ScenarioError> {
    match find(name_or_path) {
        Some(site) => site.scenario(),
        None if Path::new(name_or_path).exists() => scenario::load_file(Path::new(name_or_path)),
        None => Err(ScenarioError {
            file: name_or_path.to_string(),
            position: None,
            field: String::new(),
            message: format!(
                "no such scenario file, and not a built-in site ({})",
                names().collect::<Vec<_>>().join(", ")
            ),
        }),
    }
}
