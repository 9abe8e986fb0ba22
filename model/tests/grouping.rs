use atoc_model::{Group, comm_matrix, communicating, form_groups, groups_threshold};

fn g(members: &[usize]) -> Group {
    Group::from_members(members.to_vec())
}

/// Everybody sees everybody else at distance |i - j|.
fn line_fields(n: usize) -> Vec<Vec<(usize, f32)>> {
    (0..n)
        .map(|i| {
            let mut f: Vec<(usize, f32)> = (0..n)
                .filter(|&j| j != i)
                .map(|j| (j, (i as f32 - j as f32).abs()))
                .collect();
            f.sort_by(|a, b| a.1.total_cmp(&b.1));
            f
        })
        .collect()
}

#[test]
fn initiator_picks_nearest_unselected_first_at_most_m() {
    let fields = vec![
        vec![(3, 0.3), (1, 0.1), (4, 0.4), (2, 0.2)],
        vec![],
        vec![],
        vec![],
        vec![],
    ];
    let probs = [0.9, 0.1, 0.1, 0.1, 0.1];
    let groups = groups_threshold(&probs, &fields, 3, 0.5);
    assert_eq!(groups, vec![g(&[0, 1, 2, 3])]);
    assert_eq!(groups[0].initiator, 0);
}

#[test]
fn classes_in_order_unselected_then_selected_then_initiators() {
    // Agents 0 and 1 initiate (0 first: higher p). 0 sees 2, 3 and 1; takes 2 and 3 (m=2) before
    // the initiator 1 even though 1 is nearest. 1 sees 0 (initiator, nearest), 3 (selected by
    // 0) and 4 (unselected, farthest): it takes 4, then 3, not 0.
    let fields = vec![
        vec![(1, 0.1), (2, 0.5), (3, 0.6)],
        vec![(0, 0.1), (3, 0.2), (4, 0.9)],
        vec![],
        vec![],
        vec![],
    ];
    let probs = [0.8, 0.7, 0.0, 0.0, 0.0];
    let groups = groups_threshold(&probs, &fields, 2, 0.5);
    // Collaborators are listed by distance within the group.
    assert_eq!(groups, vec![g(&[0, 2, 3]), g(&[1, 3, 4])]);

    // With room for three, initiator 1 finally takes the other initiator 0.
    let groups = groups_threshold(&probs, &fields, 3, 0.5);
    assert_eq!(groups[1], g(&[1, 0, 3, 4]));
}

#[test]
fn initiators_ordered_by_decreasing_probability_ties_by_index() {
    let fields = line_fields(6);
    let probs = [0.6, 0.9, 0.1, 0.6, 0.2, 0.9];
    let groups = groups_threshold(&probs, &fields, 1, 0.5);
    let order: Vec<usize> = groups.iter().map(|g| g.initiator).collect();
    assert_eq!(order, vec![1, 5, 0, 3]);
    // 1 takes its nearest unselected agent 2, 5 takes 4. Then nobody is unselected: 0 takes the
    // selected 2 (before any initiator), 3 has 2 and 4 at equal distance and takes 2 by index.
    assert_eq!(groups[0], g(&[1, 2]));
    assert_eq!(groups[1], g(&[5, 4]));
    assert_eq!(groups[2], g(&[0, 2]));
    assert_eq!(groups[3], g(&[3, 2]));
}

#[test]
fn overlapping_membership_is_allowed() {
    // 0 takes 2. 1 sees 0 (an initiator, nearest) and 2 (selected by 0): it takes 2 first, then
    // 0, and lists them by distance. Agent 2 is in both groups.
    let fields = vec![vec![(2, 0.1)], vec![(0, 0.05), (2, 0.1)], vec![]];
    let groups = groups_threshold(&[0.9, 0.8, 0.0], &fields, 3, 0.5);
    assert_eq!(groups, vec![g(&[0, 2]), g(&[1, 0, 2])]);
    // With m = 1 the selected agent beats the initiator.
    let groups = groups_threshold(&[0.9, 0.8, 0.0], &fields, 1, 0.5);
    assert_eq!(groups, vec![g(&[0, 2]), g(&[1, 2])]);
}

#[test]
fn no_field_no_group_and_explicit_initiators() {
    let fields = vec![vec![], vec![(0, 0.5)]];
    // Agent 0 has an empty field: it forms no group; agent 1 is an initiator by the caller's
    // choice (Bernoulli sampling) even with low p.
    let groups = form_groups(&[0.9, 0.1], &[true, true], &fields, 3);
    assert_eq!(groups, vec![g(&[1, 0])]);
    assert!(form_groups(&[0.9, 0.1], &[false, false], &fields, 3).is_empty());
}

#[test]
fn deterministic_and_independent_of_field_order() {
    let mut fields = line_fields(12);
    let probs: Vec<f32> = (0..12).map(|i| ((i * 7) % 5) as f32 / 4.0).collect();
    let a = groups_threshold(&probs, &fields, 3, 0.5);
    let b = groups_threshold(&probs, &fields, 3, 0.5);
    assert_eq!(a, b);
    for f in &mut fields {
        f.reverse();
    }
    assert_eq!(groups_threshold(&probs, &fields, 3, 0.5), a);
    assert!(
        a.iter()
            .all(|g| g.len() <= 4 && g.members[0] == g.initiator)
    );
}

#[test]
fn ignores_self_duplicates_out_of_range_and_nan() {
    let fields = vec![
        vec![(0, 0.0), (1, f32::NAN), (7, 0.1), (2, 0.3), (2, 0.3)],
        vec![],
        vec![],
    ];
    let groups = groups_threshold(&[1.0, 0.0, 0.0], &fields, 3, 0.5);
    assert_eq!(groups, vec![g(&[0, 2])]);
}

#[test]
fn no_group_across_teams() {
    // Two teams {0,1,2} and {3,4,5}: fields hold same-team agents only, as the world gives them.
    let team = |i: usize| i / 3;
    let fields: Vec<Vec<(usize, f32)>> = (0..6)
        .map(|i| {
            (0..6)
                .filter(|&j| j != i && team(j) == team(i))
                .map(|j| (j, 1.0))
                .collect()
        })
        .collect();
    let groups = groups_threshold(&[0.9, 0.0, 0.0, 0.9, 0.0, 0.0], &fields, 3, 0.5);
    assert_eq!(groups.len(), 2);
    for gr in &groups {
        assert!(
            gr.members.iter().all(|&m| team(m) == team(gr.initiator)),
            "{gr:?}"
        );
    }
}

#[test]
fn comm_matrix_marks_shared_groups() {
    let groups = vec![g(&[0, 1]), g(&[2, 1])];
    let c = comm_matrix(&groups, 4);
    let at = |i: usize, j: usize| c[i * 4 + j];
    assert!(at(0, 1) && at(1, 0) && at(1, 2) && at(2, 1));
    assert!(at(0, 0) && at(1, 1) && at(2, 2));
    assert!(!at(0, 2) && !at(3, 3) && !at(3, 0));
    assert_eq!(communicating(&groups, 4), vec![true, true, true, false]);
}
