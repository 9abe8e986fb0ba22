//! Bad configs and bad actions are errors that name the field and the allowed range.

use atoc_world::{
    ActionError, ConfigError, NavigationConfig, PhysicsConfig, PredatorPreyConfig, PushballConfig,
    ScenarioConfig, VecWorld,
};

fn err(cfg: ScenarioConfig) -> ConfigError {
    VecWorld::new(&cfg, 1, 0).expect_err("config must be rejected")
}

#[test]
fn bad_configs_name_the_field_and_range() {
    let e = err(ScenarioConfig::navigation(0, 50));
    assert_eq!(e.field, "navigation.n_agents");
    assert!(e.allowed.contains("[1,"), "{e}");
    let e = err(ScenarioConfig::Navigation(NavigationConfig {
        agent_radius: -0.05,
        ..Default::default()
    }));
    assert_eq!(
        (e.field.as_str(), e.value.as_str()),
        ("navigation.agent_radius", "-0.05")
    );
    assert!(e.to_string().contains("finite and > 0"), "{e}");
    let e = err(ScenarioConfig::Pushball(PushballConfig {
        ball_mass: f32::NAN,
        ..Default::default()
    }));
    assert_eq!(e.field, "pushball.ball_mass");
    let e = err(ScenarioConfig::Pushball(PushballConfig {
        ball_start_max: 1.0,
        ..Default::default()
    }));
    assert_eq!(e.field, "pushball.ball_start_max");
    assert!(e.allowed.contains("ball_start_min"), "{e}");
    let e = err(ScenarioConfig::PredatorPrey(PredatorPreyConfig {
        prey_max_speed: Some(f32::INFINITY),
        ..Default::default()
    }));
    assert_eq!(e.field, "predator_prey.prey_max_speed");
    let e = err(ScenarioConfig::PredatorPrey(PredatorPreyConfig {
        physics: PhysicsConfig {
            damping: 1.0,
            ..Default::default()
        },
        ..Default::default()
    }));
    assert_eq!(e.field, "predator_prey.physics.damping");
    assert!(e.allowed.contains("[0, 1)"));
    let e = VecWorld::new(&ScenarioConfig::default(), 0, 0)
        .err()
        .unwrap();
    assert_eq!(e.field, "n_envs");
    assert!(
        ScenarioConfig::by_name("pushbal")
            .unwrap_err()
            .allowed
            .contains("pushball")
    );
}

#[test]
fn more_observed_neighbours_than_exist_is_fine() {
    let cfg = ScenarioConfig::Navigation(NavigationConfig {
        n_agents: 2,
        n_landmarks: 1,
        obs_agents: 10,
        obs_landmarks: 6,
        ..Default::default()
    });
    let v = VecWorld::new(&cfg, 1, 0).unwrap();
    assert_eq!(v.teams()[0].obs_dim, 4 + 40 + 24);
}

#[test]
fn bad_actions_are_errors_and_leave_the_worlds_unchanged() {
    let mut v = VecWorld::new(&ScenarioConfig::predator_prey(3, 2), 2, 0).unwrap();
    let before: Vec<f32> = v.obs(1, 1).to_vec();
    let good = || vec![vec![0.0; 2 * 3 * 2], vec![0.0; 2 * 2 * 2]];
    assert_eq!(
        v.step(&good()[..1]).unwrap_err(),
        ActionError::Teams {
            expected: 2,
            got: 1
        }
    );
    let mut a = good();
    a[1].pop();
    assert_eq!(
        v.step(&a).unwrap_err(),
        ActionError::Length {
            team: 1,
            expected: 8,
            got: 7
        }
    );
    let mut a = good();
    a[1][7] = f32::NAN; // env 1, prey 1, y
    match v.step(&a).unwrap_err() {
        ActionError::NotFinite {
            team: 1,
            env: 1,
            agent: 1,
            component: 1,
            value,
        } => assert!(value.is_nan()),
        other => panic!("{other:?}"),
    }
    let mut a = good();
    a[0][4] = f32::NEG_INFINITY;
    let e = v.step(&a).unwrap_err();
    assert!(e.to_string().contains("must be finite"), "{e}");
    assert_eq!(v.obs(1, 1), &before[..]);
    assert_eq!(v.env(0).t(), 0);
    v.step(&good()).unwrap();
    assert_eq!(v.env(1).t(), 1);
}

#[test]
fn config_reads_from_a_tagged_map_with_defaults_and_rejects_unknown_fields() {
    let cfg: ScenarioConfig =
        serde_json::from_str(r#"{"scenario": "navigation", "n_agents": 100, "n_landmarks": 100}"#)
            .unwrap();
    assert_eq!(cfg, ScenarioConfig::navigation(100, 100));
    let cfg: ScenarioConfig =
        serde_json::from_str(r#"{"scenario": "predator_prey", "physics": {"dt": 0.05}}"#).unwrap();
    match &cfg {
        ScenarioConfig::PredatorPrey(c) => {
            assert_eq!(c.physics.dt, 0.05);
            assert_eq!(c.n_predators, 60);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(cfg.name(), "predator_prey");
    let round: ScenarioConfig =
        serde_json::from_str(&serde_json::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(round, cfg);
    assert!(
        serde_json::from_str::<ScenarioConfig>(r#"{"scenario": "navigation", "n_agent": 5}"#)
            .is_err()
    );
    assert!(serde_json::from_str::<ScenarioConfig>(r#"{"scenario": "soccer"}"#).is_err());
}
