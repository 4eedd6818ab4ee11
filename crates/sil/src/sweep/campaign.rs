//! A campaign file: a base scenario, fixed changes to it (`[set]`), distributions over its keys
//! (`[[vary]]`), a sample count, a seed and pass criteria. Sample `i` is a pure function of the
//! campaign and `i` ([`Campaign::sample`]): the draws come from a ChaCha8 stream seeded with
//! `seed` at stream `i`, in the order of the `[[vary]]` entries.
//!
//! Loading checks every entry before anything runs: each distribution's bounds (every choice,
//! both ends of a range) are written into the base scenario, one at a time with the other keys at
//! their centres, and validated by the scenario validator; a bound that is refused for its own
//! sake (unknown key, wrong type, out of range, non-finite) refuses the campaign with the file,
//! the entry's key and the validator's reason. A refusal of kind `invalid` (an inconsistency
//! between keys, such as two fault onsets out of order) is left to the samples: such a sample is
//! recorded as invalid, with its reason, and the campaign goes on.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use scenario::{Problem, Scenario, ScenarioError};
use serde::Deserialize;
use sha2::{Digest, Sha256};
use std::path::Path;
use toml::{Table, Value};

/// The base scenario named `paper` (the embedded `scenarios/paper.toml`).
pub const EMBEDDED_PAPER: &str = "paper";

/// Largest sample count accepted.
pub const MAX_SAMPLES: u64 = 1_000_000_000;

/// Columns of the table that a `[[vary]]` name may not take.
const RESERVED: &[&str] = &["sample", "valid", "invalid_reason"];

/// How many standard deviations a normal distribution reaches without explicit bounds.
const NORMAL_DEFAULT_SIGMAS: f64 = 4.0;

