//! Splits the 50-agent rollout forward into its parts (a quick profile, not a benchmark).
use atoc_model::{ActorNet, Attention, CommPlan, Group, ModelConfig, cpu_device, tensor2, to_vec};
use std::time::Instant;

fn time(label: &str, mut f: impl FnMut()) {
    for _ in 0..50 {
        f();
    }
    let mut v: Vec<f64> = (0..300)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!("{label:<28} median {:.3} ms", v[v.len() / 2]);
}

fn main() {
    let cfg = ModelConfig::new(32, 2);
    let dev = cpu_device();
    let actor = ActorNet::new(&cfg, 1, &dev);
    let att = Attention::new(&cfg, 3, &dev);
    let obs: Vec<f32> = (0..50 * 32)
        .map(|i| ((i * 37) % 100) as f32 / 50.0 - 1.0)
        .collect();
    let groups: Vec<Group> = (0..12)
        .map(|g| Group::from_members((4 * g..4 * g + 4).collect()))
        .collect();
    let plan = CommPlan::groups(&groups, 50);
    let h = actor.thoughts(tensor2(&obs, 50, 32, &dev));
    time("tensor2+thoughts+to_vec", || {
        drop(to_vec(actor.thoughts(tensor2(&obs, 50, 32, &dev))))
    });
    time("attention probs", || drop(to_vec(att.probs(h.clone()))));
    time("integrate", || {
        drop(to_vec(actor.integrate(h.clone(), &plan)))
    });
    time("policy(h,h)", || {
        drop(to_vec(actor.policy(h.clone(), h.clone())))
    });
    matmul_shapes();
    time("tiny add", || drop(to_vec(h.clone() + h.clone())));
    time("matmul 50x128x512", || {
        drop(to_vec(
            actor.channel.run_wave(
                h.clone()
                    .narrow(0, 0, 48)
                    .repeat_dim(0, 2)
                    .reshape([96, 128]),
                1,
                48,
            ),
        ))
    });
}

fn matmul_shapes() {
    use burn::tensor::{Distribution, Tensor};
    let dev = cpu_device();
    let a3: Tensor<3> = Tensor::random([2, 48, 128], Distribution::Default, &dev);
    let w3: Tensor<3> = Tensor::random([2, 128, 256], Distribution::Default, &dev);
    let a2: Tensor<2> = Tensor::random([48, 128], Distribution::Default, &dev);
    let w2: Tensor<2> = Tensor::random([128, 256], Distribution::Default, &dev);
    let w2b: Tensor<2> = Tensor::random([128, 512], Distribution::Default, &dev);
    let h2: Tensor<2> = Tensor::random([12, 128], Distribution::Default, &dev);
    time("batched [2,48,128]x[2,128,256]", || {
        drop(to_vec(a3.clone().matmul(w3.clone())))
    });
    time("2d [48,128]x[128,256] x2", || {
        drop(to_vec(a2.clone().matmul(w2.clone())));
        drop(to_vec(a2.clone().matmul(w2.clone())));
    });
    time("2d [12,128]x[128,512]", || {
        drop(to_vec(h2.clone().matmul(w2b.clone())))
    });
}
