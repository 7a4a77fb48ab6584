//! The mission file carries a site to a vehicle exactly: the decoded mission
//! has the same nodes, neighbour lists (in order), spread edges,
//! assignments, perception radius, initial incident count and incident
//! sites, a runtime holding it answers a recorded episode with the same
//! bytes, and damaged files get typed errors.

use runtime::decision::{Options, Runtime};
use runtime::frame::{FrameKind, MAX_FRAME, Receiver};
use runtime::message::VehicleInput;
use runtime::mission::{Mission, MissionError, ReadError};
use runtime::weights::GruWeights;
use runtime::world::{NodeId, OperationEdge, OperationGraph};
use sim_host::builtin::resolve;
use sim_host::link::append_frame;
use sim_host::record::record;

fn recorded(site: &str, seed: u64) -> sim_host::record::Recorded {
    let scenario = resolve(site).unwrap();
    let (agents, incidents) = scenario.default_team;
    record(&scenario, agents, incidents, seed).unwrap()
}

#[test]
fn a_mission_file_rebuilds_the_same_mission() {
    for site in ["storage", "factory", "airport"] {
        let scenario = resolve(site).unwrap();
        let rec = recorded(site, 1);
        let mission = Mission::from_bytes(&rec.mission).unwrap();
        let original = &scenario.site;
        assert_eq!(mission.site.nodes, original.nodes, "{site}");
        for id in original.node_ids() {
            assert_eq!(
                mission.site.operation.neighbours(id),
                original.operation.neighbours(id),
                "{site}: neighbours of {id:?}"
            );
            assert!(
                mission
                    .site
                    .spread
                    .out_edges(id)
                    .eq(original.spread.out_edges(id)),
                "{site}: spread edges of {id:?}"
            );
        }
        assert_eq!(mission.incident, scenario.incident);
        assert_eq!(mission.steps, scenario.steps);
        assert!(!mission.assignments.is_empty());
        assert_eq!(mission.perception_radius, scenario.perception_radius);
        assert_eq!(
            usize::from(mission.initial_incidents),
            scenario
                .default_team
                .1
                .min(scenario.incident_candidates.len()),
            "{site}"
        );
        let mut candidates = scenario.incident_candidates.clone();
        candidates.sort_unstable();
        assert_eq!(sites(&mission), candidates, "{site}");
        let mut again = vec![0u8; rec.mission.len() + 16];
        let n = mission.to_bytes(&mut again).unwrap();
        assert_eq!(&again[..n], &rec.mission[..], "{site}: re-encoding differs");
    }
}

/// The incident sites of `mission`, ascending.
fn sites(mission: &Mission) -> Vec<NodeId> {
    mission
        .site
        .node_ids()
        .filter(|&n| mission.incident_sites.contains(n))
        .collect()
}

/// Replays vehicle `v`'s recorded inputs through a runtime holding the
/// decoded mission; returns its COBS output stream.
fn replay(rec: &sim_host::record::Recorded, v: usize) -> Vec<u8> {
    let mission = Mission::from_bytes(&rec.mission).unwrap();
    let options = Options::deployed(v as u8);
    let mut rt = Runtime::new(&mission, GruWeights::embedded().unwrap(), options);
    let mut inbox = Receiver::new(FrameKind::Input, v as u8);
    let mut scratch = vec![0u8; MAX_FRAME];
    let mut stream = Vec::new();
    for frame in rec.vehicles[v].inputs.split_inclusive(|b| *b == 0) {
        let (input, _) = inbox
            .receive_cobs::<VehicleInput>(frame, &mut scratch)
            .unwrap();
        let output = rt.step(&input);
        append_frame(
            FrameKind::Output,
            v,
            u32::from(input.t),
            &output,
            &mut stream,
        )
        .unwrap();
    }
    stream
}

