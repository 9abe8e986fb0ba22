//! One rule for logging repeated refusals: what an untrusted peer can repeat at will is counted
//! in full, but only the 1st, 2nd, 4th, 8th… occurrence reaches the log, so a flood of bad
//! messages costs a few log lines and still shows how often it happens.

/// Whether the `count`-th occurrence (counted from 1) of a refusal should be logged.
pub fn worth_logging(count: u64) -> bool {
    count.is_power_of_two()
}

#[cfg(test)]
mod tests {
    use super::worth_logging;

    #[test]
    fn logs_powers_of_two_only() {
        let logged: Vec<u64> = (0..=20).filter(|&c| worth_logging(c)).collect();
        assert_eq!(logged, [1, 2, 4, 8, 16]);
    }
}
