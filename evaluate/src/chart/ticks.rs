//! Axis ranges and ticks a reader takes in at a glance: ticks at 1, 2 and 5 x 10^k (on a log
//! axis those values themselves, on a linear one a step of that form), labels of at most
//! [`MAX_LABEL_CHARS`] characters printed from integers (never a float's repr such as
//! `0.30000000000000004`), and no label twice on an axis.

/// The longest tick label any chart prints.
pub const MAX_LABEL_CHARS: usize = 6;

#[derive(Debug, Clone, PartialEq)]
pub struct Tick {
    pub value: f64,
    pub label: String,
}

/// One axis: its range and its labelled ticks, inside the range, in increasing order.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub lo: f64,
    pub hi: f64,
    pub log: bool,
    pub ticks: Vec<Tick>,
}

/// `n x 10^p` written out in full (`n = 3, p = -1` is `0.3`), with `decimals` digits after the
/// point (at least those the value needs).
fn fixed(n: i64, p: i32, decimals: usize) -> String {
    let sign = if n < 0 { "-" } else { "" };
    let digits = n.unsigned_abs().to_string();
    let (int, frac) = if p >= 0 {
        (format!("{digits}{}", "0".repeat(p as usize)), String::new())
    } else {
        let q = (-p) as usize;
        let padded = format!("{digits:0>width$}", width = q + 1);
        let (a, b) = padded.split_at(padded.len() - q);
        (a.to_string(), b.to_string())
    };
    let mut frac = frac;
    while frac.len() > decimals && frac.ends_with('0') {
        frac.pop();
    }
    while frac.len() < decimals {
        frac.push('0');
    }
    if n == 0 {
        return if decimals == 0 {
            "0".into()
        } else {
            format!("0.{}", "0".repeat(decimals))
        };
    }
    if frac.is_empty() {
        format!("{sign}{int}")
    } else {
        format!("{sign}{int}.{frac}")
    }
}

/// `n x 10^p` as `1.5e3`, `2e-4`: the mantissa's digits are those of `n` without trailing zeros.
fn scientific(n: i64, p: i32) -> String {
    if n == 0 {
        return "0".into();
    }
    let sign = if n < 0 { "-" } else { "" };
    let mut m = n.unsigned_abs();
    let mut e = p;
    while m.is_multiple_of(10) {
        m /= 10;
        e += 1;
    }
    let digits = m.to_string();
    let e = e + digits.len() as i32 - 1;
    let mantissa = if digits.len() == 1 {
        digits
    } else {
        format!("{}.{}", &digits[..1], &digits[1..])
    };
    if e == 0 {
        format!("{sign}{mantissa}")
    } else {
        format!("{sign}{mantissa}e{e}")
    }
}

/// The value `n x 10^p` as the nearest f64 (a division by an exact power of ten, so `3 x 10^-1`
/// is the same double as the literal `0.3`).
fn value(n: i64, p: i32) -> f64 {
    if p >= 0 {
        n as f64 * 10f64.powi(p)
    } else {
        n as f64 / 10f64.powi(-p)
    }
}

/// A log tick `m x 10^k` (m in 1, 2, 5) printed compactly: written out when that takes at most
/// five characters (`0.001` .. `50000`), else `1e-4`, `2e5`.
pub fn log_label(m: i64, k: i32) -> String {
    let f = fixed(m, k, 0);
    if f.len() <= 5 { f } else { scientific(m, k) }
}

/// The 1-2-5 values `(m, k)` with `m x 10^k` in `[lo, hi]` (relative slack 1e-9), increasing.
fn one_two_five(lo: f64, hi: f64) -> Vec<(i64, i32)> {
    let mut out = Vec::new();
    let (k0, k1) = (lo.log10().floor() as i32 - 1, hi.log10().ceil() as i32 + 1);
    for k in k0..=k1 {
        for m in [1, 2, 5] {
            let v = value(m, k);
            if v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9) {
                out.push((m, k));
            }
        }
    }
    out
}

/// The largest 1-2-5 value not above `v` (`down`) or the smallest not below it.
fn snap_125(v: f64, down: bool) -> f64 {
    let k = v.log10().floor() as i32;
    let candidates: Vec<f64> = (k - 1..=k + 1)
        .flat_map(|k| [1, 2, 5].map(|m| value(m, k)))
        .collect();
    if down {
        candidates
            .into_iter()
            .filter(|c| *c <= v * (1.0 + 1e-9))
            .fold(f64::NEG_INFINITY, f64::max)
    } else {
        candidates
            .into_iter()
            .filter(|c| *c >= v * (1.0 - 1e-9))
            .fold(f64::INFINITY, f64::min)
    }
}

