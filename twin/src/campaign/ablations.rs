//! The ablations of `twin run --ablations` as a built-in campaign: each a named variant of the
//! headline's config that changes one thing, written as the config keys it sets (the keys a
//! campaign file's axes set, applied by the same code), and expanded with the seeds into a
//! [`Plan`] whose cells are the headline (`.`, its runs in `seed-N/`) and `ablations/<name>`.

use super::{config_text, file_err, set_key, CampaignError, Plan, PlannedRun, PLAN_VERSION};
use crate::experiment::config::GENERATED;
use crate::experiment::Config;
use crate::explore::{GainKind, ScheduleKind};
use crate::map::ComponentChoice;
use crate::world::SensorPreset;

/// A variant: its name, what it changes in words, and the config keys it sets (dotted).
#[derive(Clone, Debug, PartialEq)]
pub struct Variant {
    pub name: String,
    pub description: String,
    pub keys: Vec<(String, toml::Value)>,
}

fn variant(name: &str, description: &str, keys: &[(&str, toml::Value)]) -> Variant {
    Variant {
        name: name.into(),
        description: description.into(),
        keys: keys.iter().map(|(k, v)| ((*k).to_string(), v.clone())).collect(),
    }
}

fn text(s: &str) -> toml::Value {
    toml::Value::String(s.into())
}

/// The ablations of `cfg`: each changes one thing of it (to the other value where there are
/// two), in the order reported.
pub fn ablations(cfg: &Config) -> Vec<Variant> {
    let carve = cfg.robot.sensor.fov.carve_no_return;
    let observable = cfg.planner.gain == GainKind::Observable;
    let authors = cfg.experiment.scheduler == ScheduleKind::Authors;
    let plain = cfg.map.components == ComponentChoice::Plain;
    let xtion = cfg.robot.sensor.preset() == Some(SensorPreset::Xtion);
    let (noise, dropout) = if xtion { SensorPreset::Ideal.values() } else { SensorPreset::Xtion.values() };
    let shared = cfg.experiment.shared_map;
    vec![
        variant(
            "carve",
            if carve {
                "rays with no return carve nothing (the authors' subscribed depth callback)"
            } else {
                "rays with no return carve free space to the range (the authors' other depth callback)"
            },
            &[("robot.sensor.fov.carve_no_return", toml::Value::Boolean(!carve))],
        ),
        variant(
            "gain",
            if observable {
                "the paper's gain (every cell a sweep would see)"
            } else {
                "the observable gain (each cell's information weighted by the chance, from the robot's own sweeps, that a sweep resolves it)"
            },
            &[("planner.gain", text(if observable { GainKind::Paper } else { GainKind::Observable }.name()))],
        ),
        variant(
            "scheduler",
            if authors {
                "tours drawn ∝ E_G without replacement (the paper's text)"
            } else {
                "the authors' schedule creator: the 24 slots of largest rand · E_G"
            },
            &[(
                "experiment.scheduler",
                text(if authors { ScheduleKind::Proportional } else { ScheduleKind::Authors }.name()),
            )],
        ),
        variant(
            "order0",
            "ST's model of order 0 (the mean: averaging without periods)",
            &[("map.order", toml::Value::Integer(0))],
        ),
        variant(
            "components",
            if plain { "components `significant`" } else { "components `plain` (the paper's order-k, no test)" },
            &[(
                "map.components",
                text(if plain { ComponentChoice::Significant } else { ComponentChoice::Plain }.name()),
            )],
        ),
        variant(
            "sensor",
            if xtion { "sensor `ideal`" } else { "sensor `xtion` (noise and dropouts)" },
            &[
                ("robot.sensor.noise_at_1m", toml::Value::Float(noise)),
                ("robot.sensor.dropout", toml::Value::Float(dropout)),
            ],
        ),
        variant(
            "life",
            "the generated office life instead of the real week",
            &[("experiment.activity", text(GENERATED))],
        ),
        variant(
            "shared-map",
            if shared { "a map each" } else { "one map fed by both strategies' tours" },
            &[("experiment.shared_map", toml::Value::Boolean(!shared))],
        ),
    ]
}

