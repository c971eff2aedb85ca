//! temp
use hamnet::sim::dop853::{dop853_piece, Dop853Work};
fn main() {
    let txt = std::fs::read_to_string("/tmp/apps.json").unwrap();
    let inner = &txt[txt.find("\"applications\":[").unwrap() + 16..txt.find("],\"repeat").unwrap()];
    let nums: Vec<f64> = inner
        .split(|c: char| c == '[' || c == ']' || c == ',' || c == ' ')
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    let apps: Vec<(f64, f64)> = nums.chunks(2).map(|c| (c[0], c[1])).collect();
    for with_samples in [false, true] {
        let mut bps: Vec<(f64, Option<f64>)> = apps.iter().map(|&(t, v)| (t, Some(v))).collect();
        if with_samples {
            for i in 0..=100 {
                bps.push((0.2 * i as f64, None));
            }
        }
        bps.sort_by(|a, b| a.0.total_cmp(&b.0));
        bps.push((20.0, None));
        let mut y = [1.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let mut w = Dop853Work::new(6);
        let (mut t, mut yhat, mut changed) = (0.0, 0.0, true);
        for (ta, v) in bps {
            if ta > t {
                let yh = yhat;
                let mut f = |t: f64, s: &[f64], d: &mut [f64]| {
                    let h1 = 0.5 * s[1] * s[1] + 1.0 - s[0].cos();
                    d[0] = s[1];
                    d[1] = -s[0].sin() - 0.1 * s[1] - 3.0 * s[2];
                    d[2] = -3.0 * s[2] + yh;
                    d[3] = h1 * h1;
                    d[4] = h1.abs();
                    d[5] = t * h1.abs();
                };
                dop853_piece(&mut f, t, ta, &mut y, 1e-10, !changed, &mut w, |_, _, _| {}).unwrap();
                t = ta;
                changed = false;
            }
            if let Some(v) = v {
                yhat = v;
                changed = true;
            }
        }
        println!(
            "samples {with_samples}: steps {} rejected {} evals {} ise {}",
            w.steps, w.rejected, w.evaluations, y[3]
        );
    }
}
