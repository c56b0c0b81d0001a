//! GNSS outage schedules: when fixes are withheld, in `gins sim` (simulated receiver) and in
//! `gins replay` (recorded fixes scored against the withheld truth). One type for both, so an
//! experiment means the same thing on simulated and real data.
//!
//! A window withholds the fixes valid in (start, start + duration] — open at the start, closed
//! at the end, as the replay scoring defines it.
//!
//! Schedules, in configuration files (`[outages]` with `kind = …`) or on the command line
//! (`--outages SPEC`):
//!
//! | kind | SPEC | meaning |
//! |---|---|---|
//! | `none` | `none` | no outages |
//! | `windows` | `windows:100+10,200+30` (start+duration, s) | explicit windows |
//! | `periodic` | `periodic:start=100,every=90,for=30[,until=T]` | a window of `for` s every `every` s from `start`, each ending by `until` |
//! | `random` | `random:seed=7,every=120,min=10,max=60[,after=0]` | Poisson starts with mean gap `every` s after the previous end, durations uniform in [min, max], seeded |

use rand::SeedableRng;
use rand_distr::{Distribution, Exp, Uniform};
use rand_pcg::Pcg64Mcg;
use std::str::FromStr;

/// One outage: fixes valid in (start_s, start_s + duration_s] are withheld.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    /// Start (s, navigation time base).
    pub start_s: f64,
    /// Length (s).
    pub duration_s: f64,
}

impl Window {
    /// End (s).
    pub fn end_s(&self) -> f64 {
        self.start_s + self.duration_s
    }

    /// Whether a fix valid at `t_s` falls in (start, end].
    pub fn contains(&self, t_s: f64) -> bool {
        t_s > self.start_s && t_s <= self.end_s()
    }
}

/// An outage schedule (module docs).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum OutageSchedule {
    /// No outages.
    #[default]
    None,
    /// Explicit windows.
    Windows {
        /// The windows.
        windows: Vec<Window>,
    },
    /// A window every `period_s` from `first_start_s`.
    Periodic {
        /// Start of the first window (s).
        first_start_s: f64,
        /// Start-to-start period (s).
        period_s: f64,
        /// Window length (s).
        duration_s: f64,
        /// Windows must end by this time (s); unbounded if absent.
        #[serde(default)]
        until_s: Option<f64>,
    },
    /// Random windows.
    Random {
        /// Seed of the draw.
        seed: u64,
        /// Mean gap from one window's end to the next start (s).
        mean_gap_s: f64,
        /// Shortest window (s).
        min_duration_s: f64,
        /// Longest window (s).
        max_duration_s: f64,
        /// No window starts before this time (s).
        #[serde(default)]
        after_s: f64,
    },
}

/// Why a schedule is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScheduleError {
    /// The SPEC string could not be read.
    #[error("outage spec '{spec}': {why} (forms: none | windows:START+DUR,... | periodic:start=S,every=P,for=D[,until=T] | random:seed=N,every=G,min=A,max=B[,after=T])")]
    Spec {
        /// The input.
        spec: String,
        /// What is wrong.
        why: String,
    },
    /// A figure out of range.
    #[error("outage schedule: {0}")]
    Value(String),
}

impl OutageSchedule {
    /// Check the figures.
    pub fn validate(&self) -> Result<(), ScheduleError> {
        let bad = |why: String| Err(ScheduleError::Value(why));
        match self {
            OutageSchedule::None => Ok(()),
            OutageSchedule::Windows { windows } => {
                for w in windows {
                    if !(w.start_s.is_finite() && w.duration_s.is_finite() && w.duration_s > 0.0) {
                        return bad(format!("window {w:?} needs a finite start and a positive duration"));
                    }
                }
                Ok(())
            }
            OutageSchedule::Periodic { first_start_s, period_s, duration_s, until_s } => {
                if !(first_start_s.is_finite() && *duration_s > 0.0 && period_s.is_finite() && *period_s > *duration_s) {
                    return bad(format!("periodic needs a finite start and 0 < duration ({duration_s}) < period ({period_s})"));
                }
                if until_s.is_some_and(|u| !u.is_finite()) {
                    return bad("until must be finite".into());
                }
                Ok(())
            }
            OutageSchedule::Random { mean_gap_s, min_duration_s, max_duration_s, after_s, .. } => {
                let finite = mean_gap_s.is_finite() && max_duration_s.is_finite() && after_s.is_finite();
                if !(finite && *mean_gap_s > 0.0 && *min_duration_s > 0.0 && max_duration_s >= min_duration_s) {
                    return bad("random needs every > 0 and 0 < min ≤ max, all finite".into());
                }
                Ok(())
            }
        }
    }

