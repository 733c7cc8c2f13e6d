//! Side views of particle data for reports.

use serde::{Deserialize, Serialize};

/// The horizontal axis a side view looks along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViewAxis {
    /// Look along +y: the picture shows x (horizontal) against z.
    Y,
    /// Look along +x: the picture shows y (horizontal) against z.
    X,
}

/// Project spheres onto the vertical plane normal to `axis`: one
/// (horizontal, z, r) circle per sphere, ordered far to near (the viewer
/// stands at −∞ along the axis), so drawing them in order paints nearer
/// spheres over farther ones. Mismatched lengths use the shorter input.
pub fn side_view(positions: &[[f64; 3]], radii: &[f64], axis: ViewAxis) -> Vec<(f64, f64, f64)> {
    let (h, depth) = match axis {
        ViewAxis::Y => (0, 1),
        ViewAxis::X => (1, 0),
    };
    let mut order: Vec<usize> = (0..positions.len().min(radii.len())).collect();
    order.sort_by(|&a, &b| positions[b][depth].total_cmp(&positions[a][depth]));
    order
        .into_iter()
        .map(|i| (positions[i][h], positions[i][2], radii[i]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn side_view_projects_and_orders_far_to_near() {
        let pos = [[1.0, 0.0, 5.0], [2.0, 3.0, 6.0], [3.0, -1.0, 7.0]];
        let r = [0.1, 0.2, 0.3];
        let v = side_view(&pos, &r, ViewAxis::Y);
        assert_eq!(v, vec![(2.0, 6.0, 0.2), (1.0, 5.0, 0.1), (3.0, 7.0, 0.3)]);
        let v = side_view(&pos, &r, ViewAxis::X);
        assert_eq!(v, vec![(-1.0, 7.0, 0.3), (3.0, 6.0, 0.2), (0.0, 5.0, 0.1)]);
    }
}
