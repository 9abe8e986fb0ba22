//! Weights leave and re-enter the model bit-exactly; mismatches are errors that name the tensor.

mod common;

use atoc_model::{
    ActorNet, CommPlan, Group, TeamNets, WeightsError, cpu_device, export_named,
    from_safetensors_bytes, import_named, load_safetensors, save_safetensors, strip_prefix,
    tensor2, to_safetensors_bytes, to_vec,
};
use burn::module::Module;
use common::{rand_vec, rng, small_cfg};

fn bits(t: &[atoc_model::NamedTensor]) -> Vec<(String, Vec<usize>, Vec<u32>)> {
    t.iter()
        .map(|t| {
            (
                t.name.clone(),
                t.shape.clone(),
                t.data.iter().map(|v| v.to_bits()).collect(),
            )
        })
        .collect()
}

#[test]
fn names_are_module_paths_in_a_fixed_order() {
    let nets = TeamNets::new(&small_cfg(), 1, &cpu_device());
    let names: Vec<String> = export_named(&nets).into_iter().map(|t| t.name).collect();
    assert_eq!(names[0], "actor.encoder.l1.weight");
    assert_eq!(names[1], "actor.encoder.l1.bias");
    for n in [
        "actor.channel.w_ih",
        "actor.policy.l3.bias",
        "critic.l1.weight",
        "attention.l2.bias",
    ] {
        assert!(names.iter().any(|x| x == n), "{n} missing from {names:?}");
    }
    let again: Vec<String> = export_named(&nets).into_iter().map(|t| t.name).collect();
    assert_eq!(names, again);
    let shape = |n: &str| {
        export_named(&nets)
            .into_iter()
            .find(|t| t.name == n)
            .unwrap()
            .shape
    };
    assert_eq!(shape("actor.encoder.l1.weight"), vec![5, 12]);
    assert_eq!(shape("actor.channel.w_ih"), vec![2, 8, 16]);
}

#[test]
fn round_trip_is_bit_exact_and_acts_the_same() {
    let cfg = small_cfg();
    let dev = cpu_device();
    let src = TeamNets::new(&cfg, 1, &dev);
    let exported = export_named(&src);
    let dst = import_named(TeamNets::new(&cfg, 2, &dev), &exported).unwrap();
    assert_eq!(bits(&export_named(&dst)), bits(&exported));
    let mut r = rng(2);
    let obs = tensor2(&rand_vec(&mut r, 6 * cfg.obs_dim), 6, cfg.obs_dim, &dev);
    let plan = CommPlan::groups(&[Group::from_members(vec![0, 3, 4])], 6);
    assert_eq!(
        to_vec(src.actor.act(obs.clone(), &plan)),
        to_vec(dst.actor.act(obs, &plan))
    );
}

#[test]
fn import_into_an_autodiff_module_keeps_it_trainable() {
    let cfg = small_cfg();
    let ad = cpu_device().autodiff();
    let exported = export_named(&ActorNet::new(&cfg, 1, &cpu_device()));
    let actor = import_named(ActorNet::new(&cfg, 2, &ad), &exported).unwrap();
    let o = tensor2(&vec![0.5; 3 * cfg.obs_dim], 3, cfg.obs_dim, &ad);
    let grads = actor.act(o, &CommPlan::none()).sum().backward();
    assert!(actor.encoder.l1.weight.val().grad(&grads).is_some());
    assert_eq!(bits(&export_named(&actor.valid())), bits(&exported));
}

#[test]
fn missing_wrong_shape_and_unknown_tensors_are_named() {
    let cfg = small_cfg();
    let dev = cpu_device();
    let good = export_named(&TeamNets::new(&cfg, 1, &dev));
    let fresh = || TeamNets::new(&cfg, 2, &dev);

    let missing: Vec<_> = good
        .iter()
        .filter(|t| t.name != "critic.l2.bias")
        .cloned()
        .collect();
    let e = import_named(fresh(), &missing).unwrap_err();
    assert!(
        matches!(&e, WeightsError::Missing { name } if name == "critic.l2.bias"),
        "{e}"
    );

    let mut wrong = good.clone();
    let t = wrong
        .iter_mut()
        .find(|t| t.name == "actor.policy.l1.weight")
        .unwrap();
    t.shape = vec![8, 20];
    t.data = vec![0.0; 160];
    let msg = import_named(fresh(), &wrong).unwrap_err().to_string();
    assert!(
        msg.contains("actor.policy.l1.weight")
            && msg.contains("[8, 20]")
            && msg.contains("[16, 10]"),
        "{msg}"
    );

    let mut extra = good.clone();
    extra.push(atoc_model::NamedTensor {
        name: "actor.extra".into(),
        shape: vec![1],
        data: vec![1.0],
    });
    let e = import_named(fresh(), &extra).unwrap_err();
    assert!(e.to_string().contains("actor.extra"), "{e}");

    let mut short = good.clone();
    short[0].data.pop();
    let e = import_named(fresh(), &short).unwrap_err();
    assert!(matches!(e, WeightsError::Length { .. }), "{e}");
}

#[test]
fn safetensors_file_round_trip_and_prefix_split() {
    let cfg = small_cfg();
    let dev = cpu_device();
    let exported = export_named(&TeamNets::new(&cfg, 1, &dev));
    let dir = std::env::temp_dir().join(format!("atoc-model-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("nets.safetensors");
    save_safetensors(&path, &exported).unwrap();
    let mut loaded = load_safetensors(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    let mut want = exported.clone();
    want.sort_by(|a, b| a.name.cmp(&b.name));
    loaded.sort_by(|a, b| a.name.cmp(&b.name));
    assert_eq!(bits(&loaded), bits(&want));
    // The header is JSON that names every tensor with dtype F32 (what Python's reader parses).
    let bytes = to_safetensors_bytes(&exported).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&bytes[8..8 + n]).unwrap();
    assert!(header.contains("\"actor.encoder.l1.weight\"") && header.contains("\"F32\""));

    let actor = import_named(
        ActorNet::new(&cfg, 2, &dev),
        &strip_prefix(&loaded, "actor"),
    )
    .unwrap();
    assert_eq!(
        export_named(&actor).len(),
        strip_prefix(&exported, "actor").len()
    );
}

#[test]
fn corrupt_files_are_clear_errors() {
    let e = from_safetensors_bytes(b"not a safetensors file", "ckpt/bad.safetensors").unwrap_err();
    assert!(e.to_string().contains("ckpt/bad.safetensors"), "{e}");
    let e = load_safetensors("/nonexistent/atoc.safetensors").unwrap_err();
    assert!(
        e.to_string().contains("/nonexistent/atoc.safetensors"),
        "{e}"
    );
}
