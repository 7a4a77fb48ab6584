//! The static data a vehicle carries for a site: the map, the primary
//! assignment sequence and the rules of the episode.

use heapless::Vec;

use crate::spread::IncidentParams;
use crate::world::{Assignment, MAX_ASSIGNMENTS, Site};

/// Everything about a site and an episode that does not change while it
/// runs. The simulator builds it from a scenario; a vehicle holds it.
#[derive(Clone, Debug)]
pub struct Mission {
    /// The site in its initial state.
    pub site: Site,
    /// The primary assignment sequence O, ordered by deadline.
    pub assignments: Vec<Assignment, MAX_ASSIGNMENTS>,
    /// The incident model.
    pub incident: IncidentParams,
    /// Episode length t_max.
    pub steps: u16,
    /// Steps of work to finish an assignment (Delta t).
    pub service_steps: u16,
    /// Assets one vehicle carries per salvage trip.
    pub carry_capacity: u32,
    /// Steps to load or unload a salvage.
    pub load_steps: u16,
}
