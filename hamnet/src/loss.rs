//! Packet loss models. Like the delays, every model is seeded and portable (ChaCha8), but
//! on its **own stream** of `network.seed`: switching loss on or changing its model never
//! changes the delay a given transmission draws.
//!
//! One loss draw per transmitted packet, taken after its delay draw; the undelayed t = 0
//! packet draws neither (see `link.rs`).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The ChaCha8 stream of `network.seed` the loss draws come from (the delays use stream 0).
pub const LOSS_STREAM: u64 = 1;
/// The stream of the actuation channel's delays.
pub const ACTUATION_DELAY_STREAM: u64 = 2;
/// The stream of the actuation channel's losses.
pub const ACTUATION_LOSS_STREAM: u64 = 3;

/// Whether each transmitted packet is lost.
#[derive(Debug, Clone, PartialEq)]
pub enum LossModel {
    /// Nothing is lost.
    None,
    /// Each packet is lost independently with probability `p`.
    Bernoulli {
        /// Loss probability, in [0, 1].
        p: f64,
    },
    /// A two-state Markov chain (good/bad) with a loss probability per state: bursty loss.
    /// The chain starts good; each packet is lost with the current state's probability,
    /// then the state moves.
    GilbertElliott {
        /// P(good → bad) per packet.
        p_good_bad: f64,
        /// P(bad → good) per packet: with `loss_bad = 1`, `loss_good = 0` a burst lasts
        /// 1/p_bad_good packets on average.
        p_bad_good: f64,
        /// Loss probability in the good state.
        loss_good: f64,
        /// Loss probability in the bad state.
        loss_bad: f64,
    },
    /// A recorded pattern (true = lost), replayed cyclically.
    Replay(Vec<bool>),
}

impl LossModel {
    /// The longest run of consecutive losses the model can produce, `None` when unbounded.
    /// (A replayed pattern is cyclic, so its run may wrap around the end.)
    pub fn max_burst(&self) -> Option<u64> {
        match self {
            LossModel::None => Some(0),
            LossModel::Bernoulli { p } => (*p == 0.0).then_some(0),
            LossModel::GilbertElliott {
                p_good_bad,
                loss_good,
                loss_bad,
                ..
            } => {
                let bad_reachable = *p_good_bad > 0.0;
                if *loss_good == 0.0 && (!bad_reachable || *loss_bad == 0.0) {
                    Some(0)
                } else {
                    None
                }
            }
            LossModel::Replay(v) => {
                if v.iter().all(|&l| l) {
                    return None;
                }
                // Rotate so the pattern starts right after a delivered packet: then no run
                // wraps and the longest run in the rotated pattern is the cyclic one.
                let start = v
                    .iter()
                    .position(|&l| !l)
                    .expect("some packet is delivered");
                let mut longest = 0u64;
                let mut run = 0u64;
                for i in 0..v.len() {
                    if v[(start + 1 + i) % v.len()] {
                        run += 1;
                        longest = longest.max(run);
                    } else {
                        run = 0;
                    }
                }
                Some(longest)
            }
        }
    }

    /// Whether the model is certain to lose every packet from some point on (a trace of
    /// 1s, p = 1, or a Gilbert–Elliott chain that ends in a state losing everything): no
    /// bound on consecutive losses can then be assumed.
    pub fn loses_forever(&self) -> bool {
        match self {
            LossModel::None => false,
            LossModel::Bernoulli { p } => *p >= 1.0,
            LossModel::GilbertElliott {
                p_good_bad,
                p_bad_good,
                loss_good,
                loss_bad,
            } => {
                let good_forever = *loss_good >= 1.0 && (*p_good_bad == 0.0 || *loss_bad >= 1.0);
                let bad_absorbing = *loss_bad >= 1.0 && *p_bad_good == 0.0 && *p_good_bad > 0.0;
                good_forever || bad_absorbing
            }
            LossModel::Replay(v) => v.iter().all(|&l| l),
        }
    }

    /// Whether the model never loses a packet.
    pub fn is_none(&self) -> bool {
        self.max_burst() == Some(0)
    }
}

/// A stream of loss decisions drawn from a model with a fixed seed.
#[derive(Debug, Clone)]
pub struct LossGenerator {
    model: LossModel,
    rng: ChaCha8Rng,
    bad: bool,
    next_index: usize,
}

