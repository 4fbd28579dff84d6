//! Turned frames for the face search. The frontal cascade finds a face only
//! within a few degrees of upright (OpenCV's `detectMultiScale` finds none
//! either), while a robot's camera rolls and people tilt their heads. So
//! when no face is found upright the search is run again on the frame
//! turned by a few angles ([`DEFAULT_TURNS`]), and the boxes it finds are
//! turned back ([`unturn`]).
//!
//! Angles are degrees in the image as displayed (y down): a positive turn
//! samples the frame along axes rotated clockwise, so a face whose top
//! leans clockwise (to the image's right) stands upright in the result.

use super::tracker::Rect;
use crate::HostError;

/// The turns tried, in order, when no face is found upright.
pub const DEFAULT_TURNS: [f64; 4] = [10.0, -10.0, 20.0, -20.0];

/// `src` (`w` x `h`, `channels` bytes a pixel) turned by `deg` about the
/// image's centre into `dst` (resized to the same size): bilinear, with
/// the border pixels repeated outward.
pub fn turn(src: &[u8], w: u32, h: u32, channels: usize, deg: f64, dst: &mut Vec<u8>) -> Result<(), HostError> {
    let (wu, hu) = (w as usize, h as usize);
    if w == 0 || h == 0 || channels == 0 || src.len() != wu * hu * channels {
        return Err(HostError::Invalid(format!(
            "turn: {} bytes is not a {w}x{h} image of {channels} channel(s)",
            src.len()
        )));
    }
    dst.clear();
    dst.resize(src.len(), 0);
    let (sin, cos) = deg.to_radians().sin_cos();
    let (cx, cy) = ((f64::from(w) - 1.0) / 2.0, (f64::from(h) - 1.0) / 2.0);
    let (xmax, ymax) = (f64::from(w) - 1.0, f64::from(h) - 1.0);
    for (y, row) in dst.chunks_exact_mut(wu * channels).enumerate() {
        let dy = y as f64 - cy;
        for (x, px) in row.chunks_exact_mut(channels).enumerate() {
            let dx = x as f64 - cx;
            // Where this pixel comes from in the frame.
            let sx = (cx + dx * cos - dy * sin).clamp(0.0, xmax);
            let sy = (cy + dx * sin + dy * cos).clamp(0.0, ymax);
            let (x0, y0) = (sx.floor() as usize, sy.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(wu - 1), (y0 + 1).min(hu - 1));
            let (fx, fy) = (sx - x0 as f64, sy - y0 as f64);
            for (c, out) in px.iter_mut().enumerate() {
                let at = |xx: usize, yy: usize| f64::from(src[(yy * wu + xx) * channels + c]);
                let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
                let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
                *out = (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Ok(())
}

/// Where a box found in the frame turned by `deg` ([`turn`]) lies in the
/// frame: its centre turned back, its size kept.
pub fn unturn(r: Rect, w: u32, h: u32, deg: f64) -> Rect {
    let (sin, cos) = deg.to_radians().sin_cos();
    let (cx, cy) = ((f64::from(w) - 1.0) / 2.0, (f64::from(h) - 1.0) / 2.0);
    let [px, py] = r.center();
    // `center` is the box's continuous centre; pixel centres sit half a
    // pixel in.
    let (dx, dy) = (px - 0.5 - cx, py - 0.5 - cy);
    let (sx, sy) = (cx + dx * cos - dy * sin + 0.5, cy + dx * sin + dy * cos + 0.5);
    Rect::new(
        (sx - f64::from(r.width) / 2.0).round() as i32,
        (sy - f64::from(r.height) / 2.0).round() as i32,
        r.width,
        r.height,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_turn_is_the_identity() {
        let src: Vec<u8> = (0..7 * 5 * 3).map(|i| (i * 37 % 256) as u8).collect();
        let mut dst = Vec::new();
        turn(&src, 7, 5, 3, 0.0, &mut dst).unwrap();
        assert_eq!(dst, src);
        let r = Rect::new(2, 1, 3, 2);
        assert_eq!(unturn(r, 7, 5, 0.0), r);
    }

    /// A dot turned, found in the turned frame, and turned back lands where
    /// it was; a positive turn moves content the way the module docs say.
    #[test]
    fn a_dot_comes_back_where_it_was() {
        let (w, h) = (101u32, 81u32);
        for deg in [10.0, -10.0, 20.0, -20.0, 35.0] {
            let mut src = vec![0u8; (w * h) as usize];
            let (x, y) = (70usize, 20usize);
            src[y * w as usize + x] = 255;
            let mut dst = Vec::new();
            turn(&src, w, h, 1, deg, &mut dst).unwrap();
            let best = dst.iter().enumerate().max_by_key(|(_, v)| **v).map(|(i, _)| i).unwrap();
            let (bx, by) = ((best % w as usize) as i32, (best / w as usize) as i32);
            let back = unturn(Rect::new(bx, by, 1, 1), w, h, deg);
            assert!((back.x - x as i32).abs() <= 1 && (back.y - y as i32).abs() <= 1, "{deg}: {back:?}");
            // The dot is up and to the right of the centre; a positive
            // turn (axes clockwise) shows it further counterclockwise, so
            // higher.
            if deg > 0.0 {
                assert!(by < y as i32, "{deg}: {by}");
            }
        }
    }

    #[test]
    fn a_wrong_size_is_an_error() {
        let mut dst = Vec::new();
        let e = turn(&[0; 10], 4, 4, 1, 10.0, &mut dst).unwrap_err().to_string();
        assert!(e.contains("4x4"), "{e}");
    }
}
