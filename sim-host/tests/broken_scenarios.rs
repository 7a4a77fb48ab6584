//! Broken scenario files get a located, named error and never a panic.

use proptest::prelude::*;
use sim_host::builtin::SITES;
use sim_host::scenario::{ScenarioError, parse_bytes, parse_str};

fn storage() -> &'static str {
    SITES[0].text
}

fn factory() -> &'static str {
    SITES[1].text
}

fn error_of(text: &str) -> ScenarioError {
    match parse_str(text, "broken.toml") {
        Ok(_) => panic!("the broken file was accepted"),
        Err(e) => e,
    }
}

#[test]
fn shipped_sites_are_valid() {
    for site in SITES {
        let scenario = parse_str(site.text, site.name).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(scenario.name, site.name);
    }
}

#[test]
fn missing_field_is_named() {
    let text = storage().replace("steps = 700\n", "");
    let e = error_of(&text);
    assert!(e.message.contains("missing field `steps`"), "{e}");
    assert_eq!(e.file, "broken.toml");
}

#[test]
fn a_missing_section_is_named_as_a_section() {
    let text = storage();
    let start = text.find("\n[incident]\n").expect("storage has [incident]");
    let end = text[start + 1..]
        .find("\n[")
        .map_or(text.len(), |i| start + 1 + i);
    let e = error_of(&format!("{}{}", &text[..start], &text[end..]));
    assert!(e.message.contains("no [incident] section"), "{e}");
    assert_eq!(e.position, None, "{e}");
}

#[test]
fn a_bad_value_in_an_inline_table_names_its_field() {
    let text = SITES[2].text.replacen("at = [2, 1]", "at = [-1, 0]", 1);
    let e = error_of(&text);
    assert_eq!(e.field, "node[0].at", "{e}");
    assert!(e.position.is_some(), "{e}");
}

#[test]
fn negative_assets_are_located() {
    let text = storage().replacen("assets = 200", "assets = -5", 1);
    let e = error_of(&text);
    let line = text
        .lines()
        .position(|l| l.contains("assets = -5"))
        .unwrap()
        + 1;
    assert_eq!(e.position.map(|p| p.0), Some(line), "{e}");
    assert_eq!(e.field, "area.assets", "{e}");
}

#[test]
fn unknown_node_id_is_reported() {
    let e = error_of(&storage().replacen("{ from = 196,", "{ from = 900,", 1));
    assert!(e.message.contains("unknown node id 900"), "{e}");
    assert_eq!(e.field, "spread_graph.edges[0]");
    let text = storage().replacen("nodes = [\n    0,", "nodes = [\n    4000,", 1);
    let e = error_of(&text);
    assert!(e.message.contains("unknown node id 4000"), "{e}");
    assert_eq!(e.field, "assignments.nodes");
    assert!(e.position.is_some());
}

#[test]
fn disconnected_graph_is_reported() {
    // Without its cross aisles the factory's four lines fall apart.
    let start = factory().find("edges = [[").unwrap();
    let end = start + factory()[start..].find('\n').unwrap();
    let text = format!("{}edges = []{}", &factory()[..start], &factory()[end..]);
    let e = error_of(&text);
    assert!(e.message.contains("disconnected"), "{e}");
    assert!(e.field.starts_with("operation_graph"), "{e}");
}

#[test]
fn unknown_area_and_category_are_named() {
    let e = error_of(&storage().replacen("start_area = \"inbound\"", "start_area = \"lobby\"", 1));
    assert!(e.message.contains("unknown area `lobby`"), "{e}");
    let e = error_of(&storage().replacen("category = \"stock\"", "category = \"gold\"", 1));
    assert!(e.message.contains("unknown category `gold`"), "{e}");
}

#[test]
fn bad_incident_parameters_are_rejected() {
    let e = error_of(&storage().replacen("tau = 100.0", "tau = -1.0", 1));
    assert_eq!(e.field, "incident");
    let e = error_of(&storage().replacen("tau = 100.0", "tau = nan", 1));
    assert!(e.message.contains("finite"), "{e}");
}

#[test]
fn garbage_bytes_are_not_text() {
    let mut bytes = storage().as_bytes().to_vec();
    bytes.splice(100..100, [0xff, 0xfe, 0x00, 0x9c]);
    let e = parse_bytes(&bytes, "garbage.toml").err().unwrap();
    assert!(e.message.contains("not UTF-8"), "{e}");
    assert_eq!(
        e.position.map(|p| p.0),
        Some(storage()[..100].matches('\n').count() + 1)
    );
    let e = parse_bytes(b"\x00\x01\x02 binary = [", "garbage.toml")
        .err()
        .unwrap();
    assert!(!e.message.is_empty());
}

/// One mutation of a scenario text.
#[derive(Debug, Clone)]
enum Mutation {
    DeleteLine(usize),
    DuplicateLine(usize),
    Truncate(usize),
    NegateNumber(usize),
    HugeNumber(usize),
    InsertBytes(usize, Vec<u8>),
    FlipByte(usize, u8),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::DeleteLine),
        any::<usize>().prop_map(Mutation::DuplicateLine),
        any::<usize>().prop_map(Mutation::Truncate),
        any::<usize>().prop_map(Mutation::NegateNumber),
        any::<usize>().prop_map(Mutation::HugeNumber),
        (any::<usize>(), proptest::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(a, b)| Mutation::InsertBytes(a, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(a, b)| Mutation::FlipByte(a, b)),
    ]
}

