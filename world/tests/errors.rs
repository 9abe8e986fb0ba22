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

#[test]
fn a_view_radius_must_be_finite_and_positive() {
    let nav = |r| {
        ScenarioConfig::Navigation(NavigationConfig {
            view_radius: Some(r),
            ..Default::default()
        })
    };
    let pp = |r| {
        ScenarioConfig::PredatorPrey(PredatorPreyConfig {
            view_radius: Some(r),
            ..Default::default()
        })
    };
    for (r, shown) in [
        (0.0, "0"),
        (-0.5, "-0.5"),
        (f32::NAN, "NaN"),
        (f32::INFINITY, "inf"),
    ] {
        for (cfg, field) in [
            (nav(r), "navigation.view_radius"),
            (pp(r), "predator_prey.view_radius"),
        ] {
            let e = err(cfg);
            assert_eq!((e.field.as_str(), e.value.as_str()), (field, shown));
            assert!(e.allowed.contains("finite and > 0"), "{e}");
            assert!(e.allowed.contains("\"unlimited\""), "{e}");
        }
    }
    for cfg in [nav(1e-3), pp(1e-3), nav(1e6)] {
        VecWorld::new(&cfg, 1, 0).unwrap();
    }
}

#[test]
fn view_radius_reads_a_number_or_unlimited_and_defaults_to_unlimited() {
    let radius = |json: &str| -> Result<Option<f32>, String> {
        match serde_json::from_str::<ScenarioConfig>(json).map_err(|e| e.to_string())? {
            ScenarioConfig::Navigation(c) => Ok(c.view_radius),
            ScenarioConfig::PredatorPrey(c) => Ok(c.view_radius),
            other => panic!("{other:?}"),
        }
    };
    assert_eq!(radius(r#"{"scenario": "navigation"}"#), Ok(None));
    assert_eq!(
        radius(r#"{"scenario": "navigation", "view_radius": "unlimited"}"#),
        Ok(None)
    );
    assert_eq!(
        radius(r#"{"scenario": "navigation", "view_radius": null}"#),
        Ok(None)
    );
    assert_eq!(
        radius(r#"{"scenario": "navigation", "view_radius": 0.25}"#),
        Ok(Some(0.25))
    );
    assert_eq!(
        radius(r#"{"scenario": "predator_prey", "view_radius": 2}"#),
        Ok(Some(2.0))
    );
    let e = radius(r#"{"scenario": "navigation", "view_radius": "far"}"#).unwrap_err();
    assert!(e.contains("unlimited"), "{e}");
    assert!(radius(r#"{"scenario": "navigation", "view_radius": "0.5"}"#).is_err());
    // Written out, an unlimited view is named, and both forms read back as they were.
    let default = serde_json::to_value(ScenarioConfig::default()).unwrap();
    assert_eq!(default["view_radius"], "unlimited");
    for cfg in [
        ScenarioConfig::default(),
        ScenarioConfig::Navigation(NavigationConfig {
            view_radius: Some(0.4),
            ..Default::default()
        }),
        ScenarioConfig::PredatorPrey(PredatorPreyConfig {
            view_radius: Some(0.75),
            ..Default::default()
        }),
    ] {
        let json = serde_json::to_string(&cfg).unwrap();
        assert_eq!(serde_json::from_str::<ScenarioConfig>(&json).unwrap(), cfg);
        let toml = toml::to_string(&cfg).unwrap();
        assert_eq!(
            toml::from_str::<ScenarioConfig>(&toml).unwrap(),
            cfg,
            "{toml}"
        );
    }
}

#[test]
fn toml_configs_list_the_view_radius_and_old_ones_still_parse() {
    let toml_text = toml::to_string(&ScenarioConfig::predator_prey(60, 20)).unwrap();
    assert!(
        toml_text
            .lines()
            .any(|l| l == r#"view_radius = "unlimited""#),
        "{toml_text}"
    );
    let with = |extra: &str| {
        // A committed run config's scenario table from before view_radius existed.
        let text = format!(
            "scenario = \"navigation\"\nn_agents = 10\nn_landmarks = 10\narena = 1.0\n\
             agent_radius = 0.05\nlandmark_radius = 0.05\nagent_mass = 1.0\naccel = 5.0\n\
             obs_agents = 3\nobs_landmarks = 4\ncollision_penalty = 1.0\noccupy_radius = 0.1\n\
             episode_len = 50\n{extra}\n[physics]\ndt = 0.1\ndamping = 0.25\n\
             contact_force = 100.0\ncontact_margin = 0.001\n"
        );
        toml::from_str::<ScenarioConfig>(&text)
    };
    assert_eq!(with("").unwrap(), ScenarioConfig::navigation(10, 10));
    let ScenarioConfig::Navigation(c) = with("view_radius = 0.5").unwrap() else {
        unreachable!()
    };
    assert_eq!(c.view_radius, Some(0.5));
    let ScenarioConfig::Navigation(c) = with("view_radius = 1").unwrap() else {
        unreachable!()
    };
    assert_eq!(c.view_radius, Some(1.0));
    assert!(with("view_radius = \"none\"").is_err());
    // TOML's own inf reads, and validation refuses it by name.
    let inf = with("view_radius = inf").unwrap();
    assert_eq!(err(inf).field, "navigation.view_radius");
}

#[test]
fn a_flag_sets_the_view_radius_where_the_scenario_has_one() {
    use atoc_world::view::parse_radius;
    assert_eq!(parse_radius("unlimited"), Ok(None));
    assert_eq!(parse_radius("0.5"), Ok(Some(0.5)));
    for bad in ["0", "-1", "inf", "NaN", "far", ""] {
        let e = parse_radius(bad).unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("view_radius", bad));
        assert!(e.allowed.contains("finite and > 0"), "{e}");
    }
    let nav = ScenarioConfig::default()
        .with_view_radius(Some(0.3))
        .unwrap();
    assert_eq!(nav.view_radius(), Some(Some(0.3)));
    assert_eq!(
        nav.with_view_radius(None).unwrap(),
        ScenarioConfig::default()
    );
    let pp = ScenarioConfig::predator_prey(6, 2)
        .with_view_radius(Some(1.0))
        .unwrap();
    assert_eq!(pp.view_radius(), Some(Some(1.0)));
    let e = ScenarioConfig::predator_prey(6, 2)
        .with_view_radius(Some(-1.0))
        .unwrap_err();
    assert_eq!(e.field, "predator_prey.view_radius");
    let push = ScenarioConfig::pushball(5);
    assert_eq!(push.view_radius(), None);
    let e = push.with_view_radius(Some(0.5)).unwrap_err();
    assert!(e.allowed.contains("obs_radius"), "{e}");
}
