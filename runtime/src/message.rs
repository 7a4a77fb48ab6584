//! What a vehicle receives and sends each step (Algorithm 1 of the paper).
//!
//! Inputs: its perception of nearby nodes, the shared incident set V^f, its
//! teammates' predicted sets T_{t+1} and next decisions u_{t+1}, the
//! assignment progress omega_t, and its own position. Outputs: the chosen
//! target and next move, and its broadcast of T_{t+1}, the V^f changes it saw
//! and u_{t+1}. The byte layout is in `docs/PROTOCOL.md`; [`crate::frame`]
//! wraps these in versioned, sequenced, CRC-protected frames.

use heapless::Vec;
use serde::{Deserialize, Serialize};

use crate::world::{
    Action, GENERAL_MAX_ASSIGNMENTS, GENERAL_MAX_NODES, MAX_ASSIGNMENTS, MAX_NODES, MAX_VEHICLES,
    NodeId, NodeState,
};

/// Node ids a [`NodeSet`] holds on the wire: the general build's
/// [`MAX_NODES`], whatever this build's capacity (so every build reads
/// every other's frames).
pub const WIRE_NODES: usize = GENERAL_MAX_NODES;
/// Assignment indices an [`AssignmentSet`] holds on the wire: the general
/// build's [`MAX_ASSIGNMENTS`].
pub const WIRE_ASSIGNMENTS: usize = GENERAL_MAX_ASSIGNMENTS;

// A build's capacities never pass the wire's (build.rs refuses it).
const _: () = assert!(MAX_NODES <= WIRE_NODES && MAX_ASSIGNMENTS <= WIRE_ASSIGNMENTS);

/// Most node observations in one input (local perception).
pub const MAX_PERCEIVED: usize = 64;
/// Most entries of the shared incident set carried in one frame.
pub const MAX_INCIDENTS: usize = MAX_NODES;
/// Most V^f changes reported in one output.
pub const MAX_CHANGES: usize = 64;

/// The most bytes postcard writes for each kind of field (varints: 7 bits a
/// byte; `f32` raw; an enum's variant and an `Option`'s tag one byte while
/// they have fewer than 128 cases), from which the largest message of each
/// kind is counted ([`MAX_INPUT_LEN`], [`MAX_OUTPUT_LEN`],
/// [`crate::mission::MAX_FILE_LEN`]).
pub(crate) mod widths {
    /// A `u8`.
    pub const U8: usize = 1;
    /// A `u16` (varint).
    pub const U16: usize = varint(u16::MAX as usize);
    /// A `u32` (varint).
    pub const U32: usize = varint(u32::MAX as usize);
    /// An `f32`.
    pub const F32: usize = 4;
    /// An enum's variant, or an `Option`'s tag.
    pub const TAG: usize = 1;

    /// Bytes of the varint of `max`.
    pub const fn varint(max: usize) -> usize {
        let mut bytes = 1;
        let mut rest = max >> 7;
        while rest > 0 {
            bytes += 1;
            rest >>= 7;
        }
        bytes
    }

    /// Bytes of a list of at most `len` items of at most `item` bytes.
    pub const fn list(len: usize, item: usize) -> usize {
        varint(len) + len * item
    }
}

use widths::{F32, TAG, U8, U16, U32, list};

const NODE_ID: usize = U16;
const ACTION: usize = NODE_ID + TAG;
const NODE_SET: usize = WIRE_NODES / 32 * U32;
const ASSIGNMENT_SET: usize = WIRE_ASSIGNMENTS / 32 * U32;
const NODE_REPORT: usize = NODE_ID + TAG + F32 + U32 + U16;
const POSITION: usize = NODE_ID + (TAG + NODE_ID) + U16 + U32 + U16 + (TAG + ACTION);
const TEAMMATE_REPORT: usize = U8 + NODE_ID + (TAG + ACTION) + NODE_SET;