#[test]
fn a_runtime_holding_the_decoded_mission_answers_with_the_recorded_bytes() {
    for site in ["factory", "airport"] {
        let rec = recorded(site, 2);
        for v in 0..rec.vehicles.len() {
            assert!(!rec.vehicles[v].inputs.is_empty());
            assert!(
                replay(&rec, v) == rec.vehicles[v].outputs,
                "{site}: vehicle {v} answered differently"
            );
        }
    }
}

#[test]
fn damaged_mission_files_get_typed_errors() {
    let rec = recorded("airport", 0);
    let good = &rec.mission;
    assert!(matches!(
        Mission::from_bytes(&[]),
        Err(MissionError::Truncated)
    ));
    assert!(matches!(
        Mission::from_bytes(&good[..good.len() - 1]),
        Err(MissionError::BadChecksum)
    ));
    let mut flipped = good.clone();
    flipped[20] ^= 0x10;
    assert!(matches!(
        Mission::from_bytes(&flipped),
        Err(MissionError::BadChecksum)
    ));
    // Every truncation and every single-byte change is rejected or decodes; none panics.
    for cut in 0..good.len() {
        assert!(Mission::from_bytes(&good[..cut]).is_err());
    }
    // With the CRC made right again, every single-byte change reaches the
    // field checks: each is rejected with a typed error or decodes; none panics.
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR);
    let body = good.len() - 4;
    let mut rejected = 0;
    for at in 0..body {
        for delta in [1u8, 0x80] {
            let mut bad = good.clone();
            bad[at] = bad[at].wrapping_add(delta);
            let sum = crc.checksum(&bad[..body]);
            bad[body..].copy_from_slice(&sum.to_le_bytes());
            rejected += usize::from(Mission::from_bytes(&bad).is_err());
        }
    }
    assert!(rejected > 0);
    let mut buffer = vec![0u8; 8];
    let mission = Mission::from_bytes(good).unwrap();
    assert_eq!(
        mission.to_bytes(&mut buffer),
        Err(MissionError::BufferTooSmall)
    );
}

/// Decoding as the bytes arrive (`decode_from`, a controller reading its
/// link) takes exactly the file's length from the source, for a good file
/// and for a damaged one; a damaged file is refused as corrupt whatever
/// else its damage breaks (the CRC first, as for a file held whole); and a
/// source that fails is named as the error.
#[test]
fn a_mission_decoded_as_its_bytes_arrive_reads_exactly_its_length() {
    let rec = recorded("storage", 0);
    let good = &rec.mission;
    // Reads `file` through `decode_from`, with the file's bytes and then
    // more: how many it took, and the outcome.
    let stream = |file: &[u8]| {
        let mut mission = Mission::EMPTY;
        let mut taken = 0usize;
        let result = mission.decode_from(file.len(), || {
            let byte = file.get(taken).copied().unwrap_or(0x55);
            taken += 1;
            Ok::<u8, ()>(byte)
        });
        (taken, result.map(|()| mission))
    };
    let (taken, decoded) = stream(good);
    assert_eq!(taken, good.len());
    let decoded = decoded.unwrap();
    let whole = Mission::from_bytes(good).unwrap();
    let mut a = vec![0u8; good.len()];
    let mut b = vec![0u8; good.len()];
    assert_eq!(decoded.to_bytes(&mut a), whole.to_bytes(&mut b));
    assert_eq!(a, b);
    for at in (0..good.len()).step_by(7) {
        let mut bad = good.clone();
        bad[at] ^= 0x21;
        let (taken, result) = stream(&bad);
        assert_eq!(taken, good.len(), "change at {at}");
        assert_eq!(
            result.err(),
            Some(ReadError::Mission(MissionError::BadChecksum)),
            "change at {at}"
        );
    }
    // Too short to be a mission: refused, its bytes taken all the same.
    for short in 0..5 {
        let (taken, result) = stream(&good[..short]);
        assert_eq!(taken, short);
        assert_eq!(
            result.err(),
            Some(ReadError::Mission(MissionError::Truncated))
        );
    }
    // A source that fails a third of the way in.
    let mut mission = Mission::EMPTY;
    let mut taken = 0usize;
    let result = mission.decode_from(good.len(), || {
        taken += 1;
        if taken > good.len() / 3 {
            Err("link down")
        } else {
            Ok(good[taken - 1])
        }
    });
    assert_eq!(result, Err(ReadError::Source("link down")));
    assert_eq!(taken, good.len() / 3 + 1);
    assert!(
        mission.site.nodes.is_empty(),
        "a failed load leaves the mission empty"
    );
}