impl LossGenerator {
    /// A generator for `model` on stream [`LOSS_STREAM`] of `seed`.
    pub fn new(model: LossModel, seed: u64) -> Self {
        Self::on_stream(model, seed, LOSS_STREAM)
    }

    /// A generator for `model` on ChaCha8 stream `stream` of `seed`.
    pub fn on_stream(model: LossModel, seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self {
            model,
            rng,
            bad: false,
            next_index: 0,
        }
    }

    /// Whether the next transmitted packet is lost.
    pub fn next_lost(&mut self) -> bool {
        match &self.model {
            LossModel::None => false,
            LossModel::Bernoulli { p } => self.rng.random::<f64>() < *p,
            LossModel::GilbertElliott {
                p_good_bad,
                p_bad_good,
                loss_good,
                loss_bad,
            } => {
                let p_loss = if self.bad { *loss_bad } else { *loss_good };
                let lost = self.rng.random::<f64>() < p_loss;
                let p_move = if self.bad { *p_bad_good } else { *p_good_bad };
                if self.rng.random::<f64>() < p_move {
                    self.bad = !self.bad;
                }
                lost
            }
            LossModel::Replay(v) => {
                let lost = v[self.next_index % v.len()];
                self.next_index += 1;
                lost
            }
        }
    }

    /// The model the decisions are drawn from.
    pub fn model(&self) -> &LossModel {
        &self.model
    }
}

/// Why a loss list cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LossListError {
    /// A line is neither 0 nor 1.
    #[error("line {line}: `{text}` is not 0 (delivered) or 1 (lost)")]
    NotZeroOrOne {
        /// 1-based line number.
        line: usize,
        /// The offending text, comment stripped.
        text: String,
    },
    /// The list is empty (only blanks and comments).
    #[error("the loss list is empty")]
    Empty,
}

