//! A seed given to a constructor determines the weights, whatever else the process runs at the
//! same time (burn's device-wide RNG is shared by all threads; the constructors never touch it).

mod common;

use atoc_model::{NamedTensor, TeamNets, cpu_device, export_named, team_seed};
use burn::tensor::{Distribution, Tensor};
use common::small_cfg;

fn weights(seed: u64) -> Vec<NamedTensor> {
    export_named(&TeamNets::new(&small_cfg(), seed, &cpu_device()))
}

fn bits(t: &[NamedTensor]) -> Vec<u32> {
    t.iter()
        .flat_map(|t| t.data.iter().map(|v| v.to_bits()))
        .collect()
}

#[test]
fn concurrent_builds_equal_their_single_threaded_twins() {
    let (twin_a, twin_b) = (bits(&weights(5)), bits(&weights(6)));
    assert_ne!(
        twin_a, twin_b,
        "different seeds must give different networks"
    );
    let build_many = |seed: u64| move || (0..20).map(|_| bits(&weights(seed))).collect::<Vec<_>>();
    let (a, b, _noise) = std::thread::scope(|s| {
        let a = s.spawn(build_many(5));
        let b = s.spawn(build_many(6));
        // A third thread draws from the device RNG all the while, as other code in the process may.
        let noise = s.spawn(|| {
            let dev = cpu_device();
            for i in 0..200 {
                dev.seed(i);
                let _: Tensor<2> = Tensor::random([64, 64], Distribution::Default, &dev);
            }
        });
        (a.join().unwrap(), b.join().unwrap(), noise.join().unwrap())
    });
    assert!(
        a.iter().all(|w| *w == twin_a),
        "seed 5 built differently under concurrency"
    );
    assert!(
        b.iter().all(|w| *w == twin_b),
        "seed 6 built differently under concurrency"
    );
}

#[test]
fn parameters_follow_the_default_uniform_bounds() {
    let cfg = small_cfg();
    // Linear layers: weight [in, out] then its bias, both ±1/√in; channel tensors: ±1/√H.
    let mut fan_in = 1;
    for t in weights(1) {
        let bound = if t.name.contains("channel") {
            1.0 / (cfg.lstm_hidden as f32).sqrt()
        } else {
            if t.name.ends_with("weight") {
                fan_in = t.shape[0];
            }
            1.0 / (fan_in as f32).sqrt()
        };
        assert!(
            t.data.iter().all(|v| v.abs() <= bound),
            "{} exceeds ±{bound}",
            t.name
        );
        let spread = t.data.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(
            t.data.len() < 4 || spread > 0.3 * bound,
            "{} looks degenerate: max |v| {spread}",
            t.name
        );
    }
}

#[test]
fn teams_of_one_run_get_distinct_seeds() {
    assert_ne!(team_seed(3, 0), team_seed(3, 1));
    assert_eq!(team_seed(3, 0), 3, "team 0 keeps the run seed");
}
