//! Dubins paths: the shortest path between two poses for a vehicle that
//! only drives forward with a bounded turning radius (Dubins 1957).
//!
//! Written here rather than taken from a crate: the Rust Dubins crates we
//! could find are small single-maintainer projects, and we need only the
//! six classic words and their pieces (arcs and a straight) in our own
//! [`Piece`] geometry.
//!
//! # Algorithm
//! Normalise the problem (start at the origin heading 0, distance in
//! radius units), evaluate the six words LSL, RSR, LSR, RSL, RLR, LRL in
//! closed form (Shkel and Lumelsky 2001), keep the shortest, and turn it
//! back into map-frame pieces.

use std::f32::consts::{PI, TAU};

use super::{Piece, Pose};

/// Turn direction of an arc piece.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Seg {
    L,
    S,
    R,
}

fn m2pi(a: f32) -> f32 {
    a.rem_euclid(TAU)
}

/// The shortest Dubins path from `a` to `b` with turning radius `r` (> 0),
/// as pieces, with its length; `None` when none exists (bad input).
#[must_use]
pub fn shortest(a: Pose, b: Pose, r: f32) -> Option<(Vec<Piece>, f32)> {
    if !(r > 0.0 && r.is_finite()) {
        return None;
    }
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let d = dx.hypot(dy) / r;
    let theta = if d > 0.0 { dy.atan2(dx) } else { 0.0 };
    let (al, be) = (m2pi(a.heading - theta), m2pi(b.heading - theta));
    let (sa, ca, sb, cb) = (al.sin(), al.cos(), be.sin(), be.cos());
    let cab = (al - be).cos();
    let mut best: Option<([Seg; 3], [f32; 3])> = None;
    let mut consider = |w: [Seg; 3], t: [f32; 3]| {
        if t.iter().all(|v| v.is_finite() && *v >= 0.0) {
            let len = t[0] + t[1] + t[2];
            if best.is_none_or(|(_, b)| len < b[0] + b[1] + b[2]) {
                best = Some((w, t));
            }
        }
    };
    // LSL
    let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb);
    if p2 >= 0.0 {
        let tmp = (cb - ca).atan2(d + sa - sb);
        consider([Seg::L, Seg::S, Seg::L], [m2pi(tmp - al), p2.sqrt(), m2pi(be - tmp)]);
    }
    // RSR
    let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa);
    if p2 >= 0.0 {
        let tmp = (ca - cb).atan2(d - sa + sb);
        consider([Seg::R, Seg::S, Seg::R], [m2pi(al - tmp), p2.sqrt(), m2pi(tmp - be)]);
    }
    // LSR
    let p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let tmp = (-ca - cb).atan2(d + sa + sb) - (-2.0f32).atan2(p);
        consider([Seg::L, Seg::S, Seg::R], [m2pi(tmp - al), p, m2pi(tmp - m2pi(be))]);
    }
    // RSL
    let p2 = -2.0 + d * d + 2.0 * cab - 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let tmp = (ca + cb).atan2(d - sa - sb) - 2.0f32.atan2(p);
        consider([Seg::R, Seg::S, Seg::L], [m2pi(al - tmp), p, m2pi(be - tmp)]);
    }
    // RLR
    let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0;
    if tmp.abs() <= 1.0 {
        let p = m2pi(TAU - tmp.acos());
        let t = m2pi(al - (ca - cb).atan2(d - sa + sb) + p / 2.0);
        consider([Seg::R, Seg::L, Seg::R], [t, p, m2pi(al - be - t + p)]);
    }
    // LRL
    let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0;
    if tmp.abs() <= 1.0 {
        let p = m2pi(TAU - tmp.acos());
        let t = m2pi(-al - (ca - cb).atan2(d + sa - sb) + p / 2.0);
        consider([Seg::L, Seg::R, Seg::L], [t, p, m2pi(m2pi(be) - al - t + p)]);
    }
    let (word, t) = best?;
    let mut pieces = Vec::with_capacity(3);
    let mut at = a;
    for (seg, &len) in word.iter().zip(&t) {
        if len <= 1e-6 {
            continue;
        }
        let piece = match seg {
            Seg::S => {
                let l = len * r;
                let to = [at.x + l * at.heading.cos(), at.y + l * at.heading.sin()];
                Piece::Line { from: [at.x, at.y], to }
            }
            Seg::L | Seg::R => {
                let sign = if *seg == Seg::L { 1.0 } else { -1.0 };
                let centre = [at.x - sign * r * at.heading.sin(), at.y + sign * r * at.heading.cos()];
                let start_angle = (at.y - centre[1]).atan2(at.x - centre[0]);
                Piece::Arc { centre, radius: r, start_angle, sweep: sign * len }
            }
        };
        at = piece.end_pose(at.heading);
        pieces.push(piece);
    }
    Some((pieces, (t[0] + t[1] + t[2]) * r))
}

/// Total absolute heading change of `pieces`, radians.
#[must_use]
pub fn total_turn(pieces: &[Piece]) -> f32 {
    pieces
        .iter()
        .map(|p| match p {
            Piece::Arc { sweep, .. } => sweep.abs(),
            Piece::Pivot { from_heading, to_heading, .. } => wrap(to_heading - from_heading).abs(),
            Piece::Line { .. } => 0.0,
        })
        .sum()
}

/// An angle in (-pi, pi].
#[must_use]
pub fn wrap(a: f32) -> f32 {
    let a = a.rem_euclid(TAU);
    if a > PI { a - TAU } else { a }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn end(pieces: &[Piece], start: Pose) -> Pose {
        pieces.iter().fold(start, |p, piece| piece.end_pose(p.heading))
    }

    #[test]
    fn straight_ahead_is_one_line() {
        let (p, len) = shortest(Pose::new(0.0, 0.0, 0.0), Pose::new(5.0, 0.0, 0.0), 1.0).expect("path");
        assert!((len - 5.0).abs() < 1e-4);
        assert_eq!(p.len(), 1);
    }

    #[test]
    fn u_turn_is_a_half_circle_and_ends_on_the_goal() {
        let a = Pose::new(0.0, 0.0, 0.0);
        let b = Pose::new(0.0, 4.0, PI);
        let (p, len) = shortest(a, b, 2.0).expect("path");
        assert!((len - 2.0 * PI).abs() < 1e-3, "{len}");
        let e = end(&p, a);
        assert!((e.x - b.x).abs() < 1e-3 && (e.y - b.y).abs() < 1e-3 && wrap(e.heading - b.heading).abs() < 1e-3, "{e:?}");
    }

    #[test]
    fn every_word_ends_on_the_goal() {
        let a = Pose::new(1.0, 2.0, 0.3);
        for (x, y, h) in [(3.0, 1.0, 2.0), (-2.0, 0.5, -1.0), (0.5, 2.5, 3.0), (10.0, -4.0, 1.0), (1.2, 2.1, -2.5)] {
            let b = Pose::new(x, y, h);
            let (p, len) = shortest(a, b, 1.3).expect("path");
            let e = end(&p, a);
            assert!((e.x - b.x).abs() < 1e-3 && (e.y - b.y).abs() < 1e-3 && wrap(e.heading - b.heading).abs() < 1e-3, "{b:?} -> {e:?}");
            assert!(len + 1e-4 >= (x - a.x).hypot(y - a.y));
        }
    }
}