/// Every list at its capacity and every number at its largest: the file
/// still fits `MAX_FILE_LEN`, the bound a buffer for any mission is sized by.
#[test]
fn a_mission_at_capacity_fits_max_file_len() {
    use runtime::mission::MAX_FILE_LEN;
    use runtime::world::{AssetCategory, Assignment, NodeId};
    let rec = recorded("storage", 4);
    let mut m = Mission::from_bytes(&rec.mission).unwrap();
    while m
        .site
        .categories
        .push(AssetCategory { flammability: 1.0 })
        .is_ok()
    {}
    for node in m.site.nodes.iter_mut() {
        node.assets = u32::MAX;
    }
    m.assignments.clear();
    while m
        .assignments
        .push(Assignment {
            node: NodeId(m.site.nodes.len() as u16 - 1),
            release: u16::MAX,
            deadline: u16::MAX,
            value: u32::MAX,
        })
        .is_ok()
    {}
    m.steps = u16::MAX;
    m.carry_capacity = u32::MAX;
    let mut bytes = vec![0u8; MAX_FILE_LEN];
    let n = m.to_bytes(&mut bytes).expect("a mission at capacity fits");
    assert!(n <= MAX_FILE_LEN);
    assert!(n > rec.mission.len(), "the lists grew");
}

/// `mission` as a mission file, decoded again: what a vehicle would get.
fn round_trip(mission: &Mission) -> Result<Mission, MissionError> {
    let mut bytes = vec![0u8; runtime::mission::MAX_FILE_LEN];
    let n = mission.to_bytes(&mut bytes).expect("the mission encodes");
    Mission::from_bytes(&bytes[..n])
}

/// Issue: with a valid CRC the reader accepted what no scenario file may
/// hold and decided differently; it now checks the scenario file's rules.
#[test]
fn a_mission_file_is_held_to_the_scenario_rules() {
    let rec = recorded("factory", 1);
    let good = Mission::from_bytes(&rec.mission).unwrap();
    assert!(round_trip(&good).is_ok());
    let broken = |change: &dyn Fn(&mut Mission)| {
        let mut m = good.clone();
        change(&mut m);
        round_trip(&m).err()
    };
    let rule = |e: Option<MissionError>| matches!(e, Some(MissionError::BadRule(_)));
    assert!(rule(broken(&|m| m.steps = 0)));
    assert!(rule(broken(&|m| m.service_steps = 0)));
    assert!(rule(broken(&|m| m.carry_capacity = 0)));
    assert!(rule(broken(&|m| {
        m.site.width = 0;
        m.site.height = 0;
    })));
    assert!(matches!(
        broken(&|m| m.site.width = 3),
        Some(MissionError::OffGrid { .. })
    ));
    let lanes: Vec<OperationEdge> = good
        .site
        .node_ids()
        .flat_map(|a| {
            good.site
                .operation
                .neighbours(a)
                .iter()
                .filter(move |(b, _)| a.0 < b.0)
                .map(move |&(b, length)| OperationEdge { a, b, length })
        })
        .collect();
    let with_lanes = |lanes: Vec<OperationEdge>| {
        move |m: &mut Mission| {
            let n = m.site.node_count();
            m.site.operation = OperationGraph::new(n, &lanes).unwrap();
        }
    };
    let mut longer = lanes.clone();
    longer[0].length += 1;
    assert!(matches!(
        broken(&with_lanes(longer)),
        Some(MissionError::BadLaneLength { .. })
    ));
    let last = NodeId(good.site.node_count() as u16 - 1);
    let cut: Vec<OperationEdge> = lanes
        .iter()
        .copied()
        .filter(|l| l.a != last && l.b != last)
        .collect();
    assert!(rule(broken(&with_lanes(cut))));
    assert!(rule(broken(&|m| {
        m.site.nodes.clear();
        m.site.operation = OperationGraph::EMPTY;
        m.site.spread = runtime::world::SpreadGraph::EMPTY;
        m.assignments.clear();
        m.incident_sites = runtime::message::NodeSet::default();
        m.initial_incidents = 0;
    })));
}