/// Why a campaign was refused: the file, the key and the reason, like a scenario error.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// The file could not be read.
    #[error("{origin}: cannot read the campaign file: {source}")]
    Read {
        /// The path.
        origin: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A key of the campaign is wrong.
    #[error("{origin}: key `{key}`: {reason}")]
    Key {
        /// The campaign file.
        origin: String,
        /// The campaign key (`vary[2].uniform`, `samples`, ...).
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// The base scenario was refused.
    #[error("{origin}: base scenario refused: {source}")]
    Base {
        /// The campaign file.
        origin: String,
        /// The scenario's own error (its file, key and reason).
        #[source]
        source: Box<ScenarioError>,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCampaign {
    name: String,
    description: Option<String>,
    scenario: String,
    samples: u64,
    seed: u64,
    set: Option<Table>,
    vary: Option<Vec<RawVary>>,
    criteria: Option<Vec<Value>>,
    worst: Option<RawWorst>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVary {
    key: String,
    name: Option<String>,
    uniform: Option<[f64; 2]>,
    log_uniform: Option<[f64; 2]>,
    normal: Option<RawNormal>,
    choice: Option<Vec<Value>>,
    integer: Option<[i64; 2]>,
    scale: Option<f64>,
    when: Option<Table>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNormal {
    mean: f64,
    std: f64,
    min: Option<f64>,
    max: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWorst {
    metric: Option<String>,
    count: Option<usize>,
}

/// A distribution over one key.
#[derive(Debug, Clone, PartialEq)]
pub enum Dist {
    /// Uniform on [lo, hi).
    Uniform(f64, f64),
    /// log x uniform on [ln lo, ln hi).
    LogUniform(f64, f64),
    /// Normal(mean, std) truncated to [min, max] (redrawn outside).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        std: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// One of these values, equally likely.
    Choice(Vec<Value>),
    /// An integer on [lo, hi], each equally likely (a noise seed per sample, a motor number).
    Integer(i64, i64),
}

/// A drawn value, as the table records it.
#[derive(Debug, Clone, PartialEq)]
pub enum Drawn {
    /// A number (the draw before `scale`).
    Number(f64),
    /// A string choice.
    Text(String),
}

impl Drawn {
    fn of_value(v: &Value) -> Option<Drawn> {
        match v {
            Value::Float(x) => Some(Drawn::Number(*x)),
            Value::Integer(i) => Some(Drawn::Number(*i as f64)),
            Value::String(s) => Some(Drawn::Text(s.clone())),
            Value::Boolean(b) => Some(Drawn::Text(b.to_string())),
            _ => None,
        }
    }
}

impl std::fmt::Display for Drawn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Drawn::Number(x) => write!(f, "{x}"),
            Drawn::Text(s) => write!(f, "{s:?}"),
        }
    }
}

/// One `[[vary]]` entry.
#[derive(Debug, Clone, PartialEq)]
pub struct Vary {
    /// Dotted scenario key written.
    pub key: String,
    /// Column of the table (`name`, default the key).
    pub column: String,
    /// The distribution.
    pub dist: Dist,
    /// Factor applied to a numeric draw when it is written (the table keeps the draw).
    pub scale: f64,
    /// Conditions on earlier entries' keys: the entry applies only when each holds.
    pub when: Vec<(String, Value)>,
}

impl Vary {
    /// Draws this entry's value from `rng`.
    fn draw(&self, rng: &mut ChaCha8Rng) -> Value {
        match &self.dist {
            Dist::Uniform(lo, hi) => Value::Float(lo + (hi - lo) * rng.random::<f64>()),
            Dist::LogUniform(lo, hi) => {
                let (a, b) = (lo.ln(), hi.ln());
                Value::Float((a + (b - a) * rng.random::<f64>()).exp().clamp(*lo, *hi))
            }
            Dist::Normal {
                mean,
                std,
                min,
                max,
            } => loop {
                let z: f64 = StandardNormal.sample(rng);
                let x = mean + std * z;
                if (*min..=*max).contains(&x) {
                    break Value::Float(x);
                }
            },
            Dist::Choice(values) => values[rng.random_range(0..values.len())].clone(),
            Dist::Integer(lo, hi) => Value::Integer(rng.random_range(*lo..=*hi)),
        }
    }

    /// The values probed at load: every choice, or both ends of a range.
    fn bounds(&self) -> Vec<Value> {
        match &self.dist {
            Dist::Uniform(lo, hi) | Dist::LogUniform(lo, hi) => {
                vec![Value::Float(*lo), Value::Float(*hi)]
            }
            Dist::Normal { min, max, .. } => vec![Value::Float(*min), Value::Float(*max)],
            Dist::Choice(v) => v.clone(),
            Dist::Integer(lo, hi) => vec![Value::Integer(*lo), Value::Integer(*hi)],
        }
    }

    /// The value the other entries take while one is probed.
    fn centre(&self) -> Value {
        match &self.dist {
            Dist::Uniform(lo, hi) => Value::Float(0.5 * (lo + hi)),
            Dist::LogUniform(lo, hi) => Value::Float((lo * hi).sqrt()),
            Dist::Normal { mean, .. } => Value::Float(*mean),
            Dist::Choice(v) => v[0].clone(),
            Dist::Integer(lo, hi) => Value::Integer(lo + (hi - lo) / 2),
        }
    }

    /// The value written into the scenario for a draw (numbers times `scale`).
    fn written(&self, drawn: &Value) -> Value {
        match drawn {
            Value::Float(x) => Value::Float(x * self.scale),
            Value::Integer(i) if self.scale != 1.0 => Value::Float(*i as f64 * self.scale),
            other => other.clone(),
        }
    }
}

/// The recorded values of a sample and its scenario table.
type DrawnTable = (Vec<Option<Drawn>>, Table);

/// A loaded, checked campaign.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// The campaign file (for messages).
    pub origin: String,
    /// `name`.
    pub name: String,
    /// `description`.
    pub description: String,
    /// Number of samples.
    pub samples: u64,
    /// Seed of every sample's stream.
    pub seed: u64,
    /// The entries, in draw order.
    pub vary: Vec<Vary>,
    /// Distinct table columns of the sampled values, in first-seen order.
    pub columns: Vec<String>,
    /// The base scenario with `[set]` and the campaign criteria applied.
    base: Table,
    /// The campaign file's text and the base scenario's (kept so that `sweep merge` can
    /// rebuild the campaign from a shard).
    pub text: String,
    /// The base scenario's text.
    pub base_text: String,
    /// The base scenario's origin.
    pub base_origin: String,
    /// SHA-256 (hex) of the campaign text, the base scenario text and the tool version: shards
    /// of one campaign carry the same hash.
    pub hash: String,
    /// Metric (a table column) ranking the worst samples, and how many are kept.
    pub worst_metric: String,
    /// How many worst samples summary.json lists.
    pub worst_count: usize,
}

/// Sample `i` of a campaign: the drawn values (per entry, `None` when its `when` did not hold)
/// and the scenario table to validate and fly.
#[derive(Debug, Clone)]
pub struct SampledScenario {
    /// Sample index.
    pub index: u64,
    /// One value per [`Campaign::columns`] (`None`: no entry of that column applied).
    pub values: Vec<Option<Drawn>>,
    /// The scenario table.
    pub table: Table,
}

impl Campaign {
    /// Reads and checks the campaign file at `path` (a relative `scenario` path is taken from
    /// the campaign file's directory).
    pub fn load(path: &Path) -> Result<Campaign, CampaignError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CampaignError::Read {
            origin: origin.clone(),
            source,
        })?;
        let raw = parse_raw(&text, &origin)?;
        let (base_text, base_origin) = if raw.scenario == EMBEDDED_PAPER {
            (
                scenario::PAPER_TOML.to_owned(),
                scenario::EMBEDDED_PAPER_ORIGIN.to_owned(),
            )
        } else {
            let p = path.parent().unwrap_or(Path::new(".")).join(&raw.scenario);
            let t = std::fs::read_to_string(&p).map_err(|e| CampaignError::Key {
                origin: origin.clone(),
                key: "scenario".into(),
                reason: format!(
                    "cannot read the base scenario {} (`\"paper\"` names the embedded one): {e}",
                    p.display()
                ),
            })?;
            (t, p.display().to_string())
        };
        Self::from_texts(&text, &origin, &base_text, &base_origin)
    }

    /// Builds a campaign from its text and its base scenario's text (what a shard stores).
    pub fn from_texts(
        text: &str,
        origin: &str,
        base_text: &str,
        base_origin: &str,
    ) -> Result<Campaign, CampaignError> {
        let raw = parse_raw(text, origin)?;
        let key_err = |key: &str, reason: String| CampaignError::Key {
            origin: origin.to_owned(),
            key: key.to_owned(),
            reason,
        };
        if raw.name.trim().is_empty() {
            return Err(key_err("name", "must not be empty".into()));
        }
        if !(1..=MAX_SAMPLES).contains(&raw.samples) {
            return Err(key_err(
                "samples",
                format!(
                    "out of range: must be 1 ..= {MAX_SAMPLES}, got {}",
                    raw.samples
                ),
            ));
        }
        // The base must itself be a valid scenario: its errors are the scenario's own.
        Scenario::from_toml_str(base_text, base_origin).map_err(|source| CampaignError::Base {
            origin: origin.to_owned(),
            source: Box::new(source),
        })?;
        let mut base: Table = base_text.parse().map_err(|e: toml::de::Error| {
            key_err(
                "scenario",
                format!("base scenario is not TOML: {}", e.message()),
            )
        })?;
        if let Some(set) = &raw.set {
            let mut flat = Vec::new();
            flatten("", set, &mut flat);
            for (k, v) in flat {
                scenario::set_key(&mut base, &k, v)
                    .map_err(|e| key_err(&format!("set.\"{k}\""), e.reason))?;
            }
        }
        if let Some(criteria) = &raw.criteria {
            base.insert("criteria".into(), Value::Array(criteria.clone()));
        }

        let mut vary = Vec::new();
        let mut columns: Vec<String> = Vec::new();
        for (j, v) in raw.vary.unwrap_or_default().into_iter().enumerate() {
            let here = format!("vary[{j}]");
            let entry = check_vary(&here, v, &vary, &key_err)?;
            if RESERVED.contains(&entry.column.as_str())
                || crate::batch::LAWS
                    .iter()
                    .any(|l| entry.column.starts_with(&format!("{}.", l.name())))
            {
                return Err(key_err(
                    &format!("{here}.name"),
                    format!("`{}` is a column of the table already", entry.column),
                ));
            }
            if let Some(prev) = vary.iter().find(|p: &&Vary| p.column == entry.column) {
                // A shared column is only meaningful for entries that never apply together.
                let exclusive = entry
                    .when
                    .iter()
                    .any(|(k, val)| prev.when.iter().any(|(pk, pval)| pk == k && pval != val));
                if !exclusive {
                    return Err(key_err(
                        &format!("{here}.name"),
                        format!(
                            "column `{}` is taken by an entry that can apply in the same sample (share a column only between entries whose `when` differ on one key)",
                            entry.column
                        ),
                    ));
                }
            } else {
                columns.push(entry.column.clone());
            }
            vary.push(entry);
        }

        let worst = raw.worst.unwrap_or(RawWorst {
            metric: None,
            count: None,
        });
        let worst_metric = worst
            .metric
            .unwrap_or_else(|| "dobc.tracking.post_fault.h_m.max_abs".to_owned());
        let known_metric = crate::batch::LAWS.iter().any(|l| {
            worst_metric
                .strip_prefix(&format!("{}.", l.name()))
                .is_some_and(|m| scenario::METRIC_PATHS.contains(&m))
        });
        if !known_metric {
            return Err(key_err(
                "worst.metric",
                format!(
                    "`{worst_metric}` is not a metric column: `dobc.` or `backstepping.` then a metric path of docs/scenarios.md"
                ),
            ));
        }
        let mut hasher = Sha256::new();
        for part in [text, base_text, env!("CARGO_PKG_VERSION")] {
            hasher.update((part.len() as u64).to_le_bytes());
            hasher.update(part.as_bytes());
        }
        let hash = hasher
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        let campaign = Campaign {
            origin: origin.to_owned(),
            name: raw.name.trim().to_owned(),
            description: raw.description.unwrap_or_default(),
            samples: raw.samples,
            seed: raw.seed,
            vary,
            columns,
            base,
            text: text.to_owned(),
            base_text: base_text.to_owned(),
            base_origin: base_origin.to_owned(),
            hash,
            worst_metric,
            worst_count: worst.count.unwrap_or(5),
        };
        campaign.probe()?;
        Ok(campaign)
    }

    /// Validates every entry's bounds through the scenario validator (see the module doc).
    fn probe(&self) -> Result<(), CampaignError> {
        let centre: Vec<Value> = self.vary.iter().map(Vary::centre).collect();
        let check = |values: &[Value], what: String, j: Option<usize>| {
            let table = match self.table_of(values, u64::MAX) {
                Ok((_, t)) => t,
                Err((p, e)) => {
                    return Err(CampaignError::Key {
                        origin: self.origin.clone(),
                        key: format!("vary[{p}] ({})", self.vary[p].key),
                        reason: e.reason,
                    });
                }
            };
            match Scenario::from_table(&table, "probe") {
                Ok(_) => Ok(()),
                Err(e) if e.problem() == Some(Problem::Invalid) => Ok(()),
                Err(e) => Err(CampaignError::Key {
                    origin: self.origin.clone(),
                    // At the centres, the entry whose key the validator names, if one is.
                    key: j
                        .or_else(|| {
                            self.vary
                                .iter()
                                .position(|v| Some(v.key.as_str()) == e.key())
                        })
                        .map_or("vary".to_owned(), |j| {
                            format!("vary[{j}] ({})", self.vary[j].key)
                        }),
                    reason: format!("{what} the scenario is refused: {}", strip_origin(&e)),
                }),
            }
        };
        check(&centre, "with every sampled key at its centre".into(), None)?;
        for (j, entry) in self.vary.iter().enumerate() {
            for b in entry.bounds() {
                let mut values = centre.clone();
                // Make entry j apply: its conditions' keys take the values they ask for.
                for (k, want) in &entry.when {
                    if let Some(p) = self.vary[..j].iter().position(|p| &p.key == k) {
                        values[p] = want.clone();
                    }
                }
                values[j] = b.clone();
                check(
                    &values,
                    format!("with `{}` = {} (a bound of its distribution)", entry.key, b),
                    Some(j),
                )?;
            }
        }
        Ok(())
    }

    /// The scenario table and recorded values for one draw per entry.
    fn table_of(
        &self,
        draws: &[Value],
        index: u64,
    ) -> Result<DrawnTable, (usize, scenario::OverrideError)> {
        let mut table = self.base.clone();
        let mut applied: Vec<(String, Value)> = Vec::new();
        let mut written: Vec<String> = Vec::new();
        let mut values = vec![None; self.columns.len()];
        for (j, (entry, drawn)) in self.vary.iter().zip(draws).enumerate() {
            let applies = entry
                .when
                .iter()
                .all(|(k, want)| applied.iter().any(|(ak, av)| ak == k && av == want));
            if !applies {
                continue;
            }
            let value = entry.written(drawn);
            written.push(format!("{} = {value}", entry.key));
            scenario::set_key(&mut table, &entry.key, value).map_err(|e| (j, e))?;
            applied.push((entry.key.clone(), drawn.clone()));
            if let Some(c) = self.columns.iter().position(|c| c == &entry.column) {
                values[c] = Drawn::of_value(drawn);
            }
        }
        if index != u64::MAX {
            table.insert(
                "name".into(),
                Value::String(format!("{}-{index}", self.name)),
            );
            table.insert(
                "description".into(),
                Value::String(format!(
                    "Sample {index} of campaign `{}` ({}): {}",
                    self.name,
                    self.origin,
                    written.join(", ")
                )),
            );
        }
        Ok((values, table))
    }

    /// Sample `index`: a pure function of the campaign and `index`. An error is a key path
    /// that does not fit the table (shapes were probed at load, so only combinations of
    /// entries reach it); the sample is then invalid.
    pub fn sample(&self, index: u64) -> Result<SampledScenario, String> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(index);
        let draws: Vec<Value> = self.vary.iter().map(|v| v.draw(&mut rng)).collect();
        let (values, table) = self
            .table_of(&draws, index)
            .map_err(|(j, e)| format!("vary[{j}] ({}): {}", self.vary[j].key, e.reason))?;
        Ok(SampledScenario {
            index,
            values,
            table,
        })
    }

    /// The origin string a sample's scenario errors carry.
    pub fn sample_origin(&self, index: u64) -> String {
        format!("{} sample {index}", self.origin)
    }
}