/// The longest [`VehicleInput`] of this build's capacities, in postcard
/// bytes (every list full, every number at its widest): the largest input
/// payload a controller of this build has to hold (a test encodes such an
/// input). At most [`crate::frame::MAX_PAYLOAD`], the protocol's limit.
///
/// ```
/// use runtime::message::MAX_INPUT_LEN;
/// use runtime::world::{GENERAL_MAX_NODES, MAX_NODES};
///
/// if MAX_NODES == GENERAL_MAX_NODES {
///     assert_eq!(MAX_INPUT_LEN, 5653);
/// }
/// ```
pub const MAX_INPUT_LEN: usize = U16
    + POSITION
    + list(MAX_PERCEIVED, NODE_REPORT)
    + list(MAX_INCIDENTS, NODE_REPORT)
    + list(MAX_VEHICLES - 1, TEAMMATE_REPORT)
    + ASSIGNMENT_SET;

/// The longest [`VehicleOutput`], in postcard bytes: the largest output
/// payload a controller sends.
///
/// ```
/// assert_eq!(runtime::message::MAX_OUTPUT_LEN, 1078);
/// ```
pub const MAX_OUTPUT_LEN: usize =
    U16 + (TAG + ACTION) + (TAG + NODE_ID) + TAG + NODE_SET + list(MAX_CHANGES, NODE_REPORT);

/// A set of node ids, one bit per node ([`WIRE_NODES`] bits).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NodeSet(pub [u32; WIRE_NODES / 32]);

impl NodeSet {
    /// Adds `node`; ids out of range are ignored.
    pub fn insert(&mut self, node: NodeId) {
        if let Some(word) = self.0.get_mut(node.index() / 32) {
            *word |= 1 << (node.index() % 32);
        }
    }

    /// Removes `node`; ids out of range are ignored.
    pub fn remove(&mut self, node: NodeId) {
        if let Some(word) = self.0.get_mut(node.index() / 32) {
            *word &= !(1 << (node.index() % 32));
        }
    }

    /// Removes the member of least id and gives it (`None` when empty).
    ///
    /// ```
    /// use runtime::message::NodeSet;
    /// use runtime::world::NodeId;
    /// let mut set = NodeSet::default();
    /// set.insert(NodeId(70));
    /// set.insert(NodeId(9));
    /// assert_eq!(set.take_first(), Some(NodeId(9)));
    /// assert_eq!(set.take_first(), Some(NodeId(70)));
    /// assert_eq!(set.take_first(), None);
    /// ```
    pub fn take_first(&mut self) -> Option<NodeId> {
        let (w, word) = self
            .0
            .iter_mut()
            .enumerate()
            .find(|(_, word)| **word != 0)?;
        let bit = word.trailing_zeros();
        *word &= *word - 1;
        Some(NodeId((w * 32) as u16 + bit as u16))
    }

    /// Whether `node` is in the set (false out of range).
    pub fn contains(&self, node: NodeId) -> bool {
        self.0
            .get(node.index() / 32)
            .is_some_and(|word| word & (1 << (node.index() % 32)) != 0)
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.0.iter().all(|w| *w == 0)
    }

    /// The members in increasing id order.
    ///
    /// ```
    /// use runtime::message::NodeSet;
    /// use runtime::world::NodeId;
    /// let mut set = NodeSet::default();
    /// for i in [40, 3, 200, 31, 32] {
    ///     set.insert(NodeId(i));
    /// }
    /// let ids: Vec<u16> = set.iter().map(|n| n.0).collect();
    /// assert_eq!(ids, [3, 31, 32, 40, 200]);
    /// ```
    pub fn iter(&self) -> impl Iterator<Item = NodeId> + '_ {
        self.0.iter().enumerate().flat_map(|(w, word)| {
            let mut bits = *word;
            core::iter::from_fn(move || {
                if bits == 0 {
                    return None;
                }
                let bit = bits.trailing_zeros();
                bits &= bits - 1;
                Some(NodeId((w * 32) as u16 + bit as u16))
            })
        })
    }

    /// The union of two sets.
    pub fn union(&self, other: &NodeSet) -> NodeSet {
        let mut out = *self;
        for (a, b) in out.0.iter_mut().zip(other.0.iter()) {
            *a |= *b;
        }
        out
    }
}

