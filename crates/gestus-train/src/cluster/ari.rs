//! The adjusted Rand index (Hubert & Arabie, 1985): agreement of two
//! labellings of the same items, 1 for identical partitions (up to renaming),
//! about 0 for chance agreement. Used to score clustering against planted or
//! annotated gesture labels.

use std::collections::HashMap;

fn pairs(n: u64) -> f64 {
    (n * n.saturating_sub(1)) as f64 / 2.0
}

/// ARI of two labellings of the same items. Returns `None` when the slices
/// differ in length. Two trivial partitions (both a single class, or both all
/// singletons) agree perfectly and give 1.
pub fn adjusted_rand_index(a: &[usize], b: &[usize]) -> Option<f64> {
    if a.len() != b.len() {
        return None;
    }
    let mut joint: HashMap<(usize, usize), u64> = HashMap::new();
    let mut rows: HashMap<usize, u64> = HashMap::new();
    let mut columns: HashMap<usize, u64> = HashMap::new();
    for (&x, &y) in a.iter().zip(b) {
        *joint.entry((x, y)).or_default() += 1;
        *rows.entry(x).or_default() += 1;
        *columns.entry(y).or_default() += 1;
    }
    let index: f64 = joint.values().map(|&n| pairs(n)).sum();
    let row_pairs: f64 = rows.values().map(|&n| pairs(n)).sum();
    let column_pairs: f64 = columns.values().map(|&n| pairs(n)).sum();
    let total = pairs(a.len() as u64);
    if total == 0.0 {
        return Some(1.0);
    }
    let expected = row_pairs * column_pairs / total;
    let maximum = 0.5 * (row_pairs + column_pairs);
    if maximum == expected {
        return Some(1.0);
    }
    Some((index - expected) / (maximum - expected))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_worked_example() {
        // Contingency of a = [0,0,0,1,1,1] vs b = [0,0,1,1,2,2]:
        //   a0: b0 2, b1 1;  a1: b1 1, b2 2.
        // Σ C(n_ij, 2) = 1 + 1 = 2; rows Σ C(3,2)·2 = 6; columns Σ C(2,2)·3 = 3;
        // C(6,2) = 15; expected = 6·3/15 = 1.2; max = (6+3)/2 = 4.5;
        // ARI = (2 - 1.2) / (4.5 - 1.2) = 0.8 / 3.3 = 8/33.
        let ari = adjusted_rand_index(&[0, 0, 0, 1, 1, 1], &[0, 0, 1, 1, 2, 2]);
        let ari = ari.unwrap_or(f64::NAN);
        assert!((ari - 8.0 / 33.0).abs() < 1e-12, "{ari}");
    }

    #[test]
    fn renamed_labels_agree_perfectly() {
        let ari = adjusted_rand_index(&[0, 0, 1, 1, 2], &[5, 5, 3, 3, 9]);
        assert_eq!(ari, Some(1.0));
    }

    #[test]
    fn a_complementary_split_is_worse_than_chance() {
        // a = [0,0,1,1], b = [0,1,0,1]: no pair agrees; index 0, expected
        // 2·2/6 = 2/3, max 2 → ARI = -(2/3)/(4/3) = -0.5.
        let ari = adjusted_rand_index(&[0, 0, 1, 1], &[0, 1, 0, 1]).unwrap_or(f64::NAN);
        assert!((ari + 0.5).abs() < 1e-12, "{ari}");
    }

    #[test]
    fn mismatched_lengths_are_refused() {
        assert_eq!(adjusted_rand_index(&[0, 1], &[0]), None);
    }
}