#[test]
fn a_mission_file_begins_with_the_documented_bytes() {
    // The magic 0x534d4445 and the format 2, as postcard varints.
    let rec = recorded("factory", 2);
    assert_eq!(&rec.mission[..6], &[0xc5, 0x88, 0xb5, 0x9a, 0x05, 0x02]);
    let doc = include_str!("../../docs/PROTOCOL.md");
    assert!(doc.contains("`c5 88 b5 9a 05 02`"));
}

#[test]
fn neighbour_lists_follow_the_lanes_in_file_order() {
    // The documented rule: lane (a, b, length) appends (b, length) to a's
    // list and (a, length) to b's, in file order. The lanes are read from
    // the file's bytes as a peer would read them.
    use runtime::world::NodeState;
    type Rules = (u16, u16, u16, u16, u32, u16);
    type Node = (u8, u8, u8, u8, u32, f32, NodeState);
    for site in ["storage", "factory", "airport"] {
        let bytes = recorded(site, 1).mission;
        let mission = Mission::from_bytes(&bytes).unwrap();
        let rest = &bytes[..bytes.len() - 4];
        let (_, rest) = postcard::take_from_bytes::<(u32, u16, Rules, [f32; 6])>(rest).unwrap();
        let (categories, mut rest) = postcard::take_from_bytes::<u8>(rest).unwrap();
        for _ in 0..categories {
            rest = postcard::take_from_bytes::<f32>(rest).unwrap().1;
        }
        let (nodes, mut rest) = postcard::take_from_bytes::<u16>(rest).unwrap();
        for _ in 0..nodes {
            rest = postcard::take_from_bytes::<Node>(rest).unwrap().1;
        }
        let (lanes, mut rest) = postcard::take_from_bytes::<u16>(rest).unwrap();
        let mut lists: Vec<Vec<(NodeId, u16)>> = vec![Vec::new(); usize::from(nodes)];
        for _ in 0..lanes {
            let ((a, b, length), more) =
                postcard::take_from_bytes::<(u16, u16, u16)>(rest).unwrap();
            rest = more;
            lists[usize::from(a)].push((NodeId(b), length));
            lists[usize::from(b)].push((NodeId(a), length));
        }
        for id in mission.site.node_ids() {
            assert_eq!(
                mission.site.operation.neighbours(id),
                &lists[id.index()][..],
                "{site} {id:?}"
            );
        }
    }
}

/// The bytes a mission file ends with before its CRC, as documented:
/// (perception_radius u16, initial_incidents u16), then the count of
/// incident sites (u16) and each site's node id (u16), ascending.
fn tail(radius: u16, k: u16, sites: &[u16]) -> Vec<u8> {
    let mut buffer = [0u8; 16];
    let mut out = postcard::to_slice(&(radius, k, sites.len() as u16), &mut buffer)
        .unwrap()
        .to_vec();
    for &site in sites {
        out.extend_from_slice(postcard::to_slice(&site, &mut buffer).unwrap());
    }
    out
}