/// The folder of a variant's cell: the headline's is the study's own.
pub fn cell_folder(name: &str) -> String {
    if name.is_empty() {
        ".".into()
    } else {
        format!("ablations/{name}")
    }
}

impl Plan {
    /// The plan of a study: the headline `base` (the cell `.`) and each of `variants` (the cell
    /// `ablations/<name>`), each over `seeds`, its runs' configs made by setting the variant's
    /// keys on the base's and checked as a config file is; `name` names it in errors.
    pub fn of_variants(
        name: &str,
        base: &Config,
        variants: &[Variant],
        seeds: &[u64],
        logs: &str,
    ) -> Result<Plan, CampaignError> {
        let table = toml::Table::try_from(base).map_err(|e| file_err(name, e.to_string()))?;
        let headline = Variant { name: String::new(), description: String::new(), keys: Vec::new() };
        let mut runs = Vec::new();
        for v in std::iter::once(&headline).chain(variants) {
            let cell = cell_folder(&v.name);
            let bad = |reason: String| CampaignError::Axis { file: name.into(), key: v.name.clone(), reason };
            let mut t = table.clone();
            for (k, value) in &v.keys {
                set_key(&mut t, k, value.clone()).map_err(|e| bad(format!("key `{k}`: {e}")))?;
            }
            for &seed in seeds {
                let mut s = t.clone();
                set_key(&mut s, "experiment.seed", toml::Value::Integer(seed as i64))
                    .map_err(|e| bad(e.to_string()))?;
                let text = toml::to_string(&s).map_err(|e| bad(e.to_string()))?;
                let cfg = Config::parse(&text, name).map_err(|e| bad(e.to_string()))?;
                runs.push(PlannedRun {
                    index: runs.len(),
                    folder: if v.name.is_empty() { format!("seed-{seed}") } else { format!("{cell}/seed-{seed}") },
                    cell: cell.clone(),
                    seed,
                    values: Vec::new(),
                    config: config_text(&cfg),
                });
            }
        }
        Ok(Plan {
            version: PLAN_VERSION,
            name: name.into(),
            source: String::new(),
            logs: logs.into(),
            axes: Vec::new(),
            seeds: seeds.to_vec(),
            runs,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_ablation_changes_what_it_says_and_nothing_else() {
        let base = Config::default();
        let vs = ablations(&base);
        let plan = Plan::of_variants("study", &base, &vs, &[3, 4], "none").unwrap();
        assert_eq!(plan.runs.len(), 2 * (vs.len() + 1));
        let parse = |r: &PlannedRun| Config::parse(&r.config, "run").unwrap();
        let headline = parse(&plan.runs[0]);
        assert_eq!((plan.runs[0].folder.as_str(), headline.experiment.seed), ("seed-3", 3));
        let mut same = headline.clone();
        same.experiment.seed = base.experiment.seed;
        assert_eq!(same, base);
        let of = |name: &str| parse(plan.runs.iter().find(|r| r.cell == format!("ablations/{name}")).unwrap());
        let changed = |mut c: Config, f: &dyn Fn(&mut Config)| {
            f(&mut c);
            c
        };
        assert_eq!(of("order0"), changed(headline.clone(), &|c| c.map.order = 0));
        assert_eq!(of("gain"), changed(headline.clone(), &|c| c.planner.gain = GainKind::Observable));
        assert_eq!(of("carve"), changed(headline.clone(), &|c| c.robot.sensor.fov.carve_no_return = true));
        assert_eq!(of("sensor"), changed(headline.clone(), &|c| c.robot.sensor.apply_preset(SensorPreset::Xtion)));
        assert_eq!(of("sensor").robot.sensor.preset(), Some(SensorPreset::Xtion));
        assert_eq!(of("shared-map"), changed(headline.clone(), &|c| c.experiment.shared_map = true));
        assert_eq!(of("scheduler"), changed(headline.clone(), &|c| c.experiment.scheduler = ScheduleKind::Authors));
        assert_eq!(of("components"), changed(headline.clone(), &|c| c.map.components = ComponentChoice::Plain));
        assert_eq!(of("life").activity_name(), GENERATED);
        // From the other side, each goes back.
        let back = ablations(&of("sensor"));
        assert_eq!(back.iter().find(|v| v.name == "sensor").unwrap().description, "sensor `ideal`");
    }
}