    /// The windows that overlap [t_begin, t_end], in time order.
    pub fn windows(&self, t_begin_s: f64, t_end_s: f64) -> Vec<Window> {
        let overlaps = |w: &Window| w.end_s() > t_begin_s && w.start_s < t_end_s;
        let mut out: Vec<Window> = match self {
            OutageSchedule::None => Vec::new(),
            OutageSchedule::Windows { windows } => windows.iter().copied().filter(overlaps).collect(),
            OutageSchedule::Periodic { first_start_s, period_s, duration_s, until_s } => {
                let mut v = Vec::new();
                let k0 = ((t_begin_s - first_start_s - duration_s) / period_s).ceil().max(0.0) as u64;
                let mut k = k0;
                loop {
                    let w = Window { start_s: first_start_s + k as f64 * period_s, duration_s: *duration_s };
                    if w.start_s >= t_end_s || until_s.is_some_and(|u| w.end_s() > u) {
                        break;
                    }
                    if overlaps(&w) {
                        v.push(w);
                    }
                    k += 1;
                }
                v
            }
            OutageSchedule::Random { seed, mean_gap_s, min_duration_s, max_duration_s, after_s } => {
                let mut rng = Pcg64Mcg::seed_from_u64(*seed);
                let gap = Exp::new(1.0 / mean_gap_s).expect("validated: mean gap > 0");
                let length = Uniform::new_inclusive(*min_duration_s, *max_duration_s).expect("validated: min ≤ max");
                let mut v = Vec::new();
                let mut t = *after_s;
                loop {
                    let start_s = t + gap.sample(&mut rng);
                    if start_s >= t_end_s {
                        break;
                    }
                    let w = Window { start_s, duration_s: length.sample(&mut rng) };
                    if overlaps(&w) {
                        v.push(w);
                    }
                    t = w.end_s();
                }
                v
            }
        };
        out.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        out
    }
}

/// A materialized schedule, for asking "is this fix withheld?" in time order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OutageSet {
    windows: Vec<Window>,
}

impl OutageSet {
    /// The windows of `schedule` over [t_begin, t_end].
    pub fn new(schedule: &OutageSchedule, t_begin_s: f64, t_end_s: f64) -> Self {
        Self { windows: schedule.windows(t_begin_s, t_end_s) }
    }

    /// The window that withholds a fix valid at `t_s`, if any.
    pub fn window_at(&self, t_s: f64) -> Option<&Window> {
        let i = self.windows.partition_point(|w| w.end_s() < t_s);
        self.windows.get(i).filter(|w| w.contains(t_s))
    }

    /// Whether a fix valid at `t_s` is withheld.
    pub fn contains(&self, t_s: f64) -> bool {
        self.window_at(t_s).is_some()
    }

    /// All windows.
    pub fn windows(&self) -> &[Window] {
        &self.windows
    }
}

fn key_values(spec: &str, body: &str) -> Result<Vec<(String, f64)>, ScheduleError> {
    body.split(',')
        .map(|kv| {
            let (k, v) = kv.split_once('=').ok_or_else(|| ScheduleError::Spec { spec: spec.into(), why: format!("'{kv}' is not key=value") })?;
            let v: f64 = v.trim().parse().map_err(|_| ScheduleError::Spec { spec: spec.into(), why: format!("'{v}' is not a number") })?;
            Ok((k.trim().to_string(), v))
        })
        .collect()
}

impl FromStr for OutageSchedule {
    type Err = ScheduleError;