/// A set of assignment indices, one bit per assignment
/// ([`WIRE_ASSIGNMENTS`] bits): the finished part of omega_t.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct AssignmentSet(pub [u32; WIRE_ASSIGNMENTS / 32]);

impl AssignmentSet {
    /// Adds assignment `k`; indices out of range are ignored.
    pub fn insert(&mut self, k: usize) {
        if let Some(word) = self.0.get_mut(k / 32) {
            *word |= 1 << (k % 32);
        }
    }

    /// Whether assignment `k` is in the set (false out of range).
    pub fn contains(&self, k: usize) -> bool {
        self.0
            .get(k / 32)
            .is_some_and(|word| word & (1 << (k % 32)) != 0)
    }
}

/// What is known of one node: its state, severity and assets, and when.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeReport {
    /// The node.
    pub node: NodeId,
    /// Its state.
    pub state: NodeState,
    /// Its severity f_i(t).
    pub severity: f32,
    /// Its asset count w_i.
    pub assets: u32,
    /// The step at which it was seen.
    pub seen_at: u16,
}

/// Where the vehicle is and what it is doing (its own sensors).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Position {
    /// Last node reached.
    pub at: NodeId,
    /// Next node when on a lane.
    pub heading: Option<NodeId>,
    /// Cells travelled along the lane.
    pub travelled: u16,
    /// Assets carried for a salvage.
    pub load: u32,
    /// Steps of work done for the current decision.
    pub work_done: u16,
    /// The decision being carried out.
    pub current: Option<Action>,
}

/// What a teammate broadcast last step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TeammateReport {
    /// The teammate's vehicle id.
    pub vehicle: u8,
    /// Its position (last node reached).
    pub at: NodeId,
    /// Its next decision u_{t+1}.
    pub decision: Option<Action>,
    /// Its predicted set T_{t+1}.
    pub predicted: NodeSet,
}

/// A vehicle's inputs for one step.
///
/// Its `Deserialize` decodes in place element by element
/// ([`Deserialize::deserialize_in_place`]): serde's derived decoder built
/// each list whole on the stack and then copied it (3.6 KB for a sized
/// storage build's V^f), which the decoder's frame no longer holds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VehicleInput {
    /// The step these inputs are for.
    pub t: u16,
    /// The vehicle's own position and decision.
    pub position: Position,
    /// Nodes within its perception radius, as seen now.
    pub perceived: Vec<NodeReport, MAX_PERCEIVED>,
    /// The shared incident set V^f as the team knows it: every node known to
    /// be on incident or scrapped (a node not listed is normal as far as the
    /// team knows).
    pub incidents: Vec<NodeReport, MAX_INCIDENTS>,
    /// Teammates' broadcasts.
    pub teammates: Vec<TeammateReport, { MAX_VEHICLES - 1 }>,
    /// omega_t: assignments completed or failed so far.
    pub finished: AssignmentSet,
}

impl VehicleInput {
    /// An input of step 0 with nothing in it (the vehicle at node 0): a
    /// place to decode inputs into
    /// ([`crate::frame::Receiver::receive_cobs_into`]).
    ///
    /// A function, not a constant: a constant this large is kept in flash
    /// whole (5.6 KB, lists' unused room included) and copied from there,
    /// where this writes the few fields that are not list room.
    pub fn empty() -> Self {
        Self {
            t: 0,
            position: Position {
                at: NodeId(0),
                heading: None,
                travelled: 0,
                load: 0,
                work_done: 0,
                current: None,
            },
            perceived: Vec::new(),
            incidents: Vec::new(),
            teammates: Vec::new(),
            finished: AssignmentSet([0; WIRE_ASSIGNMENTS / 32]),
        }
    }
}

