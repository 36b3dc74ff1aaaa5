//! Optimal partial assignment with rejection, on top of `pathfinding`'s Hungarian algorithm.

use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;

/// Fixed-point scale for the integer Hungarian solver (costs are in `[0, ~10]`).
const SCALE: f64 = 1e6;

/// Rows x columns costs; `None` = infeasible. Returns the `(row, column)` pairs of the
/// assignment that minimizes total cost where every row may instead stay unassigned at cost
/// `reject`; only pairs with cost below `reject` are returned, sorted by row.
pub(crate) fn assign(
    costs: &[Vec<Option<f64>>],
    columns: usize,
    reject: f64,
) -> Vec<(usize, usize)> {
    let rows = costs.len();
    if rows == 0 || columns == 0 {
        return Vec::new();
    }
    // Every row gets its own "unassigned" column, so rows <= columns always holds.
    let width = columns + rows;
    let reject_fixed = (reject * SCALE).round() as i64;
    let infeasible = reject_fixed.saturating_mul(4).saturating_add(1);
    let mut values = Vec::with_capacity(rows * width);
    for (r, row) in costs.iter().enumerate() {
        for c in 0..columns {
            let cost = row
                .get(c)
                .copied()
                .flatten()
                .filter(|x| x.is_finite() && *x < reject);
            values.push(cost.map_or(infeasible, |x| (x.max(0.0) * SCALE).round() as i64));
        }
        for dummy in 0..rows {
            values.push(if dummy == r { reject_fixed } else { infeasible });
        }
    }
    let Ok(matrix) = Matrix::from_vec(rows, width, values) else {
        return Vec::new();
    };
    let (_, assignment) = kuhn_munkres_min(&matrix);
    assignment
        .into_iter()
        .enumerate()
        .filter(|&(r, c)| c < columns && costs[r][c].is_some_and(|x| x.is_finite() && x < reject))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::assign;

    #[test]
    fn optimal_not_greedy() {
        // Greedy would take (0,0)=0.1 and force (1,1)=0.9; optimal is (0,1)+(1,0) = 0.4.
        let costs = vec![vec![Some(0.1), Some(0.2)], vec![Some(0.2), Some(0.9)]];
        assert_eq!(assign(&costs, 2, 1.0), vec![(0, 1), (1, 0)]);
    }

    #[test]
    fn rejects_and_handles_rectangles() {
        let costs = vec![
            vec![Some(0.5), None, Some(0.1)],
            vec![None, None, Some(0.2)],
        ];
        assert_eq!(assign(&costs, 3, 0.4), vec![(0, 2)]);
        assert_eq!(assign(&costs, 3, 1.0), vec![(0, 0), (1, 2)]);
        let tall = vec![vec![Some(0.3)], vec![Some(0.1)], vec![Some(0.2)]];
        assert_eq!(assign(&tall, 1, 1.0), vec![(1, 0)]);
        assert!(assign(&[], 3, 1.0).is_empty());
        assert!(assign(&[vec![Some(f64::NAN)]], 1, 1.0).is_empty());
    }
}
