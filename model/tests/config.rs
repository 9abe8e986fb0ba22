use atoc_model::{ActorNet, Method, ModelConfig, cpu_device};

#[test]
fn defaults_are_the_papers_and_valid() {
    let c = ModelConfig::new(32, 2);
    assert_eq!(
        (c.thought_dim, c.encoder_hidden, c.lstm_hidden),
        (128, 256, 64)
    );
    assert_eq!(
        (c.policy_hidden, c.critic_hidden, c.attention_hidden),
        ([256, 128], [512, 256], 64)
    );
    c.validate().unwrap();
    let actor = ActorNet::new(&c, 1, &cpu_device());
    assert_eq!(actor.channel.hidden(), 64);
}

#[test]
fn invalid_sizes_name_the_field_and_range() {
    let mut c = ModelConfig::new(0, 2);
    let e = c.validate().unwrap_err();
    assert_eq!(e.field, "obs_dim");
    assert!(e.to_string().contains("1..=65536"), "{e}");
    c.obs_dim = 32;
    c.lstm_hidden = 32;
    let e = c.validate().unwrap_err();
    assert_eq!(e.field, "lstm_hidden");
    assert!(e.to_string().contains("thought_dim / 2 = 64"), "{e}");
    c.lstm_hidden = 64;
    c.critic_hidden[1] = 0;
    assert_eq!(c.validate().unwrap_err().field, "critic_hidden[1]");
}

#[test]
fn methods_parse_and_print() {
    for m in Method::ALL {
        assert_eq!(m.to_string().parse::<Method>().unwrap(), m);
    }
    assert_eq!("bicnet".parse::<Method>().unwrap(), Method::BiCNet);
    let e = "ATOC".parse::<Method>().unwrap_err();
    assert!(e.to_string().contains("atoc, ddpg, commnet, bicnet"));
}
