//! `atoc eval`'s measurements of a trained policy beyond its scores, each printed and returned
//! as JSON: `--channel-use` (how much the actor uses the channel's message), `--critic-aim`
//! (where the critic's gradient points each agent), `--comm-by-role` (which agents initiate and
//! which are in groups) and `--relay-probe` (whether fresh networks
//! can learn to point blind agents at their landmarks through the channel, taught by the
//! directions themselves or by the run's critic held fixed).

use anyhow::Result;
use burn::tensor::Device;

use atoc_actor::TeamPolicy;
use atoc_actor::comm_roles::RoleComm;
use atoc_actor::critic_aim::{Aim, Towards};
use atoc_actor::relay_probe::{Cosines, Fit, ProbeBudget, Taught};
use atoc_cli::config::RunConfig;

use crate::evaluate::EvalArgs;

/// [`atoc_actor::eval::channel_use`] on the test games; `None` when nobody communicated.
pub fn channel_use(
    a: &EvalArgs,
    cfg: &RunConfig,
    policies: Vec<TeamPolicy>,
    dev: &Device,
) -> Result<Option<serde_json::Value>> {
    let u = atoc_actor::eval::channel_use(
        &cfg.scenario,
        policies,
        cfg.actor.clone(),
        a.episodes,
        a.eval_seed,
        dev.clone(),
    )?;
    let Some(u) = u else {
        println!("channel use: no agent communicated in these games");
        return Ok(None);
    };
    let shown = |g: Option<f64>| g.map_or("-".to_string(), |g| format!("{g:.4}"));
    println!(
        "channel use over {} communicating agent-steps (first team):",
        u.rows
    );
    println!("  |a - a(swapped message)|   {:>10.4}", u.swap);
    println!("  |a - a(no message)|        {:>10.4}", u.cut);
    println!("  |da/dh~| (the message)     {:>10}", shown(u.grad_h_tilde));
    println!("  |da/dh|  (own thought)     {:>10}", shown(u.grad_h));
    println!("  spread of h~ in a group    {:>10.4}", u.spread_h_tilde);
    println!("  spread of h in a group     {:>10.4}", u.spread_h);
    Ok(Some(serde_json::json!({
        "rows": u.rows,
        "swap": u.swap,
        "cut": u.cut,
        "grad_h_tilde": u.grad_h_tilde,
        "grad_h": u.grad_h,
        "spread_h_tilde": u.spread_h_tilde,
        "spread_h": u.spread_h,
    })))
}

/// [`atoc_actor::critic_aim::critic_aim`] on the test games.
pub fn critic_aim(
    a: &EvalArgs,
    cfg: &RunConfig,
    policies: Vec<TeamPolicy>,
    dev: &Device,
) -> Result<serde_json::Value> {
    let aim = atoc_actor::critic_aim::critic_aim(
        &cfg.scenario,
        policies,
        cfg.actor.clone(),
        a.episodes,
        a.eval_seed,
        dev.clone(),
    )?;
    let towards = aim.towards.describe();
    match aim.towards {
        Towards::NearestLandmark => println!(
            "critic aim (first team; towards {towards}; agent-steps farther than {} from a landmark):",
            atoc_actor::critic_aim::AT_LANDMARK
        ),
        Towards::ScriptedAction => println!(
            "critic aim (first team; towards {towards}, the ceiling's move for the same state):"
        ),
    }
    println!(
        "  {:<8} {:>8} {:>16} {:>16} {:>12} {:>10}",
        "agents", "steps", "cos(dQ/da, to)", "cos(a, to)", "|dQ/da|", "saturated"
    );
    let row = |name: &str, x: &Aim| {
        println!(
            "  {name:<8} {:>8} {:>16.4} {:>16.4} {:>12.4} {:>9.1}%",
            x.rows,
            x.grad_cos,
            x.action_cos,
            x.grad_norm,
            100.0 * x.saturated
        )
    };
    row(
        if aim.blind.rows > 0 { "sighted" } else { "all" },
        &aim.sighted,
    );
    if aim.blind.rows > 0 {
        row("blind", &aim.blind);
    }
    let json = |x: &Aim| {
        serde_json::json!({
            "rows": x.rows,
            "grad_cos": x.grad_cos,
            "action_cos": x.action_cos,
            "grad_norm": x.grad_norm,
            "saturated": x.saturated,
        })
    };
    Ok(serde_json::json!({
        "towards": towards,
        "at_landmark": atoc_actor::critic_aim::AT_LANDMARK,
        "sighted": json(&aim.sighted),
        "blind": json(&aim.blind),
    }))
}