/// Drops a tick whose label repeats the previous one.
fn dedup(mut ticks: Vec<Tick>) -> Vec<Tick> {
    ticks.dedup_by(|b, a| a.label == b.label);
    ticks
}

impl Axis {
    /// A log axis covering the positive data range `[lo, hi]` with a margin (a factor `pad`
    /// each side, then out to a 1-2-5 value within a factor 1.4); ticks at 1, 2, 5 x 10^k, or
    /// only at the decades when that would be more than `max_ticks`. A range holding fewer than
    /// two such values is widened at its nearer end to the next one.
    pub fn log(lo: f64, hi: f64, pad: f64, max_ticks: usize) -> Axis {
        let (lo, hi) = if lo > 0.0 && hi >= lo && hi.is_finite() {
            (lo, hi)
        } else {
            (1.0, 10.0)
        };
        let pad = pad.max(1.0);
        let (mut lo, mut hi) = (lo / pad, hi * pad);
        // An end a little short of a 1-2-5 value moves out to it, so the extreme points have a
        // labelled tick beyond them.
        let (down, up) = (snap_125(lo, true), snap_125(hi, false));
        if down >= lo / 1.4 {
            lo = down;
        }
        if up <= hi * 1.4 {
            hi = up;
        }
        while one_two_five(lo, hi).len() < 2 {
            let (down, up) = (
                snap_125(lo * (1.0 - 1e-6), true),
                snap_125(hi * (1.0 + 1e-6), false),
            );
            if up / hi <= lo / down {
                hi = up;
            } else {
                lo = down;
            }
        }
        let mut picked = one_two_five(lo, hi);
        if picked.len() > max_ticks.max(2) {
            picked.retain(|(m, _)| *m == 1);
            let mut every = 1;
            while picked.len().div_ceil(every) > max_ticks.max(2) {
                every += 1;
            }
            picked = picked.into_iter().step_by(every).collect();
        }
        let ticks = picked
            .into_iter()
            .map(|(m, k)| Tick {
                value: value(m, k),
                label: log_label(m, k),
            })
            .collect();
        Axis {
            lo,
            hi,
            log: true,
            ticks: dedup(ticks),
        }
    }

    /// A linear axis over `[lo, hi]` with ticks at multiples of a 1-2-5 step, about `target` of
    /// them, each label of at most [`MAX_LABEL_CHARS`] characters (a coarser step where the
    /// finer one's labels would be longer; a range too narrow for two such ticks is widened).
    pub fn linear(lo: f64, hi: f64, target: usize) -> Axis {
        let (lo, hi) = match (lo.is_finite() && hi.is_finite(), hi > lo) {
            (true, true) => (lo, hi),
            (true, false) => (lo - 1.0, lo + 1.0),
            _ => (0.0, 1.0),
        };
        let raw = (hi - lo) / target.max(1) as f64;
        let mut p = raw.log10().floor() as i32;
        let mut m = [1, 2, 5, 10]
            .into_iter()
            .find(|m| value(*m, p) >= raw * (1.0 - 1e-9))
            .unwrap_or(10);
        let (mut lo, mut hi) = (lo, hi);
        loop {
            if m == 10 {
                (m, p) = (1, p + 1);
            }
            let step = value(m, p);
            let mut k0 = (lo / step - 1e-9).ceil() as i64;
            let mut k1 = (hi / step + 1e-9).floor() as i64;
            if k1 <= k0 {
                // Only a coarse step gives short labels on this narrow range: widen it to the
                // two multiples around it, so the axis still has two ticks.
                (k0, k1) = ((lo / step).floor() as i64, (hi / step).ceil() as i64);
                k1 = k1.max(k0 + 1);
                (lo, hi) = (value(k0 * m, p), value(k1 * m, p));
            }
            let ns: Vec<i64> = (k0..=k1).map(|k| k * m).collect();
            let decimals = (-p).max(0) as usize;
            let mut labels: Vec<String> = ns.iter().map(|n| fixed(*n, p, decimals)).collect();
            if labels.iter().any(|l| l.len() > MAX_LABEL_CHARS) {
                labels = ns.iter().map(|n| scientific(*n, p)).collect();
            }
            if labels.iter().all(|l| l.len() <= MAX_LABEL_CHARS) {
                let ticks = ns
                    .iter()
                    .zip(labels)
                    .map(|(n, label)| Tick {
                        value: value(*n, p),
                        label,
                    })
                    .collect();
                return Axis {
                    lo,
                    hi,
                    log: false,
                    ticks: dedup(ticks),
                };
            }
            m = match m {
                1 => 2,
                2 => 5,
                _ => 10,
            };
        }
    }

