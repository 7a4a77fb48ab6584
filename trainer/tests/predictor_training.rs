//! The predictor trains on rollouts (its loss goes down), its int8 form
//! loses at most 0.01 of AUC, and the weights it exports into the runtime's
//! layout compute what burn computed.

use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor, TensorData};
use runtime::features::FEATURES;
use runtime::weights::GRU_HIDDEN;
use sim_host::builtin::resolve;
use trainer::predictor::{GruModel, HELD_OUT_SEEDS, TRAINING_SEEDS, evaluate, rollout, train};

#[test]
fn the_predictor_loss_goes_down() {
    let scenario = resolve("airport").unwrap();
    let training: Vec<_> = (0..3)
        .map(|e| rollout(&scenario, 4, 8, TRAINING_SEEDS + e))
        .collect();
    let (model, curve) = train(&training, 4, 0.02, 1, &|_, _| {});
    assert!(
        curve.last() < curve.first(),
        "loss did not go down: {curve:?}"
    );
    let held = vec![rollout(&scenario, 4, 8, HELD_OUT_SEEDS)];
    let float = model.to_float();
    let weights = float.quantize(
        runtime::weights::Provenance {
            kind: runtime::weights::WeightKind::Untrained,
            seed: 1,
            episodes: 3,
            wall_seconds: 0,
            commit: heapless::String::new(),
            note: heapless::String::new(),
        },
        0.1,
        200.0,
    );
    let [f, q, p] = evaluate(&float, &weights, &held);
    assert!(!f.is_empty() && f.len() == q.len() && q.len() == p.len());
    // Quantization costs the predictor at most 0.01 of AUC on held-out
    // episodes.
    let (float_auc, int8_auc) = (f.score(0.1).auc, q.score(0.1).auc);
    assert!(
        float_auc - int8_auc <= 0.01,
        "AUC float {float_auc:.4}, int8 {int8_auc:.4}"
    );
}

#[test]
fn exported_weights_compute_what_burn_computed() {
    let device = Device::flex();
    let model = GruModel::new(&device, 9);
    let (n, t) = (3, 12);
    let x: Vec<f32> = (0..n * t * FEATURES)
        .map(|i| ((i * 37) % 17) as f32 / 17.0)
        .collect();
    let input = Tensor::<3>::from_data(TensorData::new(x.clone(), [n, t, FEATURES]), &device);
    let burn_p: Vec<f32> = sigmoid(model.forward(input))
        .try_into_vec_as::<f32>()
        .unwrap();
    let float = model.to_float();
    let mut worst = 0.0f32;
    for i in 0..n {
        let mut h = [0.0f32; GRU_HIDDEN];
        for s in 0..t {
            let at = (i * t + s) * FEATURES;
            let row: [f32; FEATURES] = x[at..at + FEATURES].try_into().unwrap();
            worst = worst.max((float.step(&row, &mut h) - burn_p[i * t + s]).abs());
        }
    }
    assert!(worst < 1e-5, "export differs from burn by {worst}");
}