/// `file` with its last `old` bytes before the CRC replaced by `new`, and
/// the CRC made right again.
fn with_tail(file: &[u8], old: usize, new: &[u8]) -> Vec<u8> {
    let body = file.len() - 4;
    let mut out = file[..body - old].to_vec();
    out.extend_from_slice(new);
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR).checksum(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

#[test]
fn a_mission_file_carries_the_perception_radius_k_and_the_incident_sites() {
    let rec = recorded("factory", 1);
    let good = Mission::from_bytes(&rec.mission).unwrap();
    let ids: Vec<u16> = sites(&good).iter().map(|n| n.0).collect();
    assert!(ids.len() >= 2);
    let old = tail(good.perception_radius, good.initial_incidents, &ids);
    // The file ends with the documented fields, just before the CRC.
    let body = &rec.mission[..rec.mission.len() - 4];
    assert!(body.ends_with(&old), "the file does not end as documented");

    // The three fields round-trip, changed.
    let mut changed = good.clone();
    changed.perception_radius = 300;
    changed.initial_incidents = 2;
    changed.incident_sites = runtime::message::NodeSet::default();
    let last = NodeId(good.site.node_count() as u16 - 1);
    for node in [NodeId(0), last] {
        changed.incident_sites.insert(node);
    }
    let back = round_trip(&changed).unwrap();
    assert_eq!(back.perception_radius, 300);
    assert_eq!(back.initial_incidents, 2);
    assert_eq!(back.incident_sites, changed.incident_sites);
    assert_eq!(sites(&back), [NodeId(0), last]);
    // No sites and K = 0 is a mission too.
    changed.incident_sites = runtime::message::NodeSet::default();
    changed.initial_incidents = 0;
    let back = round_trip(&changed).unwrap();
    assert!(back.incident_sites.is_empty());

    // A site id out of range.
    let nodes = good.site.node_count() as u16;
    let mut out_of_range = good.clone();
    out_of_range.incident_sites.insert(NodeId(nodes));
    let index = ids.len();
    assert_eq!(
        round_trip(&out_of_range).err(),
        Some(MissionError::BadIncidentSite { index, node: nodes })
    );
    // Sites out of order, and a site twice (written by hand: the writer
    // lists a set, ascending).
    let (k, radius) = (good.initial_incidents, good.perception_radius);
    let mut swapped = ids.clone();
    swapped.swap(0, 1);
    assert_eq!(
        Mission::from_bytes(&with_tail(
            &rec.mission,
            old.len(),
            &tail(radius, k, &swapped)
        ))
        .err(),
        Some(MissionError::BadIncidentSite {
            index: 1,
            node: ids[0]
        })
    );
    let mut twice = ids.clone();
    twice.insert(1, ids[0]);
    assert_eq!(
        Mission::from_bytes(&with_tail(
            &rec.mission,
            old.len(),
            &tail(radius, k, &twice)
        ))
        .err(),
        Some(MissionError::BadIncidentSite {
            index: 1,
            node: ids[0]
        })
    );
    // The same bytes with the documented order read, and are the original.
    let same = with_tail(&rec.mission, old.len(), &tail(radius, k, &ids));
    assert_eq!(same, rec.mission);
    // K greater than the number of sites; no sites with K above 0.
    let too_many = ids.len() as u16 + 1;
    assert!(matches!(
        Mission::from_bytes(&with_tail(
            &rec.mission,
            old.len(),
            &tail(radius, too_many, &ids)
        )),
        Err(MissionError::BadRule(_))
    ));
    let mut more = good.clone();
    more.initial_incidents = too_many;
    assert!(matches!(round_trip(&more), Err(MissionError::BadRule(_))));
    let mut none = good.clone();
    none.incident_sites = runtime::message::NodeSet::default();
    assert!(matches!(round_trip(&none), Err(MissionError::BadRule(_))));
    // K equal to the number of sites is fine.
    let mut all = good.clone();
    all.initial_incidents = ids.len() as u16;
    assert!(round_trip(&all).is_ok());
}
