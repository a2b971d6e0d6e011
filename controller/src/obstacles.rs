//! Obstacles as the NMPC sees them: circles (eq. 18). Convex polygons from a map are covered by
//! circles, and the nearest circles within reach are chosen for the QP's rows.

/// Largest obstacle radius the NMPC accepts (m).
pub const MAX_RADIUS: f64 = 100.0;

/// A circular obstacle in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Obstacle {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
}

/// A circle containing the polygon `points`: centred on the bounding box or on the vertex mean,
/// whichever is smaller (exact for rectangles and regular polygons).
pub fn circumscribed(points: &[[f64; 2]]) -> Obstacle {
    let radius_about = |c: [f64; 2]| points.iter().map(|q| (q[0] - c[0]).hypot(q[1] - c[1])).fold(0.0, f64::max);
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let mut mean = [0.0; 2];
    for q in points {
        for k in 0..2 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
            mean[k] += q[k] / points.len() as f64;
        }
    }
    let boxed = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let (rb, rm) = (radius_about(boxed), radius_about(mean));
    let (c, r) = if rb <= rm { (boxed, rb) } else { (mean, rm) };
    Obstacle { x: c[0], y: c[1], radius: r }
}

/// The part of a convex polygon with `lo <= p[axis] <= hi` (Sutherland-Hodgman on two lines).
fn slab(points: &[[f64; 2]], axis: usize, lo: f64, hi: f64) -> Vec<[f64; 2]> {
    let clip = |pts: Vec<[f64; 2]>, inside: &dyn Fn([f64; 2]) -> f64| {
        let mut out = Vec::with_capacity(pts.len() + 2);
        for i in 0..pts.len() {
            let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
            let (da, db) = (inside(a), inside(b));
            if da >= 0.0 {
                out.push(a);
            }
            if (da >= 0.0) != (db >= 0.0) {
                let t = da / (da - db);
                out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            }
        }
        out
    };
    let lower = clip(points.to_vec(), &|p| p[axis] - lo);
    clip(lower, &|p| hi - p[axis])
}

/// Circles covering a convex polygon: the circumscribed circles of slices across its longer
/// bounding-box side, each slice about as long as the shorter side (one circle for a compact
/// polygon, a chain for a wall).
pub fn cover(points: &[[f64; 2]]) -> Vec<Obstacle> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for q in points {
        for k in 0..2 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    let size = [hi[0] - lo[0], hi[1] - lo[1]];
    let axis = if size[0] >= size[1] { 0 } else { 1 };
    let (long, short) = (size[axis], size[1 - axis]);
    let n = if short > 0.0 { (long / short).ceil().clamp(1.0, 64.0) as usize } else { 1 };
    if n == 1 {
        return vec![circumscribed(points)];
    }
    let w = long / n as f64;
    (0..n)
        .filter_map(|i| {
            let piece = slab(points, axis, lo[axis] + i as f64 * w, lo[axis] + (i + 1) as f64 * w);
            (piece.len() >= 3).then(|| circumscribed(&piece))
        })
        .collect()
}

/// The NMPC's obstacle set from a map: its circles and the circles covering its polygons
/// ([`cover`]) whose edge is within `reach` of `robot`, nearest edge first, at most `max`.
pub fn nearest<'a>(
    circles: impl IntoIterator<Item = Obstacle>,
    polygons: impl IntoIterator<Item = &'a [[f64; 2]]>,
    robot: [f64; 2],
    reach: f64,
    max: usize,
) -> Vec<Obstacle> {
    let mut all: Vec<(f64, Obstacle)> = circles
        .into_iter()
        .chain(polygons.into_iter().flat_map(cover))
        .map(|c| ((c.x - robot[0]).hypot(c.y - robot[1]) - c.radius, c))
        .filter(|(d, _)| *d <= reach)
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    all.into_iter().take(max).map(|(_, o)| o).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obstacles_nearest_first_within_reach() {
        let circles = [
            Obstacle { x: 2.0, y: 0.0, radius: 0.2 },
            Obstacle { x: 1.0, y: 0.0, radius: 0.3 },
            Obstacle { x: 10.0, y: 0.0, radius: 0.3 },
        ];
        let square = [[0.0, 2.0], [1.0, 2.0], [1.0, 3.0], [0.0, 3.0]];
        let o = nearest(circles, [&square[..]], [0.0, 0.0], 3.0, 8);
        assert_eq!(o.len(), 3);
        assert_eq!((o[0].x, o[1].x), (1.0, 2.0));
        assert!((o[2].x - 0.5).abs() < 1e-12 && (o[2].y - 2.5).abs() < 1e-12, "{o:?}");
        assert!((o[2].radius - 0.5f64.hypot(0.5)).abs() < 1e-12);
        assert_eq!(nearest(circles, [&square[..]], [0.0, 0.0], 3.0, 1).len(), 1);
    }

    #[test]
    fn walls_are_covered_by_a_chain_of_small_circles() {
        let wall = [[1.8, 0.55], [2.2, 0.55], [2.2, 3.5], [1.8, 3.5]];
        let circles = cover(&wall);
        assert_eq!(circles.len(), 8);
        assert!(circles.iter().all(|c| c.radius < 0.3), "{circles:?}");
        // Every point of the wall is in some circle.
        for i in 0..=20 {
            for j in 0..=60 {
                let (x, y) = (1.8 + 0.4 * i as f64 / 20.0, 0.55 + 2.95 * j as f64 / 60.0);
                assert!(circles.iter().any(|c| (x - c.x).hypot(y - c.y) <= c.radius + 1e-9), "({x}, {y}) uncovered");
            }
        }
        // The gap next to the wall stays open: the circles bulge less than 10 cm past its end.
        assert!(circles.iter().all(|c| c.y - c.radius > 0.45));
        assert_eq!(cover(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]).len(), 1);
    }

    #[test]
    fn circumscribed_circle_contains_the_polygon() {
        let p = [[0.0, 0.0], [4.0, 0.0], [0.0, 1.0]];
        let c = circumscribed(&p);
        for q in &p {
            assert!((q[0] - c.x).hypot(q[1] - c.y) <= c.radius + 1e-12);
        }
        assert!(c.radius <= 4.0f64.hypot(1.0) / 2.0 + 1e-12);
    }
}
