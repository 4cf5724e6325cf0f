//! The Bezier easing curves of VMD interpolation bytes, as MMDAgent's MMD library (Nagoya Institute of
//! Technology) reads them in `VMD.cpp`.

/// The eased weight for the linear weight `w` in [0, 1] under the curve with control points
/// `[x1, y1, x2, y2]` (each 0..=127, divided by 127): y(t) where x(t) = w, with
/// x(t) = (1 + 3 x1 - 3 x2) t^3 + (3 x2 - 6 x1) t^2 + 3 x1 t and the same form for y.
///
/// If x1 == y1 and x2 == y2 the curve is the identity and `w` is returned unchanged. `w` is clamped to
/// [0, 1]. x(t) is monotone for control points in [0, 1], so t is found by bisection to machine precision.
pub fn bezier_ease(w: f64, control: [u8; 4]) -> f64 {
    let w = w.clamp(0.0, 1.0);
    let [x1, y1, x2, y2] = control;
    if (x1 == y1 && x2 == y2) || w == 0.0 || w == 1.0 {
        return w;
    }
    let (x1, y1, x2, y2) = (x1 as f64 / 127.0, y1 as f64 / 127.0, x2 as f64 / 127.0, y2 as f64 / 127.0);
    let cubic = |p1: f64, p2: f64, t: f64| {
        ((1.0 + 3.0 * p1 - 3.0 * p2) * t + (3.0 * p2 - 6.0 * p1)) * t * t + 3.0 * p1 * t
    };
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if cubic(x1, x2, mid) < w {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    cubic(y1, y2, 0.5 * (lo + hi))
}
