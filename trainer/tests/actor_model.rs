//! The actor compiled into the runtime is the network its model file holds,
//! and the file says how it was made; a trained actor decides as its float
//! network on held-out states.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use runtime::actor::{
    ACTOR_MODEL, ACTOR_PROVENANCE, ACTOR_ROWS, Actor, ActorModel, MADDPG_ACTOR_MODEL,
    MADDPG_ACTOR_PROVENANCE,
};
use runtime::candidates::{ACTOR_FEATURES, MAX_CANDIDATES};
use trainer::marl::files::FloatActor;
use trainer::tflite;

#[test]
fn the_embedded_models_are_described_and_shaped_for_the_runtime() {
    for (bytes, provenance) in [
        (ACTOR_MODEL, ACTOR_PROVENANCE),
        (MADDPG_ACTOR_MODEL, MADDPG_ACTOR_PROVENANCE),
    ] {
        embedded_model(bytes, provenance);
    }
}

fn embedded_model(bytes: &[u8], provenance: &str) {
    let model = tflite::read(bytes).unwrap();
    assert_eq!(model.batch, ACTOR_ROWS);
    assert_eq!(model.layers[0].inputs, ACTOR_FEATURES);
    assert_eq!(model.layers.last().unwrap().outputs, 1);
    let description = tflite::description(bytes).unwrap();
    assert!(description.starts_with("edei-actor kind="), "{description}");
    assert_eq!(description, provenance);
}

#[test]
fn the_compiled_actors_follow_their_files() {
    compiled_follows(ACTOR_MODEL, ActorModel::PMaddpg);
    compiled_follows(MADDPG_ACTOR_MODEL, ActorModel::Maddpg);
}

fn compiled_follows(bytes: &[u8], compiled: ActorModel) {
    let model = tflite::read(bytes).unwrap();
    let actor = Actor::new(compiled);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut uniform = move || sim_host::draws::uniform_unit(&mut rng) * 2.0 - 1.0;
    let (mut agree, mut total, mut worst) = (0, 0, 0.0f32);
    let out_scale = model.layers.last().unwrap().output_scale;
    for _ in 0..200 {
        let rows: [[f32; ACTOR_FEATURES]; MAX_CANDIDATES] = core::array::from_fn(|_| {
            core::array::from_fn(|j| {
                if j < 3 {
                    f32::from(uniform() > 0.0)
                } else {
                    uniform()
                }
            })
        });
        let compiled = actor.scores(&rows);
        let reference: Vec<f32> = rows.iter().map(|r| model.evaluate(r)[0]).collect();
        for (a, b) in compiled.iter().zip(&reference) {
            // Both are whole output steps (int8 values times the scale): the
            // difference in steps is a whole number up to float rounding.
            worst = worst.max(((a - b).abs() / out_scale).round());
        }
        let best = |s: &[f32]| {
            (0..s.len())
                .max_by(|&i, &j| s[i].total_cmp(&s[j]).then(j.cmp(&i)))
                .unwrap()
        };
        agree += usize::from(best(&compiled) == best(&reference));
        total += 1;
    }
    assert!(
        worst <= 1.0,
        "compiled and reference differ by {worst} output steps"
    );
    assert!(
        agree * 100 >= 99 * total,
        "argmax agrees on {agree} of {total}"
    );
}

#[test]
fn a_written_model_reads_back() {
    let layers = vec![
        tflite::Dense {
            inputs: 3,
            outputs: 2,
            weights: vec![0.5, -0.2, 0.1, 0.3, 0.8, -0.6],
            bias: vec![0.1, -0.1],
            relu: true,
        },
        tflite::Dense {
            inputs: 2,
            outputs: 1,
            weights: vec![1.0, -0.5],
            bias: vec![0.05],
            relu: false,
        },
    ];
    let calibration = vec![vec![0.2, -0.3, 0.9], vec![-0.5, 0.5, 0.1]];
    let q = tflite::quantize(&layers, &calibration, 4);
    let bytes = tflite::write(&q, "edei-actor kind=untrained").unwrap();
    assert_eq!(tflite::read(&bytes).unwrap(), q);
    assert_eq!(
        tflite::description(&bytes).as_deref(),
        Some("edei-actor kind=untrained")
    );
    assert!(tflite::read(&bytes[..bytes.len() / 2]).is_err());
    let x = [0.2, -0.3, 0.9];
    let float = tflite::forward(&layers, &x)[0];
    assert!(
        (q.evaluate(&x)[0] - float).abs() < 0.05,
        "{} vs {float}",
        q.evaluate(&x)[0]
    );
}