fn parse_raw(text: &str, origin: &str) -> Result<RawCampaign, CampaignError> {
    toml::from_str(text).map_err(|e: toml::de::Error| {
        let location = e
            .span()
            .map(|s| scenario::Location::of_offset(text, s.start).to_string())
            .unwrap_or_default();
        CampaignError::Key {
            origin: origin.to_owned(),
            key: "(document)".into(),
            reason: format!("{} ({location})", e.message().trim()),
        }
    })
}

/// `[set]` keys as dotted paths: tables merge key by key, anything else is set whole.
fn flatten(prefix: &str, t: &Table, out: &mut Vec<(String, Value)>) {
    for (k, v) in t {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            Value::Table(inner) => flatten(&path, inner, out),
            other => out.push((path, other.clone())),
        }
    }
}

fn strip_origin(e: &ScenarioError) -> String {
    let s = e.to_string();
    s.strip_prefix(&format!("{}: ", e.origin()))
        .map(str::to_owned)
        .unwrap_or(s)
        // Line numbers would point into the generated text, not into any file.
        .split(" (line ")
        .next()
        .unwrap_or_default()
        .to_owned()
}

fn check_vary(
    here: &str,
    v: RawVary,
    earlier: &[Vary],
    key_err: &dyn Fn(&str, String) -> CampaignError,
) -> Result<Vary, CampaignError> {
    let finite = |what: &str, xs: &[f64]| {
        if xs.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(key_err(
                &format!("{here}.{what}"),
                format!("non-finite: expected finite numbers, got {xs:?}"),
            ))
        }
    };
    let given = [
        v.uniform.is_some(),
        v.log_uniform.is_some(),
        v.normal.is_some(),
        v.choice.is_some(),
        v.integer.is_some(),
    ];
    if given.iter().filter(|g| **g).count() != 1 {
        return Err(key_err(
            here,
            "give exactly one distribution: `uniform`, `log_uniform`, `normal`, `choice` or `integer`"
                .into(),
        ));
    }
    let dist = if let Some([lo, hi]) = v.uniform {
        finite("uniform", &[lo, hi])?;
        if lo >= hi {
            return Err(key_err(
                &format!("{here}.uniform"),
                format!("out of range: expected [lo, hi] with lo < hi, got [{lo}, {hi}]"),
            ));
        }
        Dist::Uniform(lo, hi)
    } else if let Some([lo, hi]) = v.log_uniform {
        finite("log_uniform", &[lo, hi])?;
        if !(lo > 0.0 && lo < hi) {
            return Err(key_err(
                &format!("{here}.log_uniform"),
                format!("out of range: expected [lo, hi] with 0 < lo < hi, got [{lo}, {hi}]"),
            ));
        }
        Dist::LogUniform(lo, hi)
    } else if let Some(n) = v.normal {
        let min = n.min.unwrap_or(n.mean - NORMAL_DEFAULT_SIGMAS * n.std);
        let max = n.max.unwrap_or(n.mean + NORMAL_DEFAULT_SIGMAS * n.std);
        finite("normal", &[n.mean, n.std, min, max])?;
        if n.std <= 0.0 || min >= max || n.mean < min || n.mean > max {
            return Err(key_err(
                &format!("{here}.normal"),
                format!(
                    "out of range: expected std > 0 and min ≤ mean ≤ max with min < max, got mean {}, std {}, min {min}, max {max}",
                    n.mean, n.std
                ),
            ));
        }
        Dist::Normal {
            mean: n.mean,
            std: n.std,
            min,
            max,
        }
    } else if let Some([lo, hi]) = v.integer {
        // The table records draws as f64: beyond 2^53 two integers would share a number.
        const EXACT: i64 = 1 << 53;
        if lo > hi || lo < -EXACT || hi > EXACT {
            return Err(key_err(
                &format!("{here}.integer"),
                format!(
                    "out of range: expected [lo, hi] with lo ≤ hi, both within ±2^53, got [{lo}, {hi}]"
                ),
            ));
        }
        if v.scale.is_some() {
            return Err(key_err(
                &format!("{here}.scale"),
                "an `integer` draw is written as drawn: use `uniform` for a scaled number".into(),
            ));
        }
        Dist::Integer(lo, hi)
    } else {
        let values = v.choice.unwrap_or_default();
        if values.is_empty() {
            return Err(key_err(
                &format!("{here}.choice"),
                "must list at least one value".into(),
            ));
        }
        let numeric = |x: &Value| matches!(x, Value::Integer(_) | Value::Float(_));
        let all_num = values.iter().all(numeric);
        let all_str = values.iter().all(|x| matches!(x, Value::String(_)));
        let all_bool = values.iter().all(|x| matches!(x, Value::Boolean(_)));
        if !(all_num || all_str || all_bool) {
            return Err(key_err(
                &format!("{here}.choice"),
                "wrong type: the choices must all be numbers, all strings or all booleans".into(),
            ));
        }
        if let Some(bad) = values
            .iter()
            .find(|x| matches!(x, Value::Float(f) if !f.is_finite()))
        {
            return Err(key_err(
                &format!("{here}.choice"),
                format!("non-finite: got {bad}"),
            ));
        }
        Dist::Choice(values)
    };
    let scale = v.scale.unwrap_or(1.0);
    if v.scale.is_some() {
        let numeric_dist = match &dist {
            Dist::Choice(values) => values
                .iter()
                .all(|x| matches!(x, Value::Integer(_) | Value::Float(_))),
            _ => true,
        };
        if !scale.is_finite() || scale == 0.0 || !numeric_dist {
            return Err(key_err(
                &format!("{here}.scale"),
                format!("must be a finite non-zero number on a numeric distribution, got {scale}"),
            ));
        }
    }
    let mut when = Vec::new();
    for (k, want) in v.when.unwrap_or_default() {
        if !earlier.iter().any(|e| e.key == k) {
            return Err(key_err(
                &format!("{here}.when"),
                format!("`{k}` is not the key of an earlier [[vary]] entry"),
            ));
        }
        when.push((k, want));
    }
    let column = v.name.unwrap_or_else(|| v.key.clone());
    if column.is_empty() {
        return Err(key_err(&format!("{here}.name"), "must not be empty".into()));
    }
    Ok(Vary {
        key: v.key,
        column,
        dist,
        scale,
        when,
    })
}
