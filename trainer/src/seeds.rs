//! The first seed of every kind of episode the trainer plays: one table, so
//! no two uses share seeds and none touches the evaluation seeds.
//!
//! | range | used for |
//! |---|---|
//! | 0.. (0..50 by convention) | evaluation (`trainer eval`, `sim-host run`): no fit, run or selection plays them |
//! | 1,000,000.. | `sim-host calibrate` (`sim_host::calibrate::CALIBRATION_SEEDS`) |
//! | [`DAGGER`].. | DAgger warm starts: + iteration x 10,000 + team x 1,000 + episode |
//! | [`IMITATION`].. | the imitation fits: + (site x 100 + team x 10) x 1,000 (+ 500 for the actor) + episode |
//! | [`PREDICTOR_TRAINING`].. | GRU training: + (site x 10 + team) x 1,000 + episode |
//! | [`PREDICTOR_HELD_OUT`].. | GRU scoring: + site x 1,000 + episode |
//! | [`MARL_TRAINING`].. | MADDPG / P-MADDPG rollouts: + seed x 10^9 + round x episodes per round + episode |
//! | [`INT8_CALIBRATION`].. | activation ranges of the int8 export |
//! | [`INT8_AGREEMENT`].. | the int8 export's agreement check |
//! | [`VALIDATION`].. | validation (model selection) of runs and warm starts, the same seeds every time |

/// DAgger warm starts (`trainer warm-start`).
pub const DAGGER: u64 = 2_000_000;
/// The imitation fits (`trainer imitate`).
pub const IMITATION: u64 = 3_000_000;
/// GRU training rollouts (`trainer train-predictor`).
pub const PREDICTOR_TRAINING: u64 = 4_000_000;
/// GRU held-out rollouts (never used in training).
pub const PREDICTOR_HELD_OUT: u64 = 5_000_000;
/// MADDPG / P-MADDPG training rollouts.
pub const MARL_TRAINING: u64 = 6_000_000;
/// Episodes whose rows calibrate the int8 actor.
pub const INT8_CALIBRATION: u64 = 7_000_000;
/// Held-out states the int8 actor's agreement is checked on.
pub const INT8_AGREEMENT: u64 = 8_000_000;
/// Validation episodes the best actor and the teacher are chosen on.
pub const VALIDATION: u64 = 9_000_000;

/// The site's slot in the per-site ranges above ("site" in the table): the
/// built-in site's fixed `seed_slot` (`sim_host::builtin::SITES`), so a
/// site's data do not depend on which other sites there are or their
/// order; for a scenario file, a slot derived from its name (FNV-1a).
///
/// ```
/// let factory = sim_host::builtin::resolve("factory").unwrap();
/// assert_eq!(trainer::seeds::site_slot(&factory), 1);
/// ```
pub fn site_slot(scenario: &sim_host::Scenario) -> u64 {
    use sim_host::builtin::{SEED_SLOTS, find};
    match find(&scenario.name) {
        Some(site) => site.seed_slot,
        None => {
            let hash = scenario
                .name
                .bytes()
                .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                    (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
                });
            hash % SEED_SLOTS
        }
    }
}

/// Most DAgger iterations (after the teacher's own) a warm start may run.
pub const DAGGER_MAX_ITERATIONS: usize = 99;
/// Most DAgger episodes per team size and iteration.
pub const DAGGER_MAX_EPISODES: u64 = 999;

// DAgger's largest seed (the last iteration, the third team, the last
// episode) stays in its range.
const _: () = assert!(
    DAGGER + DAGGER_MAX_ITERATIONS as u64 * 10_000 + 2 * 1_000 + DAGGER_MAX_EPISODES < IMITATION
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ranges_are_apart_and_above_the_evaluation_and_calibration_seeds() {
        let bases = [
            DAGGER,
            IMITATION,
            PREDICTOR_TRAINING,
            PREDICTOR_HELD_OUT,
            MARL_TRAINING,
            INT8_CALIBRATION,
            INT8_AGREEMENT,
            VALIDATION,
        ];
        let calibrate = sim_host::calibrate::CALIBRATION_SEEDS;
        assert!(bases[0] >= calibrate.end);
        // Each range has a million seeds to itself.
        for pair in bases.windows(2) {
            assert!(pair[1] >= pair[0] + 1_000_000, "{pair:?}");
        }
    }
}