/// [`atoc_actor::comm_roles::comm_roles`] on the test games.
pub fn comm_roles(
    a: &EvalArgs,
    cfg: &RunConfig,
    policies: Vec<TeamPolicy>,
    dev: &Device,
) -> Result<serde_json::Value> {
    let r = atoc_actor::comm_roles::comm_roles(
        &cfg.scenario,
        policies,
        cfg.actor.clone(),
        a.episodes,
        a.eval_seed,
        dev.clone(),
    )?;
    println!("who communicates (first team; threshold {}):", r.threshold);
    println!(
        "  {:<8} {:>8} {:>8} {:>10} {:>10} {:>9} {:>13} {:>10}",
        "agents",
        "steps",
        "mean p",
        "initiates",
        "at step 0",
        "grouped",
        "with sighted",
        "at step 0"
    );
    let row = |name: &str, x: &RoleComm| {
        println!(
            "  {name:<8} {:>8} {:>8.3} {:>9.1}% {:>9.1}% {:>8.1}% {:>12.1}% {:>9.1}%",
            x.agent_steps,
            x.mean_p,
            100.0 * x.initiates,
            100.0 * x.initiates_at_start,
            100.0 * x.grouped,
            100.0 * x.with_sighted,
            100.0 * x.with_sighted_at_start
        )
    };
    let blind = r.blind.agent_steps > 0;
    row(if blind { "sighted" } else { "all" }, &r.sighted);
    if blind {
        row("blind", &r.blind);
    }
    let json = |x: &RoleComm| {
        serde_json::json!({
            "agent_steps": x.agent_steps,
            "decisions": x.decisions,
            "mean_p": x.mean_p,
            "initiates": x.initiates,
            "initiates_at_start": x.initiates_at_start,
            "grouped": x.grouped,
            "with_sighted": x.with_sighted,
            "with_sighted_at_start": x.with_sighted_at_start,
        })
    };
    Ok(serde_json::json!({
        "threshold": r.threshold,
        "sighted": json(&r.sighted),
        "blind": json(&r.blind),
    }))
}

/// [`atoc_actor::relay_probe::relay_probe`] with `--probe-games` and `--probe-steps`, trained
/// on the games after the test games' block.
pub fn relay_probe(
    a: &EvalArgs,
    cfg: &RunConfig,
    policies: &dyn Fn() -> Result<Vec<TeamPolicy>>,
    dev: &Device,
) -> Result<serde_json::Value> {
    let budget = ProbeBudget {
        train_games: a.probe_games,
        steps: a.probe_steps,
        channel_input: a.probe_channel,
        ..ProbeBudget::default()
    };
    let policy_input = cfg.net.channel_input;
    let p = atoc_actor::relay_probe::relay_probe(
        &cfg.scenario,
        policies,
        cfg.actor.clone(),
        a.episodes,
        a.eval_seed,
        budget,
        dev.clone(),
    )?;
    println!(
        "relay probe (first team; trained on {} games, {} Adam steps; {:.0} % of test agent-steps \
         in a group; {:.0} % of blind ones with their nearest landmark seen by a fellow member): \
         mean cos(output, to nearest landmark), on the test games and on the probe's own \
         training games",
        budget.train_games,
        budget.steps,
        100.0 * p.grouped,
        100.0 * p.blind_covered
    );
    println!(
        "  {:<36} {:>10} {:>10} {:>12} {:>12}",
        "", "sighted", "blind", "sighted/own", "blind/own"
    );
    let row = |name: &str, test: &Cosines, own: Option<&Cosines>| {
        let own = own.map_or(String::new(), |c| {
            format!("{:>12.4} {:>12.4}", c.sighted.cos, c.blind.cos)
        });
        println!(
            "  {name:<36} {:>10.4} {:>10.4} {own}",
            test.sighted.cos, test.blind.cos
        )
    };
    let fit = |name: &str, f: &Fit| row(name, &f.held_out, Some(&f.trained_on));
    row("the trained policy's action", &p.policy, None);
    fit("supervised, through the channel", &p.supervised.channel);
    fit("supervised, channel cut", &p.supervised.cut);
    if let Some(t) = &p.critic {
        fit("critic-taught, through the channel", &t.channel);
        fit("critic-taught, channel cut", &t.cut);
    }
    if let Some(f) = &p.critic_from_policy {
        fit("critic-taught, from the trained actor", f);
    }
    let json = |c: &Cosines| {
        serde_json::json!({
            "sighted": {"rows": c.sighted.rows, "cos": c.sighted.cos},
            "blind": {"rows": c.blind.rows, "cos": c.blind.cos},
        })
    };
    let fit_json = |f: &Fit| serde_json::json!({"held_out": json(&f.held_out), "trained_on": json(&f.trained_on)});
    let taught =
        |t: &Taught| serde_json::json!({"channel": fit_json(&t.channel), "cut": fit_json(&t.cut)});
    Ok(serde_json::json!({
        "train_games": budget.train_games,
        "steps": budget.steps,
        "batch": budget.batch,
        "lr": budget.lr,
        "channel_input": budget.channel_input.unwrap_or(policy_input),
        "grouped": p.grouped,
        "blind_covered": p.blind_covered,
        "policy": json(&p.policy),
        "supervised": taught(&p.supervised),
        "critic": p.critic.as_ref().map(taught),
        "critic_from_policy": p.critic_from_policy.as_ref().map(fit_json),
    }))
}
