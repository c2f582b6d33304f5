//! The report's files as a reader opens them: every CSV's header as wide as its rows, every
//! Markdown table well formed, and the claims table saying what `summary.json` says (one run,
//! and a set of two seeds with an ablation).

use super::*;
use crate::experiment::{aggregate, run_experiment, Config};
use crate::world::World;
use events::sink::NullSink;

/// The unit tests' small office (`experiment::tests::small`), two days, seed `seed`.
fn small(seed: u64) -> Config {
    let mut c = crate::experiment::tests::small();
    c.experiment.seed = seed;
    c.experiment.days = 2;
    c
}

fn results(c: &Config) -> Vec<StrategyResult> {
    let world = World::new(c.world_file().unwrap());
    let activity = c.activity(&world).unwrap();
    run_experiment(c, &world, &activity, &[Strategy::St, Strategy::So], |_, _| {}, &mut NullSink).unwrap()
}

/// The cells of a Markdown table row (`| a | b |`), `\|` not splitting.
fn cells(row: &str) -> Vec<String> {
    let inner =
        row.trim().strip_prefix('|').and_then(|r| r.strip_suffix('|')).unwrap_or_else(|| panic!("not a row: {row}"));
    let mut out = vec![String::new()];
    let mut chars = inner.chars().peekable();
    while let Some(ch) = chars.next() {
        match ch {
            '\\' if chars.peek() == Some(&'|') => out.last_mut().unwrap().push(chars.next().unwrap()),
            '|' => out.push(String::new()),
            c => out.last_mut().unwrap().push(c),
        }
    }
    out.into_iter().map(|c| c.trim().to_string()).collect()
}

/// Every table of `md` (runs of lines starting with `|`): a header, a separator of as many
/// `---` cells (alignment colons allowed), rows as wide; the tables, as rows of cells.
fn tables(md: &str) -> Vec<Vec<Vec<String>>> {
    let mut out = Vec::new();
    let lines: Vec<&str> = md.lines().collect();
    let mut i = 0;
    while i < lines.len() {
        if !lines[i].starts_with('|') {
            i += 1;
            continue;
        }
        let start = i;
        while i < lines.len() && lines[i].starts_with('|') {
            i += 1;
        }
        let rows: Vec<Vec<String>> = lines[start..i].iter().map(|l| cells(l)).collect();
        assert!(rows.len() >= 2, "a table without its separator at line {}:\n{}", start + 1, lines[start]);
        let width = rows[0].len();
        assert!(
            rows[1].iter().all(|c| !c.is_empty() && c.trim_matches(':').chars().all(|ch| ch == '-') && c.contains('-')),
            "line {}: not a separator row: {}",
            start + 2,
            lines[start + 1]
        );
        assert!(start == 0 || lines[start - 1].trim().is_empty(), "line {}: a table right after text", start + 1);
        for (k, r) in rows.iter().enumerate() {
            assert_eq!(
                r.len(),
                width,
                "line {}: {} cells where the header has {width}:\n{}",
                start + k + 1,
                r.len(),
                lines[start + k]
            );
        }
        out.push(rows);
    }
    out
}

fn csv_is_rectangular(name: &str, csv: &str) {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap_or_else(|| panic!("{name}: empty")).split(',').collect();
    assert!(header.iter().all(|h| !h.is_empty()), "{name}: an unnamed column: {header:?}");
    let mut n = 0;
    for (k, row) in lines.enumerate() {
        assert_eq!(row.split(',').count(), header.len(), "{name} row {}: {row}", k + 2);
        n += 1;
    }
    assert!(n > 0, "{name}: no rows");
}

/// The claims table's rows (id, verdict), in order.
fn claims_rows(table: &[Vec<String>]) -> Vec<(String, String)> {
    table[2..]
        .iter()
        .map(|r| {
            let id = r[0].split('`').nth(1).unwrap_or_else(|| panic!("no claim id in {:?}", r[0])).to_string();
            (id, r[4].trim_matches('*').to_string())
        })
        .collect()
}

fn claims_of_json(v: &serde_json::Value) -> Vec<(String, String)> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let verdict: aggregate::Verdict = serde_json::from_value(c["verdict"].clone()).unwrap();
            (c["id"].as_str().unwrap().to_string(), verdict.to_string())
        })
        .collect()
}

#[test]
fn one_run_s_csvs_are_rectangular_its_tables_well_formed_and_its_claims_those_of_summary_json() {
    let c = small(1);
    let r = results(&c);
    let a = Analysis::new(&r, &c, "test");
    csv_is_rectangular("errors.csv", &a.errors_csv());
    csv_is_rectangular("tours.csv", &a.tours_csv());
    csv_is_rectangular("tours_by_hour.csv", &a.tours_by_hour_csv());
    let md = a.markdown("test", &[("model_error.png", "model error")]);
    let t = tables(&md);
    assert!(t.len() >= 3, "{md}");
    let claims = t.iter().find(|t| t[0][0] == "claim").expect("a claims table");
    let json = serde_json::to_value(a.summary_json()).unwrap();
    assert_eq!(claims_rows(claims), claims_of_json(&json["claims"]));
    assert_eq!(claims_rows(claims).len(), aggregate::CLAIM_IDS.len());
}

#[test]
fn a_set_of_seeds_report_has_well_formed_tables_and_its_claims_are_those_of_summary_json() {
    let variant = |name: &str, cfgs: &[Config]| Variant {
        name: name.into(),
        description: format!("the {name}"),
        seeds: cfgs.iter().map(|c| Analysis::new(&results(c), c, "test").figures).collect(),
    };
    let base = [small(1), small(2)];
    let headline = variant("headline", &base);
    let carved: Vec<Config> = base
        .iter()
        .map(|c| {
            let mut c = c.clone();
            c.robot.sensor.fov.carve_no_return = true;
            c
        })
        .collect();
    let ablations = [variant("carve", &carved)];
    let agg = Aggregate { headline: &headline, conditions: Conditions::of(&base[0], "test"), ablations: &ablations };
    let md = agg.markdown("test", &[]);
    let t = tables(&md);
    let claims = t.iter().find(|t| t[0][0] == "claim").expect("a claims table");
    let json = serde_json::to_value(agg.json()).unwrap();
    assert_eq!(claims_rows(claims), claims_of_json(&json["claims"]));
    // The ablations' table: a row per variant, a column per claim, each cell's verdict that of
    // the variant's claims in summary.json.
    let ab = t.iter().find(|t| t[0][0] == "variant").expect("the ablations' table");
    assert_eq!(ab[0].len(), 2 + aggregate::CLAIM_IDS.len());
    let carve = ab.iter().find(|r| r[0] == "carve").expect("the carve row");
    let json_carve = claims_of_json(&json["ablations"][0]["claims"]);
    for (cell, (_, verdict)) in carve[2..].iter().zip(&json_carve) {
        assert!(cell.ends_with(&format!("({verdict})")), "{cell} against {verdict}");
    }
}
