//! Loss curves as a PNG: training loss (log scale) on the left, held-out fingertip error (cm)
//! on the right, with labelled axes. Lines are drawn pixel by pixel and labels in a 3×5 bitmap
//! font, so no font or plotting library is needed; the PNG comes from the renderer's encoder.

use super::render::Image;

const W: usize = 900;
const H: usize = 360;

struct Canvas {
    px: Vec<u8>,
}

impl Canvas {
    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < W && (y as usize) < H {
            let i = 3 * (y as usize * W + x as usize);
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }

    fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: [u8; 3]) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            self.set(x.round() as i64, y.round() as i64, c);
            self.set(x.round() as i64, y.round() as i64 + 1, c);
        }
    }

    /// 3×5 pixel glyphs scaled ×2, for numbers and short labels.
    fn text(&mut self, x: i64, y: i64, s: &str, c: [u8; 3]) {
        let mut cx = x;
        for ch in s.chars() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                            self.set(cx + 2 * col as i64 + dx, y + 2 * row as i64 + dy, c);
                        }
                    }
                }
            }
            cx += 8;
        }
    }
}

fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_lowercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 3, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        'a' => [2, 5, 7, 5, 5],
        'c' => [7, 4, 4, 4, 7],
        'd' => [6, 5, 5, 5, 6],
        'e' => [7, 4, 6, 4, 7],
        'h' => [5, 5, 7, 5, 5],
        'i' => [7, 2, 2, 2, 7],
        'l' => [4, 4, 4, 4, 7],
        'm' => [5, 7, 7, 5, 5],
        'n' => [6, 5, 5, 5, 5],
        'o' => [7, 5, 5, 5, 7],
        'p' => [7, 5, 7, 4, 4],
        'r' => [6, 5, 6, 5, 5],
        's' => [7, 4, 7, 1, 7],
        't' => [7, 2, 2, 2, 2],
        'v' => [5, 5, 5, 5, 2],
        'x' => [5, 5, 2, 5, 5],
        'g' => [7, 4, 5, 5, 7],
        _ => [0, 0, 0, 0, 0],
    }
}

fn fmt(v: f64) -> String {
    if v != 0.0 && (v.abs() >= 1e4 || v.abs() < 1e-2) {
        format!("{v:.1e}")
    } else {
        format!("{v:.3}")
    }
}

/// Draws one panel at `x0` of width `w`: axes, min/max labels, the curve.
fn panel(
    cv: &mut Canvas,
    x0: f64,
    w: f64,
    title: &str,
    pts: &[(f64, f64)],
    log: bool,
    colour: [u8; 3],
) {
    let (top, bottom) = (40.0, H as f64 - 40.0);
    let (left, right) = (x0 + 70.0, x0 + w - 20.0);
    let axis = [60, 60, 60];
    cv.line((left, top), (left, bottom), axis);
    cv.line((left, bottom), (right, bottom), axis);
    cv.text(left as i64, 12, title, [0, 0, 0]);
    let pts: Vec<(f64, f64)> = pts
        .iter()
        .filter(|p| p.1.is_finite() && (!log || p.1 > 0.0))
        .copied()
        .collect();
    if pts.is_empty() {
        return;
    }
    let tf = |v: f64| if log { v.log10() } else { v };
    let (xmin, xmax) = (0.0, pts.iter().map(|p| p.0).fold(1.0, f64::max));
    let ymin = pts.iter().map(|p| tf(p.1)).fold(f64::INFINITY, f64::min);
    let mut ymax = pts
        .iter()
        .map(|p| tf(p.1))
        .fold(f64::NEG_INFINITY, f64::max);
    if ymax - ymin < 1e-12 {
        ymax = ymin + 1.0;
    }
    let map = |(x, y): (f64, f64)| {
        (
            left + (x - xmin) / (xmax - xmin) * (right - left),
            bottom - (tf(y) - ymin) / (ymax - ymin) * (bottom - top),
        )
    };
    let inv = |t: f64| if log { 10f64.powf(t) } else { t };
    cv.text(x0 as i64 + 4, top as i64 - 4, &fmt(inv(ymax)), axis);
    cv.text(x0 as i64 + 4, bottom as i64 - 10, &fmt(inv(ymin)), axis);
    cv.text(left as i64 - 4, bottom as i64 + 8, "0", axis);
    let last = format!("{} steps", xmax as u64);
    cv.text(
        right as i64 - 8 * last.len() as i64,
        bottom as i64 + 8,
        &last,
        axis,
    );
    if pts.len() == 1 {
        let (x, y) = map(pts[0]);
        cv.line((x - 3.0, y), (x + 3.0, y), colour);
    }
    for w in pts.windows(2) {
        cv.line(map(w[0]), map(w[1]), colour);
    }
}

/// The two panels as an RGB PNG: `loss` (step, training loss) on a log scale on the left,
/// `val` (step, held-out error in cm) on the right.
///
/// # Example
/// ```
/// let png = dexgrasp::viz::plot::loss_png(&[(1.0, 0.8), (2.0, 0.4)], &[(1.0, 3.0), (2.0, 2.5)]);
/// assert_eq!(&png[1..4], b"PNG");
/// // IHDR: 900 × 360 pixels.
/// assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 900);
/// assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 360);
/// ```
pub fn loss_png(loss: &[(f64, f64)], val: &[(f64, f64)]) -> Vec<u8> {
    let mut cv = Canvas {
        px: vec![255; 3 * W * H],
    };
    panel(
        &mut cv,
        0.0,
        W as f64 / 2.0,
        "train loss (log)",
        loss,
        true,
        [30, 90, 200],
    );
    panel(
        &mut cv,
        W as f64 / 2.0,
        W as f64 / 2.0,
        "val recon (cm)",
        val,
        false,
        [200, 60, 30],
    );
    Image {
        width: W as u32,
        height: H as u32,
        rgb: cv.px,
    }
    .encode_png()
    .expect("in-memory PNG")
}