    /// A linear axis over the data range `[lo, hi]` widened by `pad` of its span each side.
    pub fn linear_padded(lo: f64, hi: f64, pad: f64, target: usize) -> Axis {
        let span = if hi > lo { hi - lo } else { lo.abs().max(1.0) };
        Axis::linear(lo - pad * span, hi + pad * span, target)
    }

    pub fn values(&self) -> Vec<f64> {
        self.ticks.iter().map(|t| t.value).collect()
    }

    /// The label of the tick at `v` (the chart asks for exactly the tick values it was given).
    pub fn label(&self, v: f64) -> String {
        self.ticks
            .iter()
            .find(|t| t.value == v)
            .map(|t| t.label.clone())
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(a: &Axis) -> Vec<&str> {
        a.ticks.iter().map(|t| t.label.as_str()).collect()
    }

    fn assert_readable(a: &Axis) {
        let l = labels(a);
        assert!(l.len() >= 2, "{a:?}");
        for (i, t) in a.ticks.iter().enumerate() {
            assert!(t.label.len() <= MAX_LABEL_CHARS, "{a:?}");
            let eps = 1e-9 * (a.lo.abs() + a.hi.abs());
            assert!(t.value >= a.lo - eps && t.value <= a.hi + eps, "{a:?}");
            assert!(
                !l[..i].contains(&t.label.as_str()),
                "duplicate {}: {a:?}",
                t.label
            );
        }
    }

    #[test]
    fn log_ticks_are_one_two_five_printed_short() {
        // The uas-seed chart that printed 0.30000000000000004 and 1.0 twice.
        let a = Axis::log(0.135, 4.8, 1.25, 9);
        assert_eq!(labels(&a), ["0.1", "0.2", "0.5", "1", "2", "5"]);
        assert_eq!((a.lo, a.hi), (0.1, 4.8 * 1.25));
        let t = Axis::log(9.2, 75.0, 1.25, 9);
        assert_eq!(labels(&t), ["10", "20", "50", "100"]);
        let tiny = Axis::log(2e-5, 3e-4, 1.25, 9);
        assert_eq!(labels(&tiny), ["2e-5", "5e-5", "1e-4", "2e-4", "5e-4"]);
        // One point: the nearer 1-2-5 value beyond the margin joins the one inside it.
        let one = Axis::log(560.0, 560.0, 1.3, 9);
        assert_eq!((labels(&one), one.hi), (vec!["500", "1000"], 1000.0));
        let wide = Axis::log(0.002, 3e6, 1.0, 8);
        assert_eq!(labels(&wide), ["0.01", "1", "100", "10000", "1e6"]);
        for a in [
            a,
            t,
            tiny,
            wide,
            Axis::log(0.5, 0.5, 1.0, 9),
            Axis::log(7.0, 7.3, 1.1, 9),
        ] {
            assert_readable(&a);
        }
    }

    #[test]
    fn linear_ticks_have_just_enough_decimals() {
        let a = Axis::linear(0.0, 0.3, 6);
        assert_eq!(
            labels(&a),
            ["0.00", "0.05", "0.10", "0.15", "0.20", "0.25", "0.30"]
        );
        assert_eq!(a.ticks[6].value, 0.3);
        let b = Axis::linear(-20.0, 20.0, 6);
        assert_eq!(labels(&b), ["-20", "-10", "0", "10", "20"]);
        let c = Axis::linear(0.0, 1.2e6, 6);
        assert_eq!(
            labels(&c),
            ["0", "2e5", "4e5", "6e5", "8e5", "1e6", "1.2e6"]
        );
        for a in [
            a,
            b,
            c,
            Axis::linear(1234.3, 1235.1, 6),
            Axis::linear(99999.1, 99999.9, 6),
            Axis::linear(0.0, 1e-7, 6),
            Axis::linear(3.0, 3.0, 6),
            Axis::linear_padded(0.0, 0.2, 0.05, 6),
        ] {
            assert_readable(&a);
        }
    }

    #[test]
    fn labels_are_exact_decimal_text() {
        assert_eq!(fixed(3, -1, 1), "0.3");
        assert_eq!(fixed(-15, -3, 3), "-0.015");
        assert_eq!(fixed(12, 2, 0), "1200");
        assert_eq!(scientific(120, 3), "1.2e5");
        assert_eq!(scientific(-5, -6), "-5e-6");
        assert_eq!(log_label(5, 4), "50000");
        assert_eq!(log_label(1, 5), "1e5");
        assert_eq!(log_label(2, -3), "0.002");
        assert_eq!(log_label(1, -4), "1e-4");
    }
}