/// The fields of [`VehicleInput`], in wire order.
const VEHICLE_INPUT_FIELDS: &[&str] = &[
    "t",
    "position",
    "perceived",
    "incidents",
    "teammates",
    "finished",
];

impl<'de> Deserialize<'de> for VehicleInput {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let mut input = Self::empty();
        Self::deserialize_in_place(deserializer, &mut input)?;
        Ok(input)
    }

    fn deserialize_in_place<D: serde::Deserializer<'de>>(
        deserializer: D,
        place: &mut Self,
    ) -> Result<(), D::Error> {
        deserializer.deserialize_struct(
            "VehicleInput",
            VEHICLE_INPUT_FIELDS,
            in_place::Input(place),
        )
    }
}

/// [`VehicleInput`]'s decoder in place: the struct's visitor, and seeds
/// that decode a field where it lies (a list element by element).
mod in_place {
    use core::fmt;

    use heapless::Vec;
    use serde::de::{DeserializeSeed, Error, MapAccess, SeqAccess, Visitor};
    use serde::{Deserialize, Deserializer};

    use super::{VEHICLE_INPUT_FIELDS, VehicleInput};

    /// Decodes a `T` into the place it borrows.
    pub(super) struct Field<'a, T>(pub(super) &'a mut T);

    impl<'de, T: Deserialize<'de>> DeserializeSeed<'de> for Field<'_, T> {
        type Value = ();

        fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
            T::deserialize_in_place(deserializer, self.0)
        }
    }

    /// Decodes a list into the `Vec` it borrows, one element at a time
    /// (more than `N` elements is an error, as for a `Vec` decoded whole).
    pub(super) struct List<'a, T, const N: usize>(pub(super) &'a mut Vec<T, N>);

    impl<'de, T: Deserialize<'de>, const N: usize> DeserializeSeed<'de> for List<'_, T, N> {
        type Value = ();

        fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
            deserializer.deserialize_seq(self)
        }
    }

    impl<'de, T: Deserialize<'de>, const N: usize> Visitor<'de> for List<'_, T, N> {
        type Value = ();

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            write!(f, "a list of at most {N} elements")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
            self.0.clear();
            while let Some(element) = seq.next_element()? {
                if self.0.push(element).is_err() {
                    return Err(A::Error::invalid_length(N + 1, &self));
                }
            }
            Ok(())
        }
    }

    /// The visitor of a [`VehicleInput`] decoded into the one it borrows:
    /// a sequence (postcard) or a map by field name.
    pub(super) struct Input<'a>(pub(super) &'a mut VehicleInput);

    impl Input<'_> {
        /// Field `i` (wire order) decoded by `next`, which gets its seed.
        fn field<E>(
            &mut self,
            i: usize,
            next: &mut dyn FnMut(Seed<'_>) -> Result<Option<()>, E>,
        ) -> Result<Option<()>, E> {
            let p = &mut *self.0;
            match i {
                0 => next(Seed::T(Field(&mut p.t))),
                1 => next(Seed::Position(Field(&mut p.position))),
                2 => next(Seed::Perceived(List(&mut p.perceived))),
                3 => next(Seed::Incidents(List(&mut p.incidents))),
                4 => next(Seed::Teammates(List(&mut p.teammates))),
                _ => next(Seed::Finished(Field(&mut p.finished))),
            }
        }
    }

    /// The seed of one field of [`VehicleInput`].
    pub(super) enum Seed<'a> {
        T(Field<'a, u16>),
        Position(Field<'a, super::Position>),
        Perceived(List<'a, super::NodeReport, { super::MAX_PERCEIVED }>),
        Incidents(List<'a, super::NodeReport, { super::MAX_INCIDENTS }>),
        Teammates(List<'a, super::TeammateReport, { super::MAX_VEHICLES - 1 }>),
        Finished(Field<'a, super::AssignmentSet>),
    }

    impl<'de> DeserializeSeed<'de> for Seed<'_> {
        type Value = ();

        fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
            match self {
                Seed::T(s) => s.deserialize(deserializer),
                Seed::Position(s) => s.deserialize(deserializer),
                Seed::Perceived(s) => s.deserialize(deserializer),
                Seed::Incidents(s) => s.deserialize(deserializer),
                Seed::Teammates(s) => s.deserialize(deserializer),
                Seed::Finished(s) => s.deserialize(deserializer),
            }
        }
    }

    impl<'de> Visitor<'de> for Input<'_> {
        type Value = ();

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("struct VehicleInput")
        }

        fn visit_seq<A: SeqAccess<'de>>(mut self, mut seq: A) -> Result<(), A::Error> {
            for i in 0..VEHICLE_INPUT_FIELDS.len() {
                let got = self.field(i, &mut |seed| seq.next_element_seed(seed))?;
                if got.is_none() {
                    return Err(A::Error::invalid_length(i, &self));
                }
            }
            Ok(())
        }

        fn visit_map<A: MapAccess<'de>>(mut self, mut map: A) -> Result<(), A::Error> {
            let mut seen = 0u8;
            while let Some(FieldName(name)) = map.next_key::<FieldName>()? {
                // An unknown field is skipped, as serde's derive does.
                let Some(i) = name else {
                    map.next_value::<serde::de::IgnoredAny>()?;
                    continue;
                };
                if seen & 1 << i != 0 {
                    return Err(A::Error::duplicate_field(field_name(i)));
                }
                seen |= 1 << i;
                self.field(i, &mut |seed| map.next_value_seed(seed).map(Some))?;
            }
            match (0..VEHICLE_INPUT_FIELDS.len()).find(|i| seen & 1 << i == 0) {
                Some(i) => Err(A::Error::missing_field(field_name(i))),
                None => Ok(()),
            }
        }
    }

    /// The name of field `i` (wire order).
    fn field_name(i: usize) -> &'static str {
        VEHICLE_INPUT_FIELDS.get(i).copied().unwrap_or("")
    }

    /// A field's name in a map, as its index in wire order (`None`: not
    /// a field of [`VehicleInput`]).
    struct FieldName(Option<usize>);

    impl<'de> Deserialize<'de> for FieldName {
        fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
            deserializer.deserialize_identifier(FieldNameVisitor)
        }
    }

    struct FieldNameVisitor;

    impl Visitor<'_> for FieldNameVisitor {
        type Value = FieldName;

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a field of VehicleInput")
        }

        fn visit_str<E: Error>(self, name: &str) -> Result<FieldName, E> {
            Ok(FieldName(
                VEHICLE_INPUT_FIELDS.iter().position(|f| *f == name),
            ))
        }

        fn visit_u64<E: Error>(self, i: u64) -> Result<FieldName, E> {
            let i = usize::try_from(i)
                .ok()
                .filter(|i| *i < VEHICLE_INPUT_FIELDS.len());
            Ok(FieldName(i))
        }
    }
}