/// The value of `key=` in the compiled actor's description.
fn provenance(key: &str) -> Option<String> {
    ACTOR_PROVENANCE
        .split_whitespace()
        .find_map(|f| f.strip_prefix(&format!("{key}=")))
        .map(str::to_string)
}

#[test]
fn the_compiled_trained_actor_decides_as_its_float_network_on_held_out_states() {
    if provenance("kind").as_deref() != Some("trained") {
        // Imitation weights have no float network on file; nothing to compare.
        assert!(
            ACTOR_PROVENANCE.contains("kind=imitation"),
            "{ACTOR_PROVENANCE}"
        );
        return;
    }
    let (scenario, algo) = (provenance("scenario").unwrap(), provenance("algo").unwrap());
    let run = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models")
        .join(format!("{scenario}-{algo}"));
    let float = FloatActor::load(&run.join("actor.float")).unwrap();
    let site = sim_host::builtin::resolve(&scenario).unwrap();
    let weights = runtime::weights::GruWeights::embedded().unwrap();
    let layers = float.dense();
    let actor = Actor::new(ActorModel::PMaddpg);
    let (mut agree, mut total) = (0usize, 0usize);
    for e in 0..2 {
        let env = trainer::marl::rollout::Env {
            scenario: &site,
            agents: float.agents,
            incidents: float.incidents,
            weights: &weights,
            prediction: float.algo.prediction(),
            teacher: None,
        };
        let rollout = env.rollout(
            &layers,
            None,
            trainer::marl::rollout::Record::DECISIONS,
            trainer::seeds::INT8_AGREEMENT + 100 + e,
        );
        for choice in &rollout.decisions {
            let compiled = actor.scores(&choice.rows);
            let int8 = trainer::team::best(&compiled[..choice.rows.len()]);
            agree += usize::from(int8 == choice.chosen);
            total += 1;
        }
    }
    assert!(total > 1000, "only {total} decisions");
    println!("the compiled actor agrees with the float one on {agree} of {total} decisions");
    // 98.5%: with the belief's guard candidates a decision has more close
    // calls (serve or guard at nodes of equal risk, a rescue beside a serve
    // at a node next to it), which per-tensor int8 cannot always resolve;
    // the shipped storage P-MADDPG actor agrees on 99.5% (the one before
    // it, trained without far serves, on 98.9%).
    assert!(
        agree * 1000 >= 985 * total,
        "the compiled actor agrees with the float one on {agree} of {total} decisions"
    );
}

#[test]
fn equalization_keeps_the_function() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut uniform = move || sim_host::draws::uniform_unit(&mut rng) * 2.0 - 1.0;
    let sizes = [6usize, 5, 4, 1];
    let layers: Vec<tflite::Dense> = sizes
        .windows(2)
        .enumerate()
        .map(|(i, w)| tflite::Dense {
            inputs: w[0],
            outputs: w[1],
            // Uneven ranges per unit, as trained weights have.
            weights: (0..w[0] * w[1])
                .map(|k| uniform() * (1 + k % 4 * 3) as f32)
                .collect(),
            bias: (0..w[1]).map(|_| uniform()).collect(),
            relu: i + 2 < sizes.len(),
        })
        .collect();
    let equal = tflite::equalize(&layers);
    assert_ne!(equal, layers);
    for _ in 0..50 {
        let x: Vec<f32> = (0..6).map(|_| uniform()).collect();
        let (a, b) = (
            tflite::forward(&layers, &x)[0],
            tflite::forward(&equal, &x)[0],
        );
        assert!((a - b).abs() < 1e-4 * a.abs().max(1.0), "{a} vs {b}");
    }
}