fn apply(text: &str, m: &Mutation) -> Vec<u8> {
    let lines: Vec<&str> = text.lines().collect();
    let digits: Vec<usize> = text
        .char_indices()
        .filter(|(_, c)| c.is_ascii_digit())
        .map(|(i, _)| i)
        .collect();
    let bytes = text.as_bytes();
    if lines.is_empty() || digits.is_empty() || bytes.is_empty() {
        // Nothing left to mutate in this way; keep the text.
        return bytes.to_vec();
    }
    match m {
        Mutation::DeleteLine(i) => {
            let k = i % lines.len();
            lines
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != k)
                .map(|(_, l)| *l)
                .collect::<Vec<_>>()
                .join("\n")
                .into_bytes()
        }
        Mutation::DuplicateLine(i) => {
            let k = i % lines.len();
            let mut out: Vec<&str> = lines.clone();
            out.insert(k, lines[k]);
            out.join("\n").into_bytes()
        }
        Mutation::Truncate(i) => bytes[..i % bytes.len()].to_vec(),
        Mutation::NegateNumber(i) => {
            let at = digits[i % digits.len()];
            [&bytes[..at], b"-", &bytes[at..]].concat()
        }
        Mutation::HugeNumber(i) => {
            let at = digits[i % digits.len()];
            [&bytes[..at], b"99999", &bytes[at..]].concat()
        }
        Mutation::InsertBytes(i, b) => {
            let at = i % bytes.len();
            [&bytes[..at], b.as_slice(), &bytes[at..]].concat()
        }
        Mutation::FlipByte(i, b) => {
            let mut out = bytes.to_vec();
            let at = i % out.len();
            out[at] ^= b | 1;
            out
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// Any mutation of a shipped file is either still a valid scenario or a
    /// located error with a message; parsing never panics.
    #[test]
    fn mutated_files_never_panic(site in 0..SITES.len(), mutations in proptest::collection::vec(mutation(), 1..4)) {
        let mut bytes = SITES[site].text.as_bytes().to_vec();
        for m in &mutations {
            let text = String::from_utf8_lossy(&bytes).into_owned();
            bytes = apply(&text, m);
        }
        match parse_bytes(&bytes, "mutated.toml") {
            Ok(scenario) => prop_assert!(scenario.site.node_count() > 0),
            Err(e) => {
                prop_assert!(!e.message.is_empty());
                prop_assert!(e.to_string().starts_with("mutated.toml"));
            }
        }
    }
}

#[test]
fn the_documented_example_is_valid() {
    let doc = include_str!("../../docs/SCENARIOS.md");
    let start = doc.find("```toml\n").expect("an example") + "```toml\n".len();
    let end = start + doc[start..].find("```").expect("its end");
    let scenario =
        parse_str(&doc[start..end], "docs/SCENARIOS.md").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(scenario.site.node_count(), 3);
    assert_eq!(scenario.assignment_sequence(1).len(), 4);
}

/// Issue: a lattice of 10,000 x 10,000 cells was built (10^8 nodes) before
/// the node limit was checked; the limit now comes first.
#[test]
fn a_huge_lattice_is_refused_before_it_is_built() {
    let xs: Vec<String> = (0..10_000).map(|x| x.to_string()).collect();
    let lattice = format!(
        "lattice = {{ xs = [{}], ys = [{}] }}",
        xs.join(","),
        xs.join(",")
    );
    let text = storage().replacen(
        "lattice = { xs = [6, 8, 10, 12, 14, 16, 18, 20, 22, 24], ys = [1, 3, 4, 6, 8, 9, 11, 13, 15, 16, 18, 20, 21, 23] }",
        &lattice,
        1,
    );
    assert_ne!(text, storage());
    let e = error_of(&text);
    assert_eq!(e.field, "node", "{e}");
    assert!(e.message.contains("make 100000"), "{e}");
}

/// Issue: assets near the u32 maximum overflowed when a salvage unloaded;
/// a site's assets must now add up to at most u32::MAX.
#[test]
fn assets_that_could_overflow_are_refused() {
    let text = storage().replacen("assets = 200", "assets = 4000000000", 1);
    let e = error_of(&text);
    assert_eq!(e.field, "assets", "{e}");
    assert!(e.message.contains("more than 4294967295"), "{e}");
}

/// Issue: more than 256 areas were accepted and the byte area index wrapped.
#[test]
fn more_than_256_areas_are_refused() {
    let mut text = storage().to_string();
    for i in 0..253 {
        text.push_str(&format!(
            "\n[[area]]\nname = \"extra{i}\"\nassets = 1\ncategory = \"stock\"\n"
        ));
    }
    let e = error_of(&text);
    assert_eq!(e.field, "area", "{e}");
    assert!(e.message.contains("257 areas"), "{e}");
}

/// Issue: reward weights were not checked (NaN, inf, 1e300 passed).
#[test]
fn reward_weights_must_be_finite_and_bounded() {
    for bad in ["nan", "inf", "1e300"] {
        let text = format!("{}\n[reward]\nsucc = {bad}\n", storage());
        let e = error_of(&text);
        assert_eq!(e.field, "reward.succ", "{bad}: {e}");
    }
    let fine = format!("{}\n[reward]\nsucc = 2.0\n", storage());
    assert!(parse_str(&fine, "fine.toml").is_ok());
}

/// Issue: control characters in names passed and broke the SVG and tables.
#[test]
fn control_characters_in_names_are_refused() {
    let e = error_of(&storage().replacen("name = \"stock\"", "name = \"st\\u001bock\"", 1));
    assert_eq!(e.field, "category[1].name", "{e}");
    assert!(e.message.contains("control character"), "{e}");
    let e = error_of(&storage().replacen("name = \"storage\"\n", "name = \"sto\\nrage\"\n", 1));
    assert_eq!(e.field, "name", "{e}");
}