    fn from_str(spec: &str) -> Result<Self, ScheduleError> {
        let spec = spec.trim();
        let err = |why: &str| ScheduleError::Spec { spec: spec.into(), why: why.into() };
        let (kind, body) = spec.split_once(':').unwrap_or((spec, ""));
        let schedule = match kind {
            "none" if body.is_empty() => OutageSchedule::None,
            "windows" => {
                let windows = body
                    .split(',')
                    .map(|w| {
                        let (a, d) = w.split_once('+').ok_or_else(|| err("a window is START+DURATION"))?;
                        Ok(Window {
                            start_s: a.trim().parse().map_err(|_| err("window start is not a number"))?,
                            duration_s: d.trim().parse().map_err(|_| err("window duration is not a number"))?,
                        })
                    })
                    .collect::<Result<Vec<_>, ScheduleError>>()?;
                OutageSchedule::Windows { windows }
            }
            "periodic" | "random" => {
                let kv = key_values(spec, body)?;
                let get = |k: &str| kv.iter().find(|(key, _)| key == k).map(|(_, v)| *v);
                let need = |k: &str| get(k).ok_or_else(|| err(&format!("missing {k}=")));
                let allowed: &[&str] =
                    if kind == "periodic" { &["start", "every", "for", "until"] } else { &["seed", "every", "min", "max", "after"] };
                if let Some((k, _)) = kv.iter().find(|(k, _)| !allowed.contains(&k.as_str())) {
                    return Err(err(&format!("unknown key '{k}'")));
                }
                if kind == "periodic" {
                    OutageSchedule::Periodic {
                        first_start_s: need("start")?,
                        period_s: need("every")?,
                        duration_s: need("for")?,
                        until_s: get("until"),
                    }
                } else {
                    let seed = need("seed")?;
                    if !(seed >= 0.0 && seed.fract() == 0.0 && seed < 1.8e19) {
                        return Err(err("seed must be a whole number ≥ 0"));
                    }
                    OutageSchedule::Random {
                        seed: seed as u64,
                        mean_gap_s: need("every")?,
                        min_duration_s: need("min")?,
                        max_duration_s: need("max")?,
                        after_s: get("after").unwrap_or(0.0),
                    }
                }
            }
            _ => return Err(err("unknown kind")),
        };
        schedule.validate()?;
        Ok(schedule)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_are_open_at_the_start_and_closed_at_the_end() {
        let w = Window { start_s: 10.0, duration_s: 5.0 };
        assert!(!w.contains(10.0) && w.contains(10.001) && w.contains(15.0) && !w.contains(15.001));
    }

    #[test]
    fn periodic_schedule_matches_the_replay_definition() {
        // The drive's windows: L = 30 s from 243323.0 every 90 s, ending ≥ 1 s before the last epoch.
        let s: OutageSchedule = "periodic:start=243323,every=90,for=30,until=243808".parse().unwrap();
        let w = s.windows(243_000.0, 244_000.0);
        assert_eq!(w.len(), 6);
        assert_eq!(w[0].start_s, 243_323.0);
        assert_eq!(w[5].start_s, 243_323.0 + 450.0);
        assert!(w.iter().all(|w| w.end_s() <= 243_808.0));
        let set = OutageSet::new(&s, 243_000.0, 244_000.0);
        assert!(set.contains(243_340.0) && !set.contains(243_360.0) && !set.contains(243_323.0));
    }

    #[test]
    fn random_schedule_is_seeded_and_respects_its_bounds() {
        let s: OutageSchedule = "random:seed=7,every=120,min=10,max=60,after=30".parse().unwrap();
        let a = s.windows(0.0, 100_000.0);
        assert_eq!(a, s.windows(0.0, 100_000.0), "same seed, same windows");
        assert!(a.len() > 400 && a.len() < 700, "{} windows ≈ 100000 / (120 + 35)", a.len());
        assert!(a.iter().all(|w| (10.0..=60.0).contains(&w.duration_s) && w.start_s > 30.0));
        assert!(a.windows(2).all(|p| p[1].start_s >= p[0].end_s()), "no overlap");
        let other: OutageSchedule = "random:seed=8,every=120,min=10,max=60".parse().unwrap();
        assert_ne!(other.windows(0.0, 10_000.0), a[..other.windows(0.0, 10_000.0).len()].to_vec());
    }

    #[test]
    fn specs_parse_and_bad_specs_say_why() {
        assert_eq!("none".parse::<OutageSchedule>().unwrap(), OutageSchedule::None);
        let w: OutageSchedule = "windows:100+10, 200+30".parse().unwrap();
        assert_eq!(w.windows(0.0, 1e9).len(), 2);
        for bad in ["sometimes", "windows:100", "periodic:start=1,every=10", "periodic:start=1,every=10,for=20", "random:seed=1,every=5,min=9,max=3", "periodic:start=1,every=10,for=2,often=3"] {
            let e = bad.parse::<OutageSchedule>().unwrap_err();
            assert!(!e.to_string().is_empty(), "{bad}");
        }
        let toml_form = "kind = \"periodic\"\nfirst_start_s = 60\nperiod_s = 120\nduration_s = 30\n";
        let parsed: OutageSchedule = toml::from_str(toml_form).unwrap();
        assert!(matches!(parsed, OutageSchedule::Periodic { first_start_s: 60.0, .. }));
        assert!(toml::from_str::<OutageSchedule>("kind = \"periodic\"\nfirst_start_s = 60\nperiod = 120\n").is_err());
    }
}