/// Why a decision was taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum DecisionReason {
    /// The learned policy chose it.
    Policy,
    /// The safe rule chose it because the inputs were stale (older than the
    /// step the runtime expected).
    StaleInput,
    /// The safe rule chose it because the inputs were invalid (an id out of
    /// range, a position off the graph, a severity that is not a number).
    InvalidInput,
    /// The safe rule chose it because the step budget would be exceeded.
    OverBudget,
    /// The vehicle carries a salvage load and keeps delivering it.
    Delivering,
    /// No valid input arrived by the step's deadline: the vehicle stops
    /// where it is (no decision, no move) and raises its status line.
    MissingInput,
}

/// A vehicle's outputs for one step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VehicleOutput {
    /// The step these outputs are for.
    pub t: u16,
    /// The chosen target and what to do there (g_i), if any.
    pub decision: Option<Action>,
    /// The next node to drive to (the next move), if the vehicle moves.
    pub next: Option<NodeId>,
    /// Why this decision.
    pub reason: DecisionReason,
    /// The predicted set T_{t+1} to broadcast.
    pub predicted: NodeSet,
    /// V^f changes this vehicle saw, to broadcast.
    pub changes: Vec<NodeReport, MAX_CHANGES>,
}

impl VehicleOutput {
    /// The output of step `t` with nothing in it: no decision, no move,
    /// no prediction and no changes, for want of an input
    /// ([`DecisionReason::MissingInput`]); a place to decide a step into.
    pub fn none(t: u16) -> Self {
        Self {
            t,
            decision: None,
            next: None,
            reason: DecisionReason::MissingInput,
            predicted: NodeSet::default(),
            changes: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::ActionKind;

    /// A report with every number at its widest.
    fn widest_report() -> NodeReport {
        NodeReport {
            node: NodeId(u16::MAX),
            state: NodeState::Scrapped,
            severity: f32::MAX,
            assets: u32::MAX,
            seen_at: u16::MAX,
        }
    }

    fn widest_action() -> Option<Action> {
        Some(Action {
            target: NodeId(u16::MAX),
            kind: ActionKind::Guard,
        })
    }

    fn full<T: Clone, const N: usize>(item: T) -> Vec<T, N> {
        core::iter::repeat_n(item, N).collect()
    }

    fn encoded_len<T: Serialize>(message: &T) -> usize {
        let mut bytes = [0u8; 8192];
        postcard::to_slice(message, &mut bytes).unwrap().len()
    }

    #[test]
    fn the_widest_messages_take_their_stated_lengths() {
        let input = VehicleInput {
            t: u16::MAX,
            position: Position {
                at: NodeId(u16::MAX),
                heading: Some(NodeId(u16::MAX)),
                travelled: u16::MAX,
                load: u32::MAX,
                work_done: u16::MAX,
                current: widest_action(),
            },
            perceived: full(widest_report()),
            incidents: full(widest_report()),
            teammates: full(TeammateReport {
                vehicle: u8::MAX,
                at: NodeId(u16::MAX),
                decision: widest_action(),
                predicted: NodeSet([u32::MAX; WIRE_NODES / 32]),
            }),
            finished: AssignmentSet([u32::MAX; WIRE_ASSIGNMENTS / 32]),
        };
        assert_eq!(encoded_len(&input), MAX_INPUT_LEN);
        let output = VehicleOutput {
            t: u16::MAX,
            decision: widest_action(),
            next: Some(NodeId(u16::MAX)),
            reason: DecisionReason::MissingInput,
            predicted: NodeSet([u32::MAX; WIRE_NODES / 32]),
            changes: full(widest_report()),
        };
        assert_eq!(encoded_len(&output), MAX_OUTPUT_LEN);
        // A controller's output buffer holds the widest output, stuffed
        // over itself.
        let header = crate::frame::Header {
            kind: crate::frame::FrameKind::Output,
            vehicle: u8::MAX,
            seq: u32::MAX,
        };
        let mut buf = [0u8; crate::frame::in_place_len(MAX_OUTPUT_LEN)];
        assert!(crate::frame::encode_cobs_in_place(header, &output, &mut buf).is_ok());
        assert_eq!(widths::varint(127), 1);
        assert_eq!(widths::varint(128), 2);
    }

    #[test]
    fn sets_hold_their_members() {
        let mut s = NodeSet::default();
        s.insert(NodeId(0));
        s.insert(NodeId(255));
        s.insert(NodeId(256));
        assert!(s.contains(NodeId(0)) && s.contains(NodeId(255)));
        assert!(!s.contains(NodeId(1)) && !s.contains(NodeId(256)));
        assert_eq!(s.len(), 2);
        let mut a = AssignmentSet::default();
        a.insert(1023);
        a.insert(5000);
        assert!(a.contains(1023) && !a.contains(1022) && !a.contains(5000));
    }
}