/// Parses a loss list: one `0` (delivered) or `1` (lost) per line (or several separated by
/// whitespace or commas); blank lines and `#` comments ignored.
pub fn parse_loss_list(text: &str) -> Result<Vec<bool>, LossListError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("");
        for word in line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|w| !w.is_empty())
        {
            out.push(match word {
                "0" => false,
                "1" => true,
                _ => {
                    return Err(LossListError::NotZeroOrOne {
                        line: i + 1,
                        text: word.to_string(),
                    })
                }
            });
        }
    }
    if out.is_empty() {
        return Err(LossListError::Empty);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draw(model: LossModel, seed: u64, n: usize) -> Vec<bool> {
        let mut g = LossGenerator::new(model, seed);
        (0..n).map(|_| g.next_lost()).collect()
    }

    /// Lengths of the runs of consecutive losses.
    fn bursts(lost: &[bool]) -> Vec<u64> {
        let mut out = Vec::new();
        let mut run = 0;
        for &l in lost {
            if l {
                run += 1;
            } else if run > 0 {
                out.push(run);
                run = 0;
            }
        }
        out
    }

    #[test]
    fn bernoulli_loss_fractions_fall_in_the_binomial_interval_over_many_seeds() {
        // n = 20 000 draws per seed; the 99.9 % normal interval of the binomial is
        // p ± 3.29·sqrt(p(1−p)/n). Over 50 seeds at most one may fall outside (expected 0.05).
        let (p, n) = (0.1, 20_000usize);
        let half = 3.29 * (p * (1.0 - p) / n as f64).sqrt();
        let outside = (0..50)
            .filter(|&seed| {
                let lost = draw(LossModel::Bernoulli { p }, seed, n);
                let frac = lost.iter().filter(|&&l| l).count() as f64 / n as f64;
                (frac - p).abs() > half
            })
            .count();
        assert!(outside <= 1, "{outside} of 50 seeds outside p ± {half}");
    }

    #[test]
    fn gilbert_elliott_bursts_last_one_over_p_bad_good_on_average() {
        let model = LossModel::GilbertElliott {
            p_good_bad: 0.05,
            p_bad_good: 0.4,
            loss_good: 0.0,
            loss_bad: 1.0,
        };
        let b = bursts(&draw(model, 11, 400_000));
        let mean = b.iter().sum::<u64>() as f64 / b.len() as f64;
        // Geometric with mean 2.5 and sd sqrt(1−p)/p ≈ 1.94; with ~7000 bursts the mean's
        // standard error is ≈ 0.023: ±0.1 is more than 4 of them.
        assert!(b.len() > 5000, "{} bursts", b.len());
        assert!((mean - 2.5).abs() < 0.1, "mean burst {mean}");
        // The stationary loss fraction is p_gb / (p_gb + p_bg) = 0.05 / 0.45.
        let lost = draw(
            LossModel::GilbertElliott {
                p_good_bad: 0.05,
                p_bad_good: 0.4,
                loss_good: 0.0,
                loss_bad: 1.0,
            },
            12,
            400_000,
        );
        let frac = lost.iter().filter(|&&l| l).count() as f64 / lost.len() as f64;
        assert!((frac - 0.05 / 0.45).abs() < 0.005, "loss fraction {frac}");
    }

    #[test]
    fn a_trace_replays_exactly_and_cyclically() {
        let pattern = vec![false, false, true];
        let got = draw(LossModel::Replay(pattern.clone()), 99, 9);
        assert_eq!(got, [pattern.clone(), pattern.clone(), pattern].concat());
    }

    #[test]
    fn the_loss_stream_is_not_the_delay_stream() {
        // The first uniform draws of both streams of the same seed differ.
        let mut delay = ChaCha8Rng::seed_from_u64(5);
        let mut loss = ChaCha8Rng::seed_from_u64(5);
        loss.set_stream(LOSS_STREAM);
        let a: Vec<f64> = (0..4).map(|_| delay.random()).collect();
        let b: Vec<f64> = (0..4).map(|_| loss.random()).collect();
        assert_ne!(a, b);
    }

    #[test]
    fn the_longest_burst_of_a_model_is_known_when_it_is_bounded() {
        assert_eq!(LossModel::None.max_burst(), Some(0));
        assert_eq!(LossModel::Bernoulli { p: 0.0 }.max_burst(), Some(0));
        assert_eq!(LossModel::Bernoulli { p: 0.1 }.max_burst(), None);
        // 1 0 1 1 0 1 cyclic: the last 1 joins the first → run of 2 across the end... and
        // the middle run is 2 as well.
        let r = |v: &[u8]| LossModel::Replay(v.iter().map(|&x| x == 1).collect()).max_burst();
        assert_eq!(r(&[1, 0, 1, 1, 0, 1]), Some(2));
        assert_eq!(r(&[1, 1, 0, 0, 1]), Some(3));
        assert_eq!(r(&[0, 0, 0]), Some(0));
        assert_eq!(r(&[1, 1]), None);
    }

    #[test]
    fn models_that_lose_everything_are_known_as_such() {
        assert!(LossModel::Replay(vec![true]).loses_forever());
        assert!(!LossModel::Replay(vec![true, false]).loses_forever());
        assert!(LossModel::Bernoulli { p: 1.0 }.loses_forever());
        assert!(!LossModel::Bernoulli { p: 0.99 }.loses_forever());
        let ge = |p_good_bad, p_bad_good, loss_good, loss_bad| LossModel::GilbertElliott {
            p_good_bad,
            p_bad_good,
            loss_good,
            loss_bad,
        };
        assert!(ge(0.1, 0.0, 0.0, 1.0).loses_forever(), "bad is absorbing");
        assert!(
            ge(0.0, 0.5, 1.0, 0.0).loses_forever(),
            "good loses all, never leaves"
        );
        assert!(!ge(0.1, 0.4, 0.0, 1.0).loses_forever());
    }

    #[test]
    fn loss_lists_parse_zeros_and_ones_and_reject_anything_else() {
        assert_eq!(
            parse_loss_list("# recorded\n0\n1, 1\n\n0 # end\n").unwrap(),
            vec![false, true, true, false]
        );
        assert_eq!(
            parse_loss_list("0\n2\n"),
            Err(LossListError::NotZeroOrOne {
                line: 2,
                text: "2".into()
            })
        );
        assert_eq!(parse_loss_list("\n# none\n"), Err(LossListError::Empty));
    }
}
