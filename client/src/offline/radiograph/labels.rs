//! Where the diagram's text goes so that no label covers another or an arrow: force labels
//! stacked in a side column in the order of their arrows (each drawn with a leader line to
//! its arrow), and landmark names nudged round their dot to the first free spot.
//!
//! Pixel geometry only (y grows downward); `plot` measures the text and draws.

/// An axis-aligned box in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Left edge.
    pub x0: f64,
    /// Top edge.
    pub y0: f64,
    /// Right edge.
    pub x1: f64,
    /// Bottom edge.
    pub y1: f64,
}

impl Rect {
    /// The box of `size` (width, height) with its top-left corner at (x, y).
    pub fn at(x: f64, y: f64, (w, h): (f64, f64)) -> Rect {
        Rect {
            x0: x,
            y0: y,
            x1: x + w,
            y1: y + h,
        }
    }

    /// A square of half-width `r` round a point.
    pub fn around((x, y): (f64, f64), r: f64) -> Rect {
        Rect {
            x0: x - r,
            y0: y - r,
            x1: x + r,
            y1: y + r,
        }
    }

    /// Whether the two boxes share any area.
    pub fn overlaps(&self, b: &Rect) -> bool {
        self.x0 < b.x1 && b.x0 < self.x1 && self.y0 < b.y1 && b.y0 < self.y1
    }

    /// Whether `b` lies wholly inside.
    pub fn contains(&self, b: &Rect) -> bool {
        b.x0 >= self.x0 && b.x1 <= self.x1 && b.y0 >= self.y0 && b.y1 <= self.y1
    }

    /// The point of the box nearest to (x, y): where a leader line meets it.
    pub fn nearest(&self, (x, y): (f64, f64)) -> (f64, f64) {
        (x.clamp(self.x0, self.x1), y.clamp(self.y0, self.y1))
    }
}

/// The tops of labels `pitch` px tall, one per wanted top, in a column from `top` to
/// `bottom`: each as near its wanted top as the others allow, none overlapping, in the
/// wanted order. When they do not fit, they are stacked from `top` and run past `bottom`.
pub fn stack(wanted: &[f64], pitch: f64, top: f64, bottom: f64) -> Vec<f64> {
    let mut order: Vec<usize> = (0..wanted.len()).collect();
    order.sort_by(|&a, &b| wanted[a].total_cmp(&wanted[b]));
    let mut placed = vec![0.0; wanted.len()];
    // Down: each below the one above it.
    let mut next = top;
    for &i in &order {
        placed[i] = wanted[i].max(top).max(next);
        next = placed[i] + pitch;
    }
    // Up: pull back what ran past the bottom, never above the top.
    let mut limit = bottom;
    for &i in order.iter().rev() {
        placed[i] = placed[i].min(limit - pitch).max(top);
        limit = placed[i];
    }
    // Down once more in case the top clamped a pair together.
    let mut next = top;
    for &i in &order {
        placed[i] = placed[i].max(next);
        next = placed[i] + pitch;
    }
    placed
}

/// Where a label of `size` goes beside the point `anchor`: the first spot round it, nearest
/// first, inside `bounds` and clear of `taken`; failing that, the spot inside `bounds` that
/// overlaps the fewest boxes.
pub fn beside(anchor: (f64, f64), size: (f64, f64), taken: &[Rect], bounds: &Rect) -> Rect {
    let (w, h) = size;
    let (x, y) = anchor;
    let mut best: Option<(usize, Rect)> = None;
    for gap in [4.0, 12.0, 22.0, 34.0, 48.0] {
        // Right, left, above, below, then the diagonals.
        let spots = [
            (x + gap, y - h / 2.0),
            (x - gap - w, y - h / 2.0),
            (x - w / 2.0, y - gap - h),
            (x - w / 2.0, y + gap),
            (x + gap, y - gap - h),
            (x - gap - w, y - gap - h),
            (x + gap, y + gap),
            (x - gap - w, y + gap),
        ];
        for (sx, sy) in spots {
            let r = Rect::at(sx, sy, size);
            if !bounds.contains(&r) {
                continue;
            }
            let hits = taken.iter().filter(|t| t.overlaps(&r)).count();
            if hits == 0 {
                return r;
            }
            if best.is_none_or(|(n, _)| hits < n) {
                best = Some((hits, r));
            }
        }
    }
    best.map_or(Rect::at(x + 4.0, y - h / 2.0, size), |(_, r)| r)
}

/// Boxes of half-width `r` every `step` px along the segment from `a` to `b`: an arrow or a
/// line as something labels must keep off.
pub fn along((ax, ay): (f64, f64), (bx, by): (f64, f64), r: f64, step: f64) -> Vec<Rect> {
    let length = ((bx - ax).powi(2) + (by - ay).powi(2)).sqrt();
    let n = (length / step).ceil().max(1.0) as usize;
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            Rect::around((ax + (bx - ax) * t, ay + (by - ay) * t), r)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stacked_labels_keep_their_order_and_never_overlap() {
        // Five arrows whose midpoints crowd round the knee, one far below.
        let wanted = [300.0, 305.0, 298.0, 310.0, 600.0];
        let tops = stack(&wanted, 20.0, 40.0, 700.0);
        let mut by_wanted: Vec<usize> = (0..5).collect();
        by_wanted.sort_by(|&a, &b| wanted[a].total_cmp(&wanted[b]));
        for pair in by_wanted.windows(2) {
            assert!(tops[pair[1]] - tops[pair[0]] >= 20.0 - 1e-9, "{tops:?}");
        }
        assert_eq!(
            tops[4], 600.0,
            "a label with room stays level with its arrow"
        );
        assert!(
            tops.iter().all(|&t| (40.0..=680.0).contains(&t)),
            "{tops:?}"
        );
    }

    #[test]
    fn labels_crowding_the_bottom_are_pulled_up_inside_the_column() {
        let tops = stack(&[690.0, 695.0, 699.0], 20.0, 40.0, 700.0);
        assert!(tops.iter().all(|&t| t + 20.0 <= 700.0 + 1e-9), "{tops:?}");
        let mut sorted = tops.clone();
        sorted.sort_by(f64::total_cmp);
        assert!(sorted.windows(2).all(|p| p[1] - p[0] >= 20.0 - 1e-9));
    }

    #[test]
    fn a_landmark_name_goes_to_a_free_spot_off_arrows_and_other_names() {
        let bounds = Rect::at(0.0, 0.0, (400.0, 400.0));
        let mut taken = along((100.0, 0.0), (100.0, 400.0), 3.0, 4.0);
        taken.push(Rect::at(104.0, 190.0, (40.0, 14.0)));
        let r = beside((100.0, 200.0), (30.0, 12.0), &taken, &bounds);
        assert!(taken.iter().all(|t| !t.overlaps(&r)), "{r:?}");
        assert!(bounds.contains(&r));
        let (nx, ny) = r.nearest((100.0, 200.0));
        assert!((nx - 100.0).abs() + (ny - 200.0).abs() < 60.0, "{r:?}");
    }
}
