//! `channel_use`: the measurements of how much a policy uses the channel's message are zero
//! where the message cannot matter and positive where it does, gradients only on autodiff.

mod common;

use atoc_model::{ActorNet, CommPlan, Group, channel_use, cpu_device, tensor2};
use common::{rand_vec, rng, small_cfg};

const ROWS: usize = 12;

fn groups() -> Vec<Group> {
    [vec![0, 1, 2], vec![3, 4], vec![5, 6, 7, 8]]
        .into_iter()
        .map(Group::from_members)
        .collect()
}

#[test]
fn measures_only_communicating_rows_and_gradients_only_on_autodiff() {
    let cfg = small_cfg();
    let obs = rand_vec(&mut rng(3), ROWS * cfg.obs_dim);
    let plan = CommPlan::groups(&groups(), ROWS);
    let plain = cpu_device();
    let actor = ActorNet::new(&cfg, 11, &plain);
    let o = || tensor2(&obs, ROWS, cfg.obs_dim, &plain);
    assert_eq!(channel_use(&actor, o(), &CommPlan::none(), 1), None);
    let u = channel_use(&actor, o(), &plan, 1).expect("9 rows communicate");
    assert_eq!(u.rows, 9);
    assert!(u.swap > 0.0 && u.cut > 0.0, "{u:?}");
    assert!(u.spread_h > 0.0 && u.spread_h_tilde > 0.0, "{u:?}");
    assert_eq!(
        (u.grad_h, u.grad_h_tilde),
        (None, None),
        "no gradients off autodiff"
    );

    let ad = cpu_device().autodiff();
    let actor = ActorNet::new(&cfg, 11, &ad);
    let g = channel_use(&actor, tensor2(&obs, ROWS, cfg.obs_dim, &ad), &plan, 1).unwrap();
    assert!(
        (g.swap - u.swap).abs() < 1e-5,
        "the same networks, the same swap"
    );
    let (gh, gt) = (g.grad_h.unwrap(), g.grad_h_tilde.unwrap());
    assert!(gh > 0.0 && gt > 0.0, "{g:?}");
}

/// Members with the same observation have the same thought (spread 0), while the bi-LSTM still
/// gives each position its own message; one group alone has no other group to swap with, so the
/// swap is the cut.
#[test]
fn identical_members_have_no_thought_spread_and_one_group_swaps_as_it_cuts() {
    let cfg = small_cfg();
    let row = rand_vec(&mut rng(4), cfg.obs_dim);
    let obs: Vec<f32> = (0..4).flat_map(|_| row.clone()).collect();
    let dev = cpu_device();
    let actor = ActorNet::new(&cfg, 2, &dev);
    let plan = CommPlan::groups(&[Group::from_members(vec![0, 1, 2, 3])], 4);
    let u = channel_use(&actor, tensor2(&obs, 4, cfg.obs_dim, &dev), &plan, 1).unwrap();
    assert!(u.spread_h < 1e-12, "{u:?}");
    assert!(u.spread_h_tilde > 0.0, "{u:?}");
    assert_eq!(u.swap, u.cut);
}
